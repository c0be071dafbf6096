"""Unit conversion at the edges: SI inside, degrees only in names ending ``_deg``."""

import math

DEG_PER_RAD = 180.0 / math.pi


def deg_to_rad(angle_deg: float) -> float:
    """Convert degrees to radians."""
    return angle_deg / DEG_PER_RAD


def rad_to_deg(angle_rad: float) -> float:
    """Convert radians to degrees."""
    return angle_rad * DEG_PER_RAD
