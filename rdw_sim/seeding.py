"""The one seeding helper: every random stream in FairWalk comes from here.

As Gymnasium does it: a :class:`numpy.random.Generator` on PCG64 from a
:class:`numpy.random.SeedSequence`, and independent child streams by spawn keys, so
parallel runs give the same numbers whatever the number of workers. Unlike
``SeedSequence.spawn``, :func:`children` does not change the sequence it is given: the
same seed object passed twice gives the same streams twice.
"""

from __future__ import annotations

import numpy as np

Seed = int | np.random.SeedSequence


def seed_sequence(seed: Seed) -> np.random.SeedSequence:
    return seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)


def np_random(seed: Seed) -> np.random.Generator:
    """A generator for ``seed`` (an int or a SeedSequence)."""
    return np.random.Generator(np.random.PCG64(seed_sequence(seed)))


def children(seed: Seed, n: int) -> list[np.random.SeedSequence]:
    """The first ``n`` children of ``seed``: what a fresh ``spawn(n)`` would give."""
    parent = seed_sequence(seed)
    return [
        np.random.SeedSequence(
            parent.entropy, spawn_key=(*parent.spawn_key, i), pool_size=parent.pool_size
        )
        for i in range(n)
    ]
