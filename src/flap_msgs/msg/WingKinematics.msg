# Sinusoidal wing kinematics, eqs. (1)-(3) of Doncieux (2009):
#   DI(t)  = dihedral_amplitude sin(2 pi t / period)
#   TWi(t) = inner_twist_offset + inner_twist_amplitude sin(2 pi (t / period + inner_twist_phase))
#   TWe(t) = outer_twist_offset + outer_twist_amplitude sin(2 pi (t / period + outer_twist_phase))
float64 dihedral_amplitude     # a_DI [rad], design box [0, 45 deg]
float64 period                 # p_DI [s], design box [0.2, 1]
float64 inner_twist_offset     # r_TWi [rad], design box [-22.5, 22.5 deg]
float64 inner_twist_amplitude  # a_TWi [rad], design box [0, 45 deg]
float64 inner_twist_phase      # p_TWi [fraction of a period], design box [0, 1]
float64 outer_twist_offset     # r_TWe [rad], design box [-22.5, 22.5 deg]
float64 outer_twist_amplitude  # a_TWe [rad], design box [0, 45 deg]
float64 outer_twist_phase      # p_TWe [fraction of a period], design box [0, 1]
# active_kinematics (controller): the sim time from which this gait is flown; zero elsewhere
builtin_interfaces/Time stamp
