"""The CPU features every simulator kernel is compiled for, chosen once per process.

On AVX-512 hosts LLVM's default tuning prefers 256-bit vectors; the lane kernel runs about
35 % faster with 512-bit ones, so ``-prefer-256-bit`` is added to numba's target features. The
choice must be made before numba compiles or loads anything in the process (its code generator
reads the features once), and it must be the same in every process: the features are part of
the key of numba's on-disk cache, so a process that compiled its first kernel with the default
features (the sim node flies the step kernel before it ever evaluates a batch) would miss the
cache that ``scripts/setup.sh`` filled and compile every kernel again (measured on an AVX-512
host: 95 s of the demo's first generation), then run the lane kernel with 256-bit vectors.
Hence this module is imported, for its effect, by ``kernel_physics`` -- which every kernel
module imports -- and by ``vecmath``, whose functions compile on their own too; it imports no
part of the simulator itself.
"""

from __future__ import annotations

import os

import llvmlite.binding
import numba


def _prefer_512_bit_vectors() -> bool:
    """Add ``-prefer-256-bit`` to numba's target features on AVX-512 hosts; True if it did.

    Acts only when NUMBA_CPU_FEATURES (or ``numba.config.CPU_FEATURES``) is not set already; it
    changes no result (the kernels have no reductions across lanes, and their one fast-math
    flag, FMA contraction in the float32 strips, rounds the same at every vector width)."""
    if getattr(numba.config, 'CPU_FEATURES', None) or 'NUMBA_CPU_FEATURES' in os.environ:
        return False
    features = llvmlite.binding.get_host_cpu_features().flatten()
    if '+avx512f' not in features.split(','):
        return False
    setattr(numba.config, 'CPU_FEATURES', features + ',-prefer-256-bit')  # noqa: B010
    return True


#: Whether this process compiles the kernels for 512-bit vectors.
PREFER_512_BIT = _prefer_512_bit_vectors()
