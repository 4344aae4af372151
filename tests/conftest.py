"""Shared pytest fixtures."""

import pytest
import torch
from hypothesis import settings

# The same examples on every run: a property test must not pass or fail by the draw (CI runs it once).
settings.register_profile("deterministic", derandomize=True)
settings.load_profile("deterministic")


@pytest.fixture(scope="module")
def one_thread():
    """One intra-op thread: on a shared 2-core machine, spinning OpenMP threads make steps 10× slower."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
