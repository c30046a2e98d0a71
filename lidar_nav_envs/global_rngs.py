"""The caller's global random generators, left as they were.

The package draws its randomness from generators of its own (``np_random``, named seed streams
in :mod:`lidar_nav_envs.seeds`, ``torch.Generator`` objects); where a library it calls seeds or
draws from the global ones (stable-baselines3's ``set_random_seed``, torch's default weight
initialisation), :func:`global_rngs_kept` puts them back: loading or training an agent never
changes what ``random.random()``, ``np.random.rand()`` or ``torch.rand()`` return next.
"""

from __future__ import annotations

import random
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager

import numpy as np


@contextmanager
def global_rngs_kept() -> Iterator[None]:
    """Python's, numpy's and torch's global generators as they were on entry, again on exit
    (CUDA's too where torch sees a GPU; torch's only where torch is installed)."""
    # the legacy global generator is what is kept here, on purpose
    python_state, numpy_state = random.getstate(), np.random.get_state()  # noqa: NPY002
    with ExitStack() as stack:
        try:
            import torch
        except ImportError:
            pass
        else:
            devices = list(range(torch.cuda.device_count())) if torch.cuda.is_available() else []
            stack.enter_context(torch.random.fork_rng(devices=devices))
        try:
            yield
        finally:
            random.setstate(python_state)
            np.random.set_state(numpy_state)  # noqa: NPY002
