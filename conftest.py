"""Root pytest configuration: a safe ROS environment set before anything imports rclpy.

Every test run gets loopback-only discovery, its own random ROS_DOMAIN_ID in 1-101 that no
running process was started with (``flap_sim.orchestrator.pick_domains``: a stray node on the
run's domain, from a second run or a flight beside it, fails tests), the fast-discovery Fast
DDS profile, ROS logs under build/, and field type checking in generated message classes.
"""

import os
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parent

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
if not os.environ.get('ROS_DOMAIN_ID'):
    from flap_sim.orchestrator import pick_domains  # ROS-free

    os.environ['ROS_DOMAIN_ID'] = str(pick_domains(1)[0])
os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(
    ROOT / 'src' / 'flap_sim' / 'config' / 'fastdds_fast_discovery.xml')
os.environ['ROS_LOG_DIR'] = str(ROOT / 'build' / 'ros_log')
os.environ['ROS_PYTHON_CHECK_FIELDS'] = '1'
os.environ.setdefault('MPLBACKEND', 'Agg')
warnings.filterwarnings('ignore', message="module 'sre_parse' is deprecated")
warnings.filterwarnings('ignore', message="module 'sre_constants' is deprecated")
