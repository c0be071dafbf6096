"""Root pytest configuration: a safe ROS environment set before anything imports rclpy.

Every test run gets loopback-only discovery, its own random ROS_DOMAIN_ID in 1-101 (so
concurrent runs on one machine never see each other), the fast-discovery Fast DDS profile,
ROS logs under build/, and field type checking in generated message classes.
"""

import os
import random
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parent

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(1, 101)))
os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(
    ROOT / 'src' / 'flap_sim' / 'config' / 'fastdds_fast_discovery.xml')
os.environ['ROS_LOG_DIR'] = str(ROOT / 'build' / 'ros_log')
os.environ['ROS_PYTHON_CHECK_FIELDS'] = '1'
os.environ.setdefault('MPLBACKEND', 'Agg')
warnings.filterwarnings('ignore', message="module 'sre_parse' is deprecated")
warnings.filterwarnings('ignore', message="module 'sre_constants' is deprecated")
