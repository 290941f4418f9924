"""The config sections that are keyword arguments of other code, as models built from that code's signature.

Each is an :class:`train.arguments.Arguments` model (:func:`train.arguments.arguments_model`), read from the
callee without calling it and cached per callee:

==========================  ======================================================  ==========================
 section                     checked against                                         model
==========================  ======================================================  ==========================
 ``algo``                    the SB3 algorithm's constructor (:data:`ALGORITHMS`)    :func:`algo_arguments`
 ``policy_kwargs``           its policy class                                        :func:`policy_arguments`
 ``env.kwargs``              the env's vector env (and what it forwards to)          :func:`env_arguments`
 ``residual.base_kwargs``    the base controller's constructor                       :func:`base_arguments`
==========================  ======================================================  ==========================

Arguments that the trainer sets (``env``, ``seed``, ``policy_kwargs``, ``device``, ``num_envs``, ...) or that
``from_env`` takes from the env (nominal inertia, torque limit, control step) are refused with the reason.
"""

from __future__ import annotations

import functools
import importlib
import re
from typing import Annotated, Any, Literal

import gymnasium as gym
import pydantic

from quad_env.schema import resolve_target
from train.arguments import Arguments, arguments_model, field_error, in_range, signature, validate_arguments

__all__ = [
    "ACTIVATIONS",
    "ALGORITHMS",
    "OPTIMIZERS",
    "algo_arguments",
    "algorithm_class",
    "base_arguments",
    "env_arguments",
    "policy_arguments",
    "quad_env_ids",
]

ALGORITHMS: dict[str, tuple[str, str, str]] = {
    "ppo": ("stable_baselines3", "PPO", "MlpPolicy"),
    "sac": ("stable_baselines3", "SAC", "MlpPolicy"),
    "recurrent_ppo": ("sb3_contrib", "RecurrentPPO", "MlpLstmPolicy"),
}
"""Algorithm name -> (module, class, default policy)."""

ACTIVATIONS = {"tanh": "Tanh", "relu": "ReLU", "elu": "ELU", "leaky_relu": "LeakyReLU", "gelu": "GELU"}
"""``policy_kwargs.activation_fn`` by name -> the ``torch.nn`` class."""
OPTIMIZERS = {"adam": "Adam", "adamw": "AdamW", "rmsprop": "RMSprop", "sgd": "SGD"}
"""``policy_kwargs.optimizer_class`` by name -> the ``torch.optim`` class."""

Layers = list[Annotated[int, in_range(1)]]


# -- the SB3 algorithm and its policy ----------------------------------------------------------------------------------


def algorithm_class(name: str) -> type:
    """The SB3 algorithm class of ``name`` (ppo, sac, recurrent_ppo)."""
    if name not in ALGORITHMS:
        raise ValueError(f"algo.name: unknown algorithm {name!r}; valid: {', '.join(ALGORITHMS)}")
    module, cls, _ = ALGORITHMS[name]
    return getattr(importlib.import_module(module), cls)


_ALGO_REFUSED = {
    "env": "set by the trainer; use the env section",
    "seed": "set by the trainer; use the top-level seed",
    "policy_kwargs": "set by the trainer; use the top-level policy_kwargs section",
    "tensorboard_log": "set by the trainer (the run directory's tb/)",
    "device": "set by the trainer; use the --device option",
    "_init_setup_model": "set by the trainer",
    "kwargs": "not an SB3 argument: the SB3 arguments go in the algo section itself (algo.learning_rate)",
}


def _check_ent_coef(value: Any) -> Any:
    if isinstance(value, str) and not re.fullmatch(r"auto(_\d+(\.\d*)?([eE][-+]?\d+)?)?", value):
        raise field_error("must be a number, 'auto' or 'auto_<initial value>'")
    return value


def _check_train_freq(value: Any) -> Any:
    n, unit = value if isinstance(value, tuple) else (value, "step")
    if n < 1 or unit not in ("step", "episode"):
        raise field_error("expected n >= 1 or [n >= 1, 'step' | 'episode']")
    return value


_POSITIVE = in_range(0, lo_open=True)
_SB3_CHECKS = {
    **dict.fromkeys(("learning_rate", "n_steps", "batch_size", "n_epochs", "buffer_size", "gradient_steps"), _POSITIVE),
    **dict.fromkeys(("max_grad_norm", "target_kl", "clip_range", "clip_range_vf"), _POSITIVE),
    "gamma": in_range(0, 1, lo_open=True),
    "gae_lambda": in_range(0, 1),
    "tau": in_range(0, 1, lo_open=True),
    "ent_coef": pydantic.AfterValidator(_check_ent_coef),
    "train_freq": pydantic.AfterValidator(_check_train_freq),
}


@functools.cache
def algo_arguments(name: str) -> type[Arguments]:
    """The ``algo`` section of algorithm ``name``: its constructor's arguments (``policy`` one of its aliases),
    but those the trainer sets, with ranges for the usual numbers."""
    cls = algorithm_class(name)
    policy = {"policy": Literal[tuple(cls.policy_aliases)]}
    return arguments_model(
        f"{cls.__name__} arguments", [cls.__init__], refused=_ALGO_REFUSED, overrides=policy, checks=_SB3_CHECKS
    )


class _ActorCriticArch(Arguments):
    """``net_arch`` as a mapping for PPO and RecurrentPPO: the layer sizes of the actor and of the value net."""

    pi: Layers = []
    vf: Layers = []


class _SACArch(Arguments):
    """``net_arch`` as a mapping for SAC: the layer sizes of the actor and of the Q networks."""

    pi: Layers
    qf: Layers


def _net_arch(arch: type[Arguments]) -> Any:
    """``net_arch``: null, a list of layer sizes (shared by the actor and the critic) or an ``arch`` mapping."""
    layers = pydantic.TypeAdapter(Layers, config=pydantic.ConfigDict(strict=True))

    def check(value: Any) -> Any:
        if isinstance(value, dict):
            return validate_arguments(arch, value)
        return None if value is None else layers.validate_python(value)

    return Annotated[Any, pydantic.PlainValidator(check)]


@functools.cache
def policy_arguments(algo: str, policy: str) -> type[Arguments]:
    """``policy_kwargs`` of ``algo``'s policy alias ``policy``: activations and optimizers by name, ``net_arch`` a
    list or a mapping of layer sizes."""
    cls = algorithm_class(algo).policy_aliases[policy]
    return arguments_model(
        f"{cls.__name__} arguments",
        [cls.__init__],
        refused=dict.fromkeys(("observation_space", "action_space", "lr_schedule"), "supplied by SB3"),
        overrides={
            "activation_fn": Literal[tuple(ACTIVATIONS)],
            "optimizer_class": Literal[tuple(OPTIMIZERS)],
            "net_arch": _net_arch(_SACArch if algo == "sac" else _ActorCriticArch),
        },
    )


# -- the env -----------------------------------------------------------------------------------------------------------


def quad_env_ids() -> list[str]:
    """The ids of Gymnasium's registry whose env (and vector env, which the trainer builds) is quad_env's."""

    def in_quad_env(entry: Any) -> bool:
        module = entry.partition(":")[0] if isinstance(entry, str) else getattr(entry, "__module__", "")
        return module.split(".")[0] == "quad_env"

    return [i for i, s in gym.registry.items() if in_quad_env(s.entry_point) and in_quad_env(s.vector_entry_point)]


def _check_task(task: Any) -> Any:
    """A task preset name or a mapping of task fields (:func:`quad_env.tasks.get_task`: builds no env)."""
    from quad_env.tasks import get_task

    try:
        get_task(task)
    except (ValueError, TypeError) as err:
        raise field_error(str(err)) from None
    return task


_TRAINER_ENV_ARGS = ("autoreset_mode", "vectorization_mode", "render_mode")


@functools.cache
def env_arguments(env_id: str) -> type[Arguments]:
    """``env.kwargs`` of ``env_id``: its vector env's arguments (and, where it forwards ``**kwargs``, those of
    :func:`quad_env.env.make_core` and :class:`quad_env.core.TrackingCore`), but those the trainer sets."""
    from quad_env.core import TrackingCore
    from quad_env.env import make_core

    entry = gym.spec(env_id).vector_entry_point
    target = resolve_target(entry) if isinstance(entry, str) else entry
    fns = [target.__init__ if isinstance(target, type) else target]
    if any(p.kind is p.VAR_KEYWORD for p in signature(fns[0]).parameters.values()):
        fns += [make_core, TrackingCore.__init__]  # where the vector env forwards its other arguments
    trainer = "set by the trainer, not configurable"
    return arguments_model(
        f"{env_id} arguments",
        fns,
        refused={"num_envs": f"{trainer} (env.n_envs)", **dict.fromkeys(_TRAINER_ENV_ARGS, trainer)},
        checks={"task": pydantic.AfterValidator(_check_task)},
    )


# -- the residual's base controller ------------------------------------------------------------------------------------


@functools.cache
def base_arguments(base: str) -> type[Arguments]:
    """``residual.base_kwargs`` of the base ``"module:attr"``: its constructor's arguments but those that
    ``from_env`` takes from the env."""
    cls = resolve_target(base)
    return arguments_model(
        f"{base} arguments",
        [cls.__init__] if isinstance(cls, type) else [],
        refused=dict.fromkeys(("nominal_inertia", "max_torque", "dt"), "supplied by from_env (the env's task)"),
    )
