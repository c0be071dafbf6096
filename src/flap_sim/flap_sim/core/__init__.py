"""ROS-free simulator core: kinematics, aircraft model, evaluation protocol and engines."""
