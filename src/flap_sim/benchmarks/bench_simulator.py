"""Benchmark of the step-by-step ``Simulator``: microseconds per step and real-time factor.

Run: ``.venv/bin/python src/flap_sim/benchmarks/bench_simulator.py [--repeats R] [--steps N]``.
Measured side by side in one process (dt of the default protocol, 1 ms), each figure the median
of ``--repeats`` runs of ``--steps`` steps (the reference engine: ``--reference-steps``):

* ``step()``: streamed joints, one Python call per step (values from ``joint_angles``,
  precomputed so that only the simulator is timed);
* ``step_kinematics()``: the analytic gait, one call per step;
* ``step_many()`` / ``step_kinematics_many()``: the same steps in one call;
* the reference (numpy) engine's ``step_kinematics()``.

Real-time factor = dt / time per step. The host load (``os.getloadavg``) is printed with them.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import time
from collections.abc import Callable

import numpy as np

from flap_sim.core.kinematics import joint_angles
from flap_sim.core.protocol import EvaluationProtocol
from flap_sim.core.simulator import Simulator

GAIT = np.array([math.radians(30.0), 0.25, math.radians(2.0), math.radians(10.0), 0.25,
                 math.radians(1.0), math.radians(15.0), 0.3])


def _median_us(run: Callable[[Simulator], int], sim: Simulator, repeats: int) -> float:
    """Median over ``repeats`` of the wall time per step of ``run`` (after a reset)."""
    per_step = []
    for _ in range(repeats):
        sim.reset()
        start = time.perf_counter()
        n = run(sim)
        per_step.append((time.perf_counter() - start) / n * 1e6)
        assert sim.status == 'ok', sim.snapshot().reason
    return statistics.median(per_step)


def main() -> int:
    """Print the figures (``--json``: as one JSON object)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeats', type=int, default=7)
    parser.add_argument('--steps', type=int, default=2000)
    parser.add_argument('--reference-steps', type=int, default=100)
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args()
    protocol = EvaluationProtocol()
    dt, n = protocol.dt_s, args.steps
    fast = Simulator(protocol=protocol)
    ref = Simulator(protocol=protocol, engine='reference')
    joints = [joint_angles(GAIT, k * dt) for k in range(n)]
    q, qd, qdd = (np.array([j[i] for j in joints]) for i in range(3))
    fast.step_kinematics(GAIT)  # compile / load the kernels before timing
    fast.step(q[0], qd[0], qdd[0])
    fast.step_many(q[:2], qd[:2], qdd[:2])

    def streamed(sim: Simulator) -> int:
        for k in range(n):
            sim.step(q[k], qd[k], qdd[k])
        return n

    def analytic(sim: Simulator) -> int:
        for _ in range(n):
            sim.step_kinematics(GAIT)
        return n

    def reference(sim: Simulator) -> int:
        for _ in range(args.reference_steps):
            sim.step_kinematics(GAIT)
        return args.reference_steps

    figures = {
        'step_us': _median_us(streamed, fast, args.repeats),
        'step_kinematics_us': _median_us(analytic, fast, args.repeats),
        'step_many_us': _median_us(lambda s: s.step_many(q, qd, qdd), fast, args.repeats),
        'step_kinematics_many_us': _median_us(lambda s: s.step_kinematics_many(GAIT, n), fast,
                                              args.repeats),
        'reference_step_kinematics_us': _median_us(reference, ref, max(1, args.repeats // 2)),
    }
    load = os.getloadavg()
    if args.json:
        print(json.dumps({**figures, 'dt_s': dt, 'loadavg': load, 'cpus': os.cpu_count()}))
        return 0
    print(f'dt {dt * 1e3:g} ms, {n} steps x {args.repeats} repeats (median); '
          f'load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} CPUs')
    for name, us in figures.items():
        print(f'{name:30s} {us:9.2f} us/step   real-time factor {dt / (us * 1e-6):9.1f}x')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
