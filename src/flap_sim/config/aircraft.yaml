# Aircraft parameters of the flapping-wing model (SI units; angles in radians).
# Every key is a field of flap_sim.core.aircraft.Aircraft; the values below are the defaults.
# Unknown keys are errors. AR 8.5 is used only in the lift slope and induced drag; the
# geometry uses span and area (b^2/S = 9.15). Total mass 1.3 kg (0.2 kg per half-wing).
aircraft:
  span_m: 1.93
  wing_area_m2: 0.407
  aspect_ratio: 8.5
  mass_kg: 1.3
  half_wing_mass_kg: 0.2
  body_pitch_inertia_kgm2: 0.05
  cg_behind_quarter_chord_m: 0.017
  wrist_fraction: 0.5
  strips_per_panel: 5
  zero_lift_angle_rad: -0.03490658503988659    # -2 deg
  profile_drag: 0.02
  oswald_efficiency: 0.9
  stall_angle_rad: 0.20943951023931956        # 12 deg
  stall_width_rad: 0.03490658503988659        # 2 deg (10-90 % of the blend)
  fuselage_drag_area_m2: 0.003
  tail_area_m2: 0.06
  tail_aspect_ratio: 4.0
  tail_arm_m: 0.5
  tail_incidence_rad: 0.006981317007977318    # 0.40 deg
  tail_profile_drag: 0.02
  downwash_gradient: 0.38
  air_density_kgpm3: 1.225
  gravity_mps2: 9.81
