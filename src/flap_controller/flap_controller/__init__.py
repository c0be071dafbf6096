"""flap_controller: speed -> wing kinematics controller, flight recorder and flight experiments."""
