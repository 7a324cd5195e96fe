"""Random streams of Monte-Carlo samples (spec section 6), shared by every field kind.

Sample ``i`` of a study with seed ``K`` draws from block ``i // RNG_BLOCK`` whose
generator is ``SeedSequence(K, spawn_key=(block,))``; inside a block the samples
take consecutive numbers of that one generator.
"""

from __future__ import annotations

import numpy as np

__all__ = ["RNG_BLOCK", "block_generator"]

#: Samples per random stream (a constant of the algorithm, not a tuning knob).
RNG_BLOCK = 256


def block_generator(seed: int, block: int) -> np.random.Generator:
    """Generator of block ``block`` of the study with seed ``seed``."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(block,)))
