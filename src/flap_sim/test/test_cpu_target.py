"""Every process compiles the kernels for the same CPU features, whichever kernel it uses first
(numba keys its on-disk cache by them: a mismatch recompiles everything the setup cached)."""

from __future__ import annotations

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
    assert sim_first.startswith("('x86_64") or sim_first.startswith("('")
