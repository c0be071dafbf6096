"""Benchmark the flights' executors: `flap fly` stages on the SingleThreadedExecutor and on the
EventsExecutor, side by side in one run; prints wall and CPU time and their ratios.

    .venv/bin/python src/flap_controller/benchmarks/bench_flights.py \
        [--model results/demo/calibration/model.yaml] [--speeds 8,10,11,13,15,20,25] \
        [--jobs 2] [--repeats 2]

Each repeat flies the demo's calibrated stage (open loop) and its closed-loop stage once with
``FLAP_EXECUTOR=single`` and once with the default (the controller, the recorder and `flap fly`'s
own node on rclpy's EventsExecutor; see flap_sim/ros_util.py), alternating, so that both see the
same state of this noisy host. CPU time is every process of the stage (`flap fly` and the nodes
it starts). The speed tables of both are printed too: the executors change the cost, not what
is flown.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from flap_sim.commands import cpu_description

FLAP = Path(sys.executable).with_name('flap')
SETTINGS = {'single': 'SingleThreadedExecutor everywhere', 'events': 'EventsExecutor (default)'}


def _children_cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def fly_stage(model: Path, speeds: str, jobs: int, closed: bool, setting: str,
              out: Path) -> tuple[float, float, str]:
    """Fly one stage; return (wall s, CPU s, speed table text)."""
    env = dict(os.environ)
    env['FLAP_EXECUTOR'] = setting if setting == 'single' else ''
    cmd = [str(FLAP), 'fly', '--model', str(model), '--speeds', speeds, '--jobs', str(jobs),
           '--out', str(out)] + (['--closed-loop'] if closed else [])
    cpu0, t0 = _children_cpu_s(), time.perf_counter()
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    wall, cpu = time.perf_counter() - t0, _children_cpu_s() - cpu0
    if done.returncode != 0:
        raise RuntimeError(f'{" ".join(cmd)} failed:\n{done.stderr[-2000:]}')
    return wall, cpu, (out / 'speed_table.csv').read_text()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--model', type=Path,
                        default=Path('results/demo/calibration/model.yaml'))
    parser.add_argument('--speeds', default='8,10,11,13,15,20,25')
    parser.add_argument('--jobs', type=int, default=2)
    parser.add_argument('--repeats', type=int, default=2)
    args = parser.parse_args()
    if not args.model.is_file():
        parser.error(f'--model {args.model} is not a file (make demo writes it)')
    if not 1 <= args.repeats <= 20:
        parser.error(f'--repeats {args.repeats} outside the allowed range [1, 20]')
    cpu = cpu_description()
    avx512 = 'avx512f' in cpu['vector_extensions']  # type: ignore[operator]
    print(f'host: {cpu["cpu_model"]} ({"AVX-512" if avx512 else "no AVX-512"}), '
          f'{cpu["logical_cpus"]} logical CPUs; speeds {args.speeds}, '
          f'--jobs {args.jobs}', flush=True)
    figures: dict[tuple[str, bool], list[tuple[float, float]]] = {}
    tables: dict[tuple[str, bool], str] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(args.repeats):
            for closed in (False, True):
                for setting in SETTINGS:
                    out = Path(tmp) / f'{setting}_{int(closed)}_{rep}'
                    wall, cpu, table = fly_stage(args.model, args.speeds, args.jobs, closed,
                                                 setting, out)
                    figures.setdefault((setting, closed), []).append((wall, cpu))
                    tables[(setting, closed)] = table
                    print(f'repeat {rep}: {"closed" if closed else "open  "} loop, '
                          f'{setting:6s}: wall {wall:6.1f} s, CPU {cpu:6.1f} s', flush=True)
    print('\nmedians (wall s, CPU s) and EventsExecutor / SingleThreadedExecutor:')
    for closed in (False, True):
        s = [statistics.median(v) for v in zip(*figures[('single', closed)], strict=True)]
        e = [statistics.median(v) for v in zip(*figures[('events', closed)], strict=True)]
        print(f'  {"closed" if closed else "open"} loop: single {s[0]:.1f} / {s[1]:.1f}, '
              f'events {e[0]:.1f} / {e[1]:.1f}; wall x{e[0] / s[0]:.2f}, CPU x{e[1] / s[1]:.2f}')
    for closed in (False, True):
        for setting in SETTINGS:
            print(f'\nspeed table, {"closed" if closed else "open"} loop, {SETTINGS[setting]}'
                  f' (last repeat):\n{tables[(setting, closed)].strip()}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
