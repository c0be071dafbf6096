"""The local backend's input check."""

import numpy as np
import pytest

from flap_optimizer.core.backend import LocalBackend
from flap_optimizer.core.config import config_from_mapping


def test_the_local_backend_refuses_genes_that_are_not_n_by_8():
    backend = LocalBackend(1)
    with pytest.raises(ValueError, match=r'genes must be an \(N, 8\) array, got shape \(8, 7\)'):
        backend.evaluate(np.zeros((8, 7)), config_from_mapping({}).protocol)
    with pytest.raises(ValueError, match=r'got shape \(8,\)'):
        backend.evaluate(np.zeros(8), config_from_mapping({}).protocol)
