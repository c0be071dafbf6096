"""flap_sim: flapping-wing flight simulator (ROS-free core in ``flap_sim.core``, nodes)."""
