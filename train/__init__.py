"""Training utilities for quad_env (optional ``train`` extra: Stable-Baselines3, sb3-contrib, torch).

``train.load_policy(path, env)`` (:func:`train.common.load_policy`) gives a trained agent as a policy with SB3's
``predict`` on a single or a vector env; it is imported on first use, so ``import train.config`` stays light.
"""

from __future__ import annotations

from typing import Any

__all__ = ["load_policy"]


def __getattr__(name: str) -> Any:
    if name == "load_policy":
        from train.common import load_policy

        return load_policy
    raise AttributeError(f"module 'train' has no attribute {name!r}")
