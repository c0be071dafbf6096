"""ROS-free core of the optimizer: problem, config, run loop, archive, hypervolume, backends."""
