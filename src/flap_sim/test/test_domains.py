"""Domain choice: a test run, a flight or an optimizer started beside another picks a ROS
domain that no running process of this machine was started with (a stray node on the same
domain fails the controller's node tests: 7 of 15 with one stray controller)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from flap_sim.orchestrator import DOMAIN_RANGE, domains_in_use, pick_domains, ros_environment


def test_a_running_process_started_with_a_domain_is_seen() -> None:
    domain = 97 if os.environ.get('ROS_DOMAIN_ID') != '97' else 96
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    child = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(30)'], env=env)
    try:
        assert domain in domains_in_use()
    finally:
        child.kill()
        child.wait()


def test_the_blocks_picked_avoid_every_domain_in_use() -> None:
    lo, hi = DOMAIN_RANGE
    busy = set(range(lo, hi + 1)) - {10, 11, 12, 50, 77}
    for _ in range(200):
        assert pick_domains(1, busy)[0] in {10, 11, 12, 50, 77}
        assert pick_domains(3, busy) == [10, 11, 12]
    everything = set(range(lo, hi + 1))
    block = pick_domains(7, everything)  # none free: any block, still in range
    assert block == list(range(block[0], block[0] + 7)) and lo <= block[0] <= hi - 6
    with pytest.raises(ValueError, match=r'n=0 outside the allowed range \[1, 101\]'):
        pick_domains(0, set())


def test_ros_environment_without_a_domain_picks_a_free_one(monkeypatch) -> None:
    import flap_sim.orchestrator as orchestrator

    lo, hi = DOMAIN_RANGE
    monkeypatch.setattr(orchestrator, 'domains_in_use', lambda: set(range(lo, hi + 1)) - {42})
    base = {k: v for k, v in os.environ.items() if k != 'ROS_DOMAIN_ID'}
    assert ros_environment(base=base)['ROS_DOMAIN_ID'] == '42'
    assert ros_environment(base=dict(base, ROS_DOMAIN_ID='7'))['ROS_DOMAIN_ID'] == '7'
