"""Compile (or load from numba's on-disk cache) every simulator kernel once, ahead of use.

The lane kernel takes about a minute to compile on a cold cache; ``scripts/setup.sh`` runs this
after a source change so that the first evaluation, the sim node and parallel test processes all
start from the cache instead of compiling at the same time. Every entry point a process uses
must be here (the sim node flies ``step_staged``), and every process must compile for the same
CPU features (``cpu_target``), or the first use compiles anyway.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from flap_sim.core.batch import MIN_LANE_POPULATION, evaluate_batch
from flap_sim.core.kinematics import DESIGN_LOWER, DESIGN_UPPER
from flap_sim.core.protocol import EvaluationProtocol
from flap_sim.core.simulator import Simulator

LOG = logging.getLogger(__name__)


def warm_up() -> float:
    """Run every kernel on a tiny flight; return the seconds it took."""
    start = time.perf_counter()
    protocol = EvaluationProtocol(duration_s=0.2, window_s=0.1)
    genes = np.linspace(DESIGN_LOWER, DESIGN_UPPER, MIN_LANE_POPULATION + 2)
    evaluate_batch(genes, protocol, threads=1)
    evaluate_batch(genes[:2], protocol, threads=1, kernel='scalar')
    sim = Simulator(protocol=protocol)
    sim.reset()
    sim.step_kinematics(genes[1])
    sim.step(np.zeros(3), np.zeros(3), np.zeros(3))
    sim.step_staged(np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)))  # the sim node's
    return time.perf_counter() - start


if __name__ == '__main__':
    print(f'simulator kernels ready in {warm_up():.1f} s')
