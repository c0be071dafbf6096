"""Benchmark of the sim node across processes: real-time factor, pacing, throughput, memory.

Run: ``.venv/bin/python src/flap_sim/benchmarks/bench_sim_node.py [--json] [--seconds S]``.
Each figure comes from a ``sim`` child process (real DDS on loopback) observed by a plain
rclpy node in this process:

* fast mode, state at 100 Hz: sim seconds per wall second over ``--seconds``;
* realtime mode: achieved factor for real_time_factor 1.0 and for a factor the host can hold;
* evaluate action (one instance, ``evaluation_threads`` 1, ``publish_state`` false) vs
  ``evaluate_batch`` in-process on one thread, batches of 50 and 100, the default protocol;
* RSS of the node flying in fast mode with state at 100 Hz, sampled after a warm-up and at the
  end (``--memory-seconds`` of wall time; the sim time flown is printed).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time

import numpy as np


def _rss_mib(pid: int) -> float:
    with open(f'/proc/{pid}/status', encoding='ascii') as f:
        for line in f:
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    return float('nan')


class Observer:
    """A plain rclpy node spun in a background thread that records FlightState stamps."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        rclpy.init()
        self.node = rclpy.create_node(f'bench_sim_observer_{os.getpid()}')
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.latest: dict[str, float] = {}
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def run(self, fn, *args):  # noqa: ANN001, ANN002, ANN201
        """Call ``fn`` in the executor thread (rclpy's ActionClient is not thread-safe)."""
        from flap_sim.ros_util import call_in_executor

        return call_in_executor(self.executor, fn, *args)

    def watch(self, ns: str) -> None:
        from flap_msgs.msg import FlightState
        from flap_sim.convert import time_from_msg

        def callback(msg: FlightState) -> None:
            self.latest[ns] = time_from_msg(msg.header.stamp)
        self.node.create_subscription(FlightState, f'{ns}/flight_state', callback, 100)

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.thread.join(timeout=10)
        self.node.destroy_node()
        rclpy.try_shutdown()


def _start(ns: str, *params: str):  # noqa: ANN202
    from flap_sim.orchestrator import NodeProcess, ros_environment

    args = ['--ros-args', '-r', f'__ns:={ns}', '-r', f'/clock:={ns}/clock']
    for p in params:
        args += ['-p', p]
    return NodeProcess('sim', args, env=ros_environment(log_dir='build/bench_sim_node'),
                       log_path=f'build/bench_sim_node/{ns.strip("/")}.log').start()


def _factor(obs: Observer, ns: str, seconds: float) -> float:
    from flap_sim.orchestrator import wait_until

    if not wait_until(lambda: obs.latest.get(ns, -1.0) > 0.0, 60.0):
        raise RuntimeError(f'{ns}: no flight_state')
    time.sleep(1.0)  # warm-up
    t0, w0 = obs.latest[ns], time.monotonic()
    time.sleep(seconds)
    return (obs.latest[ns] - t0) / (time.monotonic() - w0)


def bench_modes(obs: Observer, seconds: float) -> dict[str, float]:
    """Real-time factors of the fast and realtime modes."""
    out: dict[str, float] = {}
    for key, params in (('fast_rtf', ('mode:=fast', 'state_rate_hz:=100.0')),
                        ('realtime_1.0_rtf', ('mode:=realtime', 'real_time_factor:=1.0')),
                        ('realtime_0.2_rtf', ('mode:=realtime', 'real_time_factor:=0.2'))):
        ns = '/bench_' + key.replace('.', '_')
        obs.watch(ns)
        proc = _start(ns, *params)
        try:
            out[key] = _factor(obs, ns, seconds)
        finally:
            proc.stop()
    return out


def bench_throughput(obs: Observer, sizes: tuple[int, ...]) -> dict[str, float]:
    """Evaluations per second: action of one instance vs in-process evaluate_batch (1 thread)."""
    from rclpy.action import ActionClient

    from flap_msgs.action import EvaluateKinematics
    from flap_sim import convert
    from flap_sim.core.batch import evaluate_batch
    from flap_sim.core.kinematics import DESIGN_LOWER, DESIGN_UPPER
    from flap_sim.core.protocol import EvaluationProtocol
    from flap_sim.orchestrator import wait_until
    from flap_sim.ros_util import probe_action

    rng = np.random.default_rng(3)
    protocol = EvaluationProtocol()
    proc = _start('/bench_eval', 'publish_state:=false', 'evaluation_threads:=1')
    out: dict[str, float] = {}
    try:
        client = ActionClient(obs.node, EvaluateKinematics, '/bench_eval/evaluate')
        if not client.wait_for_server(timeout_sec=60):
            raise RuntimeError('evaluate action server not found')
        warm = rng.random((2, 8)) * (DESIGN_UPPER - DESIGN_LOWER) + DESIGN_LOWER
        evaluate_batch(warm, EvaluationProtocol(duration_s=0.1, window_s=0.05), threads=1)
        # warm-up (numba load) of the node, sent until answered (ros_util)
        genes = DESIGN_LOWER + rng.random((2, 8)) * (DESIGN_UPPER - DESIGN_LOWER)
        probe_action(obs.run, client, EvaluateKinematics.Goal(
            individuals=[convert.genes_to_kinematics(g) for g in genes],
            protocol=convert.protocol_to_msg(EvaluationProtocol(duration_s=0.1, window_s=0.05))),
            wait_until, 'evaluate warm-up')
        for n in sizes:
            genes = DESIGN_LOWER + rng.random((n, 8)) * (DESIGN_UPPER - DESIGN_LOWER)
            goal = EvaluateKinematics.Goal(
                individuals=[convert.genes_to_kinematics(g) for g in genes],
                protocol=convert.protocol_to_msg(protocol))
            node_s = local_s = float('inf')
            for _ in range(2):  # best of two, alternating (shared machine)
                start = time.perf_counter()
                future = obs.run(client.send_goal_async, goal)
                if not wait_until(future.done, 600) or not future.result().accepted:
                    raise RuntimeError('evaluate goal not accepted')
                result = obs.run(future.result().get_result_async)
                if not wait_until(result.done, 3600):
                    raise RuntimeError('evaluate goal: no result')
                node_s = min(node_s, time.perf_counter() - start)
                start = time.perf_counter()
                evaluate_batch(genes, protocol, threads=1)
                local_s = min(local_s, time.perf_counter() - start)
            out[f'action_evals_per_s_{n}'] = n / node_s
            out[f'inprocess_evals_per_s_{n}'] = n / local_s
            out[f'throughput_ratio_{n}'] = local_s / node_s
    finally:
        proc.stop()
    return out


def bench_memory(obs: Observer, seconds: float) -> dict[str, float]:
    """RSS after a warm-up and at the end of a long fast flight with state at 100 Hz."""
    from flap_msgs.msg import WingKinematics
    from flap_sim.orchestrator import wait_until

    ns = '/bench_mem'
    obs.watch(ns)
    # A gentle gait that flies for a long time; flown as analytic kinematics.
    gait = WingKinematics(dihedral_amplitude=0.5236, period=0.25, inner_twist_offset=0.0349,
                          inner_twist_amplitude=0.1745, inner_twist_phase=0.25,
                          outer_twist_offset=0.0175, outer_twist_amplitude=0.2618,
                          outer_twist_phase=0.3)
    proc = _start(ns, 'mode:=fast', 'state_rate_hz:=100.0')
    try:
        pub = obs.node.create_publisher(WingKinematics, f'{ns}/wing_kinematics', 10)
        wait_until(lambda: pub.get_subscription_count() > 0, 60)
        pub.publish(gait)
        wait_until(lambda: obs.latest.get(ns, -1.0) > 0.5, 60)
        time.sleep(min(10.0, 0.2 * seconds))
        rss0, t0 = _rss_mib(proc.pid), obs.latest.get(ns, 0.0)
        samples = [rss0]
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            time.sleep(2.0)
            samples.append(_rss_mib(proc.pid))
        return {'rss_after_warmup_mib': rss0, 'rss_end_mib': samples[-1],
                'rss_max_mib': max(samples), 'rss_growth_pct': 100 * (samples[-1] / rss0 - 1),
                'memory_sim_time_s': obs.latest.get(ns, 0.0) - t0,
                'memory_wall_s': seconds}
    finally:
        proc.stop()


def main(argv: list[str] | None = None) -> int:
    """Run all benchmarks and print a table (or JSON)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--json', action='store_true', help='print JSON instead of a table')
    parser.add_argument('--seconds', type=float, default=10.0, help='wall time per RTF figure')
    parser.add_argument('--memory-seconds', type=float, default=60.0)
    parser.add_argument('--sizes', type=int, nargs='+', default=[50, 100])
    args = parser.parse_args(argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('ROS_LOG_DIR', os.path.abspath('build/bench_sim_node/ros'))
    from flap_sim.orchestrator import find_fast_discovery_profile, ros_environment

    profile = find_fast_discovery_profile()
    if profile is not None:
        os.environ.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE', str(profile))
    os.environ['ROS_DOMAIN_ID'] = ros_environment()['ROS_DOMAIN_ID']
    obs = Observer()
    figures: dict[str, float] = {}
    try:
        figures.update(bench_modes(obs, args.seconds))
        figures.update(bench_throughput(obs, tuple(args.sizes)))
        figures.update(bench_memory(obs, args.memory_seconds))
    finally:
        obs.close()
    if args.json:
        json.dump(figures, sys.stdout, indent=2)
        print()
    else:
        width = max(len(k) for k in figures)
        print(f'{"figure":<{width}}  value')
        for key, value in figures.items():
            print(f'{key:<{width}}  {value:.4g}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
