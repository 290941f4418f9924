"""What the training vector envs share: the autoreset mode of an env, the ``reset_mask`` option, the ``_key``
masks of vector infos, and the integer check of their arguments."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv

__all__ = ["autoreset_mode", "integer", "is_mask", "reset_mask"]


def autoreset_mode(env: VectorEnv) -> AutoresetMode | None:
    """``env.metadata["autoreset_mode"]`` as an :class:`AutoresetMode` (None if the env names none)."""
    mode = env.metadata.get("autoreset_mode")
    return AutoresetMode(mode) if isinstance(mode, str) else mode


def integer(name: str, value: Any, low: int) -> int:
    """``value`` as an int if it is an integer (Python's or numpy's, not a bool) ``>= low``; else a ValueError
    naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def reset_mask(options: Mapping[str, Any] | None, num_envs: int) -> np.ndarray:
    """The ``reset_mask`` option as a ``(num_envs,)`` bool array (all True without one)."""
    mask = (options or {}).get("reset_mask")
    if mask is None:
        return np.ones(num_envs, dtype=bool)
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != (num_envs,):
        raise ValueError(f"reset_mask must have shape ({num_envs},), got {mask.shape}")
    return mask


def is_mask(info: Mapping[str, Any], key: str) -> bool:
    """Whether ``key`` of a vector info is the mask of another key (``_x`` beside ``x``)."""
    return key.startswith("_") and key[1:] in info
