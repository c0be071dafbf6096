"""ROS-free core of flap_controller: switching, streaming, PI correction, bags and analysis."""
