"""Seeds (one master seed -> one seed per run) and the optional seeded initial population."""

from __future__ import annotations

import numpy as np

from flap_optimizer.core.config import EXPERIMENTS
from flap_sim.core.kinematics import DESIGN_LOWER, DESIGN_UPPER


def run_seed(master_seed: int, experiment: str, run: int) -> int:
    """The pymoo seed of run ``run`` of ``experiment``.

    Equal to ``SeedSequence(master_seed).spawn(2)[e].spawn(run + 1)[run]`` with ``e`` the
    experiment's index in ``EXPERIMENTS``: a run's seed does not depend on which other
    experiments or how many runs are selected.
    """
    index = EXPERIMENTS.index(experiment)
    seq = np.random.SeedSequence(master_seed, spawn_key=(index, run))
    return int(seq.generate_state(1, dtype=np.uint32)[0])


#: The largest share of an initial population that given seed gaits may take.
SEED_GAIT_SHARE = 0.25


def seeded_population(n: int, seed: int, near_trim_fraction: float = 0.5,
                      seed_gaits: np.ndarray | None = None) -> np.ndarray:
    """An (n, 8) initial population: Latin hypercube over the box plus gaits near glide trim.

    ``seed_gaits`` (m, 8), e.g. the seeds of ``flap families``: the first
    ``min(m, SEED_GAIT_SHARE * n)`` of them come first, and the rest of the population is drawn
    as below with those proportions.

    Off by default (``algorithm.initial_population: seeded``). A fraction ``near_trim_fraction``
    of the individuals is drawn around the unpowered glide trim: twist offsets within +-3 deg
    of 0 (docs/physics.md: only such offsets fly at all at random), small to moderate flapping and
    twist amplitudes, any period and phases; the rest is a Latin hypercube over the whole box,
    so the search still sees everything.
    """
    given = np.zeros((0, 8))
    if seed_gaits is not None:
        given = np.asarray(seed_gaits, dtype=np.float64).reshape(-1, 8)
        given = given[:int(SEED_GAIT_SHARE * n)]
        n -= given.shape[0]
    rng = np.random.default_rng(seed)
    n_trim = int(round(n * near_trim_fraction))
    n_lhs = n - n_trim
    lo, hi = DESIGN_LOWER, DESIGN_UPPER
    # Latin hypercube: one sample per stratum per gene, strata shuffled independently.
    u = (rng.permuted(np.tile(np.arange(n_lhs), (8, 1)), axis=1).T
         + rng.random((n_lhs, 8))) / max(n_lhs, 1)
    lhs = lo + u * (hi - lo)
    deg = np.pi / 180.0
    trim = np.empty((n_trim, 8))
    trim[:, 0] = rng.uniform(5 * deg, 30 * deg, n_trim)   # dihedral amplitude
    trim[:, 1] = rng.uniform(0.25, 0.8, n_trim)           # period
    trim[:, 2] = rng.uniform(-3 * deg, 3 * deg, n_trim)   # inner twist offset
    trim[:, 3] = rng.uniform(0.0, 15 * deg, n_trim)       # inner twist amplitude
    trim[:, 4] = rng.random(n_trim)                       # inner twist phase
    trim[:, 5] = rng.uniform(-3 * deg, 3 * deg, n_trim)   # outer twist offset
    trim[:, 6] = rng.uniform(0.0, 15 * deg, n_trim)       # outer twist amplitude
    trim[:, 7] = rng.random(n_trim)                       # outer twist phase
    x = np.vstack([given, lhs, trim])
    return np.clip(x, lo, hi)
