"""The SB3 model of a config: its keyword arguments, building and initializing it, loading a run's, its device.

:func:`build_model` builds the algorithm of ``algo.name`` with ``policy_kwargs`` (names resolved to torch classes:
:func:`sb3_policy_kwargs`), ``log_std_init`` and ``zero_init_residual`` applied, and with ``privileged_critic``
:class:`train.policies.AsymmetricActorCriticPolicy`. :func:`load_run_model` loads one of a run's model files with
its pickled entries rebuilt from the config (:func:`train.artifacts.load_model`). :func:`actor_parameters` are
what the critic warm-up freezes. :func:`check_device` refuses a device torch cannot use here.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import torch

from train.artifacts import load_model
from train.callees import ACTIVATIONS, OPTIMIZERS, algorithm_class
from train.config import Config
from train.env_stack import critic_dim

__all__ = [
    "actor_parameters",
    "build_model",
    "check_device",
    "load_run_model",
    "sb3_algo_kwargs",
    "sb3_policy_kwargs",
]


def build_model(config: Config, env: Any, tensorboard_log: str | None = None, device: str = "cpu") -> Any:
    """The SB3 model of ``config`` on ``env``, with the initialization options applied."""
    kwargs = sb3_algo_kwargs(config)
    policy: Any = config.algo.policy
    policy_kwargs = sb3_policy_kwargs(config)
    if config.privileged_critic:
        from train.policies import AsymmetricActorCriticPolicy

        policy = AsymmetricActorCriticPolicy
        policy_kwargs["actor_dim"] = env.observation_space.shape[0] - critic_dim(config)
    model = algorithm_class(config.algo.name)(
        policy,
        env,
        seed=config.seed,
        device=device,
        tensorboard_log=tensorboard_log,
        policy_kwargs=policy_kwargs,
        **kwargs,
    )
    _initialize(model, config)
    return model


def _initialize(model: Any, config: Config) -> None:
    policy = model.policy
    with torch.no_grad():
        if config.algo.name == "sac":
            actor = policy.actor
            if config.zero_init_residual:
                actor.mu.weight.zero_()
                actor.mu.bias.zero_()
            if config.log_std_init is not None and not actor.use_sde:  # state-dependent std: start at exp(init)
                actor.log_std.weight.zero_()
                actor.log_std.bias.fill_(config.log_std_init)
        elif config.zero_init_residual:
            policy.action_net.weight.zero_()
            policy.action_net.bias.zero_()


def actor_parameters(model: Any) -> list[Any]:
    """Parameters of the actor only (frozen during the critic warm-up)."""
    policy = model.policy
    if hasattr(policy, "actor"):  # SAC
        return list(policy.actor.parameters())
    modules = [policy.mlp_extractor.policy_net, policy.action_net]
    if hasattr(policy, "lstm_actor") and not getattr(policy, "shared_lstm", False):
        modules.append(policy.lstm_actor)
    if not getattr(policy, "share_features_extractor", True):
        modules.append(policy.pi_features_extractor)
    params = [p for m in modules for p in m.parameters()]
    if isinstance(getattr(policy, "log_std", None), torch.nn.Parameter):
        params.append(policy.log_std)
    return params


def load_run_model(
    config: Config,
    path: Path,
    obs_space: Any,
    action_space: Any,
    *,
    trust_pickle: bool,
    critic_only: int | None = None,
    **kwargs: Any,
) -> Any:
    """The run's SB3 model in ``path``, its pickled entries rebuilt from ``config`` (:func:`train.artifacts.
    load_model`). ``critic_only``: the entries at the end of ``obs_space`` that only the critic reads (default:
    this build's, :func:`train.env_stack.critic_dim`)."""
    cls = algorithm_class(config.algo.name)
    policy_kwargs = sb3_policy_kwargs(config)
    if config.privileged_critic:
        from train.policies import AsymmetricActorCriticPolicy

        policy_class: Any = AsymmetricActorCriticPolicy
        policy_kwargs["actor_dim"] = obs_space.shape[0] - (critic_dim(config) if critic_only is None else critic_only)
    else:
        policy_class = cls.policy_aliases.get(config.algo.policy, None)
        if policy_class is None:
            raise ValueError(f"{path}: algo.policy {config.algo.policy!r} is not a policy of {cls.__name__}")
    algo_kwargs = sb3_algo_kwargs(config)
    if config.algo.name == "sac":  # (SB3's off-policy constructor adds it)
        policy_kwargs["use_sde"] = bool(algo_kwargs.get("use_sde", False))
    return load_model(cls, path, policy_class=policy_class, policy_kwargs=policy_kwargs, algo_kwargs=algo_kwargs,
                      observation_space=obs_space, action_space=action_space, trust_pickle=trust_pickle,
                      **kwargs)  # fmt: skip


def check_device(device: str) -> str:
    """``device`` if torch can use it here (``auto``, ``cpu``, ``cuda``, ``cuda:N``, ``mps``); else a ValueError
    naming it (SB3 itself would fail late, or fall back to the CPU without a word)."""
    if device == "auto":
        return device
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError, ValueError):
        raise ValueError(f"--device {device!r}: not a torch device; use cpu, cuda, cuda:N, mps or auto") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"--device {device!r}: CUDA is not available here (torch.cuda.is_available() is False)")
    if dev.type == "cuda" and dev.index is not None and dev.index >= torch.cuda.device_count():
        raise ValueError(f"--device {device!r}: there are {torch.cuda.device_count()} CUDA devices")
    if dev.type == "mps" and not torch.backends.mps.is_available():
        raise ValueError(f"--device {device!r}: MPS is not available here")
    if dev.type not in ("cpu", "cuda", "mps"):
        raise ValueError(f"--device {device!r}: the trainer runs on cpu, cuda or mps")
    return device


def sb3_policy_kwargs(config: Config) -> dict[str, Any]:
    """``policy_kwargs`` for the SB3 constructor: names resolved to torch classes, ``log_std_init`` added (for
    the Gaussian policies of PPO and RecurrentPPO, and for SAC with gSDE; SAC's state-dependent std is
    initialized by the trainer)."""
    kw = copy.deepcopy(config.policy_kwargs)
    if "activation_fn" in kw:
        kw["activation_fn"] = getattr(torch.nn, ACTIVATIONS[kw["activation_fn"]])
    if "optimizer_class" in kw:
        kw["optimizer_class"] = getattr(torch.optim, OPTIMIZERS[kw["optimizer_class"]])
    if config.log_std_init is not None and (config.algo.name != "sac" or config.algo.get("use_sde")):
        kw["log_std_init"] = config.log_std_init
    return kw


def sb3_algo_kwargs(config: Config) -> dict[str, Any]:
    """The algorithm's constructor keyword arguments (without ``policy``), as SB3 expects them (tuples kept)."""
    return {key: value for key, value in config.algo.kwargs.items() if key != "policy"}
