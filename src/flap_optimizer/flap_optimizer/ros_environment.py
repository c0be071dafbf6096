"""The ROS environment of the optimizer and of the sim instances it starts: domain, discovery.

With ``ROS_DOMAIN_ID`` unset the project's commands use ``DEFAULT_DOMAIN_ID`` and say so, never
ROS's silent 0; with no discovery range set they use LOCALHOST; the fast-discovery profile is
set where the user set none (docs/design.md, "Work spread over simulator instances").
"""

from __future__ import annotations

import logging
import os

from flap_sim.orchestrator import ros_environment

LOG = logging.getLogger(__name__)

#: The ROS domain of this project's commands when ROS_DOMAIN_ID is unset (docs/design.md).
DEFAULT_DOMAIN_ID = 42
#: The discovery range of this project's commands unless the user set one.
DEFAULT_DISCOVERY_RANGE = 'LOCALHOST'


def domain_id() -> int:
    """This process's ROS domain: ``ROS_DOMAIN_ID``, or ``DEFAULT_DOMAIN_ID`` where it is unset
    or empty (never a silent 0); ``ValueError`` naming the variable and its range otherwise."""
    text = os.environ.get('ROS_DOMAIN_ID', '').strip()
    if not text:
        return DEFAULT_DOMAIN_ID
    try:
        value = int(text)
    except ValueError:
        raise ValueError(f'ROS_DOMAIN_ID={text!r} is not an integer in [0, 101]') from None
    if not 0 <= value <= 101:
        raise ValueError(f'ROS_DOMAIN_ID={value} outside the allowed range [0, 101]')
    return value


def instance_environment(domain: int) -> dict[str, str]:
    """The environment of a sim instance the optimizer starts: ``domain``, the fast-discovery
    profile, and LOCALHOST discovery unless the user set a range."""
    env = ros_environment(domain)
    if not env.get('ROS_AUTOMATIC_DISCOVERY_RANGE'):
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = DEFAULT_DISCOVERY_RANGE
    return env


def prepare_ros_environment() -> str | None:
    """Before ``rclpy.init`` of the optimizer's own participant: the settings its sim instances
    get (``instance_environment``), so that they find each other.

    Sets ``ROS_DOMAIN_ID`` where it is unset (``DEFAULT_DOMAIN_ID``) and returns the line that
    says so (also logged at INFO); sets LOCALHOST discovery and the fast-discovery profile where
    the user set none. ``ValueError`` for a malformed ``ROS_DOMAIN_ID``.
    """
    domain = domain_id()
    env = instance_environment(domain)
    for key in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'FASTRTPS_DEFAULT_PROFILES_FILE'):
        if key in env and not os.environ.get(key):
            os.environ[key] = env[key]
    if os.environ.get('ROS_DOMAIN_ID', '').strip():
        return None
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    note = (f'ROS_DOMAIN_ID is unset: using ROS domain {domain} for the optimizer and its sim '
            f'instances (export ROS_DOMAIN_ID to choose; hand-started instances need the same)')
    LOG.info('%s', note)
    return note
