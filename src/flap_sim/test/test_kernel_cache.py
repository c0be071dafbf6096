"""What setup.sh caches is what every process uses: the same CPU features whichever kernel a
process runs first (numba keys its on-disk cache by them: a mismatch recompiles everything), and
a warm-up (``flap_sim.core.warmup``) that loads every kernel signature the entry points use."""

from __future__ import annotations

import json
import subprocess
import sys

FAKE_AVX512 = """
import llvmlite.binding as binding
class Features:
    def flatten(self):
        return '+64bit,+avx,+avx2,+fma,+avx512f,+avx512dq'
binding.get_host_cpu_features = Features
import numba
import {module}
print(numba.config.CPU_FEATURES or '')
"""

MAGIC = """
import numpy as np
{first}
from numba.core.registry import cpu_target
print(repr(cpu_target.target_context.codegen().magic_tuple()))
"""


#: Prints the (module.function, signature) pairs of the simulator kernels this process loaded.
USED = """
import json, sys
from numba.core.registry import CPUDispatcher
def used():
    out = set()
    for name, mod in list(sys.modules.items()):
        if name.startswith('flap_sim.core'):
            for key, value in vars(mod).items():
                if isinstance(value, CPUDispatcher):
                    out.update(f'{value.py_func.__module__}.{value.py_func.__name__} {sig}'
                               for sig in value.signatures)
    return sorted(out)
"""

#: What the processes of the project call: the sim node (step kernels, then the evaluate
#: action's batches), the optimizer's local backend, calibration and the in-process flights.
ENTRY_POINTS = """
import numpy as np
from flap_sim.core.kinematics import DESIGN_LOWER, DESIGN_UPPER
from flap_sim.core.protocol import EvaluationProtocol
from flap_sim.core.simulator import Simulator
protocol = EvaluationProtocol(duration_s=0.2, window_s=0.1)
genes = np.linspace(DESIGN_LOWER, DESIGN_UPPER, 12)
sim = Simulator(protocol=protocol)
sim.reset()
z3, z33 = np.zeros(3), np.zeros((3, 3))
sim.step_staged(z33, z33, z33)
sim.step_many_staged(np.zeros((5, 3)), np.zeros((5, 3)), np.zeros((5, 3)), np.zeros((2, 3)))
sim.step(z3, z3, z3)
sim.step_many(np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)))
sim.step_kinematics(genes[1])
sim.step_kinematics_many(genes[1], 3, np.zeros((3, 3)))
from flap_sim.core.batch import evaluate_batch, fly_batch
for precision in ('mixed', 'float64'):
    evaluate_batch(genes, protocol, threads=1, precision=precision)
evaluate_batch(genes[:2], protocol, threads=1, kernel='scalar')
fly_batch(genes[:2], protocol, threads=1, record_every=5)
"""


def _run(code: str) -> str:
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True, timeout=300)
    return out.stdout.strip().splitlines()[-1] if out.stdout.strip() else ''


def test_the_step_kernel_alone_chooses_the_512_bit_vectors_on_an_avx512_host() -> None:
    # the sim node imports the simulator (step kernel) long before the lane kernel: its first
    # compile must already see the features setup.sh's warm-up compiled the cache with
    for module in ('flap_sim.core.simulator', 'flap_sim.core.scalar_kernel',
                   'flap_sim.core.batch'):
        features = _run(FAKE_AVX512.format(module=module))
        assert features.endswith(',-prefer-256-bit'), (module, features)
        assert '+avx512f' in features


def test_the_features_do_not_depend_on_the_first_kernel_a_process_runs() -> None:
    sim_first = _run(MAGIC.format(first=(
        'from flap_sim.core.simulator import Simulator\n'
        'Simulator().step_staged(np.zeros((3, 3)), np.zeros((3, 3)), np.zeros((3, 3)))\n'
        'import flap_sim.core.batch')))
    batch_first = _run(MAGIC.format(first='import flap_sim.core.batch'))
    assert sim_first == batch_first
    assert sim_first.startswith("('")  # a tuple's repr


def test_the_warm_up_loads_every_kernel_signature_the_entry_points_use() -> None:
    warm = json.loads(_run(USED + 'from flap_sim.core.warmup import warm_up\nwarm_up()\n'
                           'print(json.dumps(used()))'))
    entry = json.loads(_run(USED + ENTRY_POINTS + 'print(json.dumps(used()))'))
    assert entry, 'no kernel ran'
    missing = sorted(set(entry) - set(warm))
    assert not missing, f'compiled at first use, not by the warm-up: {missing}'


def test_the_warm_up_from_the_source_tree_caches_what_the_installed_package_loads() -> None:
    # setup.sh compiles before the editable install, importing flap_sim from src/flap_sim;
    # numba keys its cache by the source file's path, so both must name the same files
    import os
    from pathlib import Path

    import flap_sim.core.lanes

    src = Path(flap_sim.core.lanes.__file__).resolve().parents[2]
    code = 'import flap_sim.core.lanes as m; print(m.__file__)'
    env = dict(os.environ, PYTHONPATH=str(src))
    from_tree = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                               check=True, timeout=120, env=env).stdout.strip()
    assert Path(from_tree).resolve() == Path(_run(code)).resolve()
    assert (src / 'flap_sim' / 'core' / 'lanes.py').exists()
