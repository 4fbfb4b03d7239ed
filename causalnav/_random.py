"""The one place where ``random_state`` arguments become generators."""

from __future__ import annotations

import numpy as np

RandomState = int | np.random.Generator | None


def check_random_state(random_state: RandomState) -> np.random.Generator:
    """Turn ``random_state`` into a :class:`numpy.random.Generator`.

    Parameters
    ----------
    random_state : int, Generator or None
        An int seeds a new PCG64 generator; a Generator is returned as is; None seeds
        from fresh OS entropy (non-reproducible, never the global RNG).
    """
    if isinstance(random_state, np.random.Generator):
        return random_state
    if random_state is None or isinstance(random_state, (int, np.integer)):
        return np.random.default_rng(random_state)
    raise TypeError(f"random_state must be an int, a numpy Generator or None, got {random_state!r}")


def derive_seed(rng: np.random.Generator) -> int:
    """Draw a child seed (for libraries such as scikit-learn that take ints)."""
    return int(rng.integers(0, 2**31 - 1))
