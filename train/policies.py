"""Custom SB3 policies: :class:`AsymmetricActorCriticPolicy`, an actor-critic whose critic sees more than its actor.

Asymmetric actor-critic: during training the value function may use privileged inputs that the deployed controller
never has (the true inertia and its rate, ``privileged=True`` of the env, appended at the end of the observation),
which lowers the variance of the advantages; the actor must still act from the real observation only, or it could
not be deployed. The privileged entries are the observation's last ones, so the policy takes one extra argument,
``actor_dim``: the actor sees the first ``actor_dim`` entries, the critic all of them::

    from stable_baselines3 import PPO
    from train.policies import AsymmetricActorCriticPolicy
    from train.sb3_vec import make_sb3_vec_env

    env = make_sb3_vec_env("QuadSO3Track-Nominal-v0", n_envs=8, privileged=True)  # 15 + 12 privileged entries
    model = PPO(AsymmetricActorCriticPolicy, env, policy_kwargs={"actor_dim": 15})

How: the features extractors are not shared (``share_features_extractor=False``), and the actor's is wrapped in
:class:`ActorMask`, a parameter-free module that sets the entries from ``actor_dim`` on to zero before the
extractor. The feature dimension stays the same, so SB3's ``MlpExtractor``, the action and value heads, the
orthogonal initialization and the optimizer are SB3's own, unchanged; the actor's output does not depend on the
masked entries, nor does any gradient of the actor's loss flow into them (their input weights get zero gradient and
stay at their initial values). ``PPO.save``/``PPO.load`` keep ``actor_dim`` in ``policy_kwargs``; the policy's own
``save``/``load`` through :meth:`~AsymmetricActorCriticPolicy._get_constructor_parameters`.

Deploying the actor on an env without the privileged entries: :func:`pad_critic_inputs` appends zeros to its
observation (any value gives the same action), so ``model.predict(pad_critic_inputs(obs, 30))`` works on a
15-entry observation.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, FlattenExtractor
from stable_baselines3.common.type_aliases import Schedule
from torch import nn

__all__ = ["ActorMask", "AsymmetricActorCriticPolicy", "pad_critic_inputs"]


def _check_actor_dim(actor_dim: Any, obs_dim: int) -> int:
    if isinstance(actor_dim, bool) or not isinstance(actor_dim, int | np.integer) or not 1 <= actor_dim <= obs_dim:
        raise ValueError(
            f"actor_dim must be an integer in [1, {obs_dim}] (the observation has {obs_dim} entries; the actor sees "
            f"the first actor_dim of them), got {actor_dim!r}"
        )
    return int(actor_dim)


class ActorMask(BaseFeaturesExtractor):
    """The actor's features extractor: ``inner(obs)`` with the entries from ``actor_dim`` on set to zero.

    Parameter-free itself (the mask is a non-persistent buffer, rebuilt from ``actor_dim``); ``inner``'s parameters,
    if it has any, stay ``inner``'s. Zeroing by ``torch.where``, so even an infinite or NaN critic-only entry leaves
    the actor's features and gradients untouched."""

    def __init__(self, inner: BaseFeaturesExtractor, actor_dim: int):
        obs_dim = int(np.prod(inner._observation_space.shape))
        super().__init__(inner._observation_space, inner.features_dim)
        self.inner = inner
        self.actor_dim = _check_actor_dim(actor_dim, obs_dim)
        keep = th.zeros(obs_dim, dtype=th.bool)
        keep[: self.actor_dim] = True
        self.register_buffer("keep", keep, persistent=False)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return self.inner(th.where(self.keep, observations, 0.0))


class AsymmetricActorCriticPolicy(ActorCriticPolicy):
    """SB3's :class:`~stable_baselines3.common.policies.ActorCriticPolicy` whose actor sees only the first
    ``actor_dim`` observation entries, the critic all of them (module docstring).

    Same arguments as ``ActorCriticPolicy`` plus ``actor_dim`` (keyword, required: ``1 <= actor_dim <= obs dim``,
    else ValueError); the observation space must be a 1-D Box; ``share_features_extractor`` must stay False (the
    default here)."""

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.Tanh,
        ortho_init: bool = True,
        use_sde: bool = False,
        log_std_init: float = 0.0,
        full_std: bool = True,
        use_expln: bool = False,
        squash_output: bool = False,
        features_extractor_class: type[BaseFeaturesExtractor] = FlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        share_features_extractor: bool = False,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        *,
        actor_dim: int,
    ):
        if not isinstance(observation_space, spaces.Box) or len(observation_space.shape) != 1:
            raise ValueError(
                f"AsymmetricActorCriticPolicy needs a 1-D Box observation space (privileged entries at its end), got "
                f"{observation_space}"
            )
        actor_dim = _check_actor_dim(actor_dim, observation_space.shape[0])
        if share_features_extractor:
            raise ValueError(
                "AsymmetricActorCriticPolicy needs share_features_extractor=False: the actor's features extractor "
                "masks the critic-only entries"
            )
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            net_arch=net_arch,
            activation_fn=activation_fn,
            ortho_init=ortho_init,
            use_sde=use_sde,
            log_std_init=log_std_init,
            full_std=full_std,
            use_expln=use_expln,
            squash_output=squash_output,
            features_extractor_class=features_extractor_class,
            features_extractor_kwargs=features_extractor_kwargs,
            share_features_extractor=False,
            normalize_images=normalize_images,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
        )
        self.actor_dim = actor_dim
        # SB3 made pi_features_extractor the same module as features_extractor; the optimizer already holds every
        # parameter (ActorMask adds none, and the wrapped extractor keeps its own), so it stays as SB3 built it.
        mask = ActorMask(self.pi_features_extractor, actor_dim)
        self.features_extractor = mask
        self.pi_features_extractor = mask

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(actor_dim=self.actor_dim, share_features_extractor=False)
        return data


def pad_critic_inputs(obs: np.ndarray, total_dim: int) -> np.ndarray:
    """``obs`` (``(N, actor_dim)``, or one observation ``(actor_dim,)``) with zeros appended up to ``total_dim``
    entries: the input of an :class:`AsymmetricActorCriticPolicy` for an env without the critic-only entries (the
    actor ignores them, so the action is the same for any padding). Same dtype as ``obs``."""
    obs = np.asarray(obs)
    if obs.ndim not in (1, 2):
        raise ValueError(f"obs must be (N, actor_dim) or (actor_dim,), got shape {obs.shape}")
    actor_dim = obs.shape[-1]
    if isinstance(total_dim, bool) or not isinstance(total_dim, int | np.integer) or total_dim < actor_dim:
        raise ValueError(f"total_dim must be an integer >= the observation's {actor_dim} entries, got {total_dim!r}")
    pad = [(0, 0)] * (obs.ndim - 1) + [(0, int(total_dim) - actor_dim)]
    return np.pad(obs, pad)
