"""A run directory's files, read without running code that is in them.

A stable-baselines3 ``model.zip`` holds the weights (``*.pth``, read by ``torch.load(weights_only=True)``, which
unpickles tensors only) and a JSON ``data`` entry in which SB3 stores every non-JSON attribute of the model
pickled (cloudpickle, base64): the policy class, ``policy_kwargs``, the spaces, the schedules, buffers. Unpickling
runs whatever the pickle names, so a model zip, a pickled VecNormalize or a pickled replay buffer from someone else
is code. Here:

* :func:`load_model` loads a run's model with every pickled entry of ``data`` rebuilt from the run's
  ``config.yaml`` and the env instead (SB3's ``custom_objects``: those keys are never unpickled); an entry it
  cannot rebuild, or a ``policy_kwargs`` that differs from the config's, is refused unless ``trust_pickle``;
* the observation-normalization statistics (:class:`Normalizer`) and SAC's replay buffer
  (:func:`save_replay_buffer`, :func:`load_replay_buffer`) are ``.npz`` files read with ``allow_pickle=False``;
  the ``.pkl`` files of older runs load only with ``trust_pickle``;
* :func:`read_json` names the file it cannot decode, and :func:`inside` keeps a path read from a run's file
  inside the run.

``trust_pickle=True`` (``--trust-pickle`` with a training CLI's ``--resume``) means: the files come from someone
you trust; then a ``.pkl`` is unpickled and a model zip is loaded as SB3 loads it.
"""

from __future__ import annotations

import inspect
import io
import json
import pickle
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from quad_env.files import write_atomic

__all__ = [
    "NORMALIZER_SUFFIX",
    "Normalizer",
    "UntrustedFileError",
    "inside",
    "load_model",
    "load_replay_buffer",
    "read_json",
    "save_replay_buffer",
    "stored_shape",
]

NORMALIZER_SUFFIX = ".npz"
"""The normalization statistics' file suffix (``vecnormalize.npz``); ``.pkl``: an older run's pickled VecNormalize."""

TRUST_HINT = (
    "unpickling runs any code the file holds: pass trust_pickle=True (--trust-pickle) only for files from someone "
    "you trust"
)


class UntrustedFileError(ValueError):
    """A file that only unpickling could read, refused without ``trust_pickle``; the message names it and says why."""


def read_json(path: str | Path) -> Any:
    """The JSON document in ``path``; a ValueError naming the file if it is not JSON (FileNotFoundError as is)."""
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ValueError(f"{path}: not a valid JSON file ({err})") from None
    except IsADirectoryError:
        raise ValueError(f"{path}: a directory, not a JSON file") from None


def inside(directory: Path, name: Any, where: str) -> Path:
    """``directory / name`` if ``name`` is a string naming a path inside ``directory`` (after resolving links and
    ``..``); else a ValueError naming ``where`` (the file that holds ``name``)."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"{where}: expected a file name, got {name!r}")
    path = directory / name
    if not path.resolve().is_relative_to(directory.resolve()):
        raise ValueError(f"{where}: {name!r} points outside {directory}; a run's files name files inside it")
    return path


def _refuse_pickle(path: Path, what: str) -> None:
    raise UntrustedFileError(f"{path}: {what} is a pickle; {TRUST_HINT}")


def _unpickle(path: Path) -> Any:
    try:
        with open(path, "rb") as f:
            return pickle.load(f)  # noqa: S301 (trust_pickle: the caller trusts the file)
    except (pickle.UnpicklingError, EOFError, AttributeError, ImportError, IndexError, TypeError, ValueError) as err:
        raise ValueError(f"{path}: not a readable pickle ({type(err).__name__}: {err})") from None


def _read_npz(path: Path, what: str) -> dict[str, np.ndarray]:
    """The arrays of the ``.npz`` file ``path``, read without pickle (an object array is refused); errors name the
    file and say it is not ``what``."""
    try:
        with np.load(path, allow_pickle=False) as data:
            return {name: data[name] for name in data.files}
    except FileNotFoundError:
        raise
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as err:
        raise ValueError(f"{path}: not a readable {what} ({err})") from None


# -- normalization statistics ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Normalizer:
    """VecNormalize's statistics and settings, frozen: ``normalize_obs`` is ``VecNormalize.normalize_obs``."""

    obs_mean: np.ndarray  # (d,) running mean of the model's inputs
    obs_var: np.ndarray  # (d,) their running variance
    obs_count: float  # samples behind the two
    ret_mean: np.ndarray  # () running mean of the discounted return (reward normalization)
    ret_var: np.ndarray  # () its variance
    ret_count: float
    clip_obs: float  # normalized inputs are clipped to [-clip_obs, clip_obs]
    clip_reward: float
    epsilon: float  # added to the variances
    gamma: float  # the return's discount
    norm_obs: bool
    norm_reward: bool

    @classmethod
    def of(cls, vecnorm: Any) -> Normalizer:
        """The statistics of a ``VecNormalize``."""
        obs, ret = vecnorm.obs_rms, vecnorm.ret_rms
        return cls(np.array(obs.mean, np.float64), np.array(obs.var, np.float64), float(obs.count),
                   np.array(ret.mean, np.float64), np.array(ret.var, np.float64), float(ret.count),
                   float(vecnorm.clip_obs), float(vecnorm.clip_reward), float(vecnorm.epsilon), float(vecnorm.gamma),
                   bool(vecnorm.norm_obs), bool(vecnorm.norm_reward))  # fmt: skip

    def normalize_obs(self, obs: np.ndarray) -> np.ndarray:
        """Normalized observations (float32), as ``VecNormalize.normalize_obs`` gives them."""
        if not self.norm_obs:
            return np.array(obs)
        scaled = (obs - self.obs_mean) / np.sqrt(self.obs_var + self.epsilon)
        return np.clip(scaled, -self.clip_obs, self.clip_obs).astype(np.float32)

    def apply_to(self, vecnorm: Any, where: Path | str = "") -> None:
        """Put these statistics into a ``VecNormalize`` built for the same observations."""
        if vecnorm.obs_rms.mean.shape != self.obs_mean.shape:
            raise ValueError(
                f"{where}: statistics of {self.obs_mean.shape[0]} observation entries, the env has "
                f"{vecnorm.obs_rms.mean.shape[0]}"
            )
        vecnorm.obs_rms.mean, vecnorm.obs_rms.var, vecnorm.obs_rms.count = (
            self.obs_mean.copy(), self.obs_var.copy(), self.obs_count)  # fmt: skip
        vecnorm.ret_rms.mean, vecnorm.ret_rms.var, vecnorm.ret_rms.count = (
            self.ret_mean.copy(), self.ret_var.copy(), self.ret_count)  # fmt: skip

    def save(self, path: Path) -> None:
        """Write the statistics to ``path`` (``.npz``, atomically)."""
        buf = io.BytesIO()
        np.savez(buf, **{name: np.asarray(getattr(self, name)) for name in self.__dataclass_fields__})
        write_atomic(path, buf.getvalue())

    @classmethod
    def load(cls, path: Path, trust_pickle: bool = False) -> Normalizer:
        """The statistics in ``path``: an ``.npz`` (read without pickle), or with ``trust_pickle`` an older run's
        pickled VecNormalize (``.pkl``); every error names the file."""
        if path.suffix != NORMALIZER_SUFFIX:
            if not trust_pickle:
                _refuse_pickle(path, "this VecNormalize file (an older run's)")
            vecnorm = _unpickle(path)
            if not hasattr(vecnorm, "obs_rms"):
                raise ValueError(f"{path}: holds a {type(vecnorm).__name__}, not VecNormalize statistics")
            return cls.of(vecnorm)
        arrays = _read_npz(path, ".npz of normalization statistics")
        missing = [name for name in cls.__dataclass_fields__ if name not in arrays]
        if missing:
            raise ValueError(f"{path}: normalization statistics without {', '.join(map(repr, missing))}")
        return cls._checked(arrays, path)

    @classmethod
    def _checked(cls, a: Mapping[str, np.ndarray], path: Path) -> Normalizer:
        def number(name: str, kind: str = "f") -> Any:
            value = a[name]
            if value.shape != () or value.dtype.kind not in ("b" if kind == "b" else "fiu"):
                raise ValueError(f"{path}: {name} must be a {'bool' if kind == 'b' else 'number'}, got {value!r}")
            return bool(value) if kind == "b" else float(value)

        def vector(name: str, length: int | None = None) -> np.ndarray:
            value = a[name]
            if value.dtype.kind not in "fiu" or value.ndim > 1 or (length is not None and value.shape != (length,)):
                raise ValueError(f"{path}: {name} must be a vector of numbers (shape {value.shape}, {value.dtype})")
            if not np.all(np.isfinite(value)):
                raise ValueError(f"{path}: {name} is not finite")
            return np.array(value, np.float64)

        mean = vector("obs_mean")
        var = vector("obs_var", len(mean) if mean.ndim else None)
        out = cls(mean, var, number("obs_count"), vector("ret_mean"), vector("ret_var"), number("ret_count"),
                  number("clip_obs"), number("clip_reward"), number("epsilon"), number("gamma"),
                  number("norm_obs", "b"), number("norm_reward", "b"))  # fmt: skip
        if np.any(out.obs_var < 0) or np.any(out.ret_var < 0) or not out.epsilon > 0 or not out.clip_obs > 0:
            raise ValueError(f"{path}: negative variances, or epsilon or clip_obs not positive")
        return out


# -- the replay buffer -----------------------------------------------------------------------------------------

_BUFFER_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


def save_replay_buffer(buffer: Any, path: Path) -> None:
    """SAC's replay buffer as an ``.npz`` (its arrays, position and fill state), written atomically."""
    arrays = {name: getattr(buffer, name) for name in _BUFFER_ARRAYS if getattr(buffer, name, None) is not None}
    buf = io.BytesIO()
    np.savez(buf, pos=np.int64(buffer.pos), full=np.bool_(buffer.full), **arrays)
    write_atomic(path, buf.getvalue())


def load_replay_buffer(model: Any, path: Path, trust_pickle: bool = False) -> None:
    """Fill ``model.replay_buffer`` (built by the model for its config) from ``path``: an ``.npz`` of
    :func:`save_replay_buffer`, or with ``trust_pickle`` an older run's pickle (SB3's ``load_replay_buffer``)."""
    if path.suffix != ".npz":
        if not trust_pickle:
            _refuse_pickle(path, "this replay buffer (an older run's)")
        model.load_replay_buffer(path)
        return
    buffer = model.replay_buffer
    data = _read_npz(path, ".npz replay buffer")
    names = ["pos", "full", *(name for name in _BUFFER_ARRAYS if getattr(buffer, name, None) is not None)]
    missing = [name for name in names if name not in data]
    if missing:
        raise ValueError(f"{path}: a replay buffer without {', '.join(map(repr, missing))}")
    for name in names[2:]:
        target, value = getattr(buffer, name), data[name]
        if value.shape != target.shape or value.dtype.kind not in "biuf":
            raise ValueError(
                f"{path}: {name} has shape {value.shape} ({value.dtype}), the model's buffer {target.shape} (numbers)"
            )
    pos, full = data["pos"], data["full"]
    if pos.shape != () or pos.dtype.kind not in "iu" or not 0 <= int(pos) < buffer.buffer_size:
        raise ValueError(f"{path}: pos must be an integer in [0, {buffer.buffer_size}), got {pos!r}")
    if full.shape != () or full.dtype.kind != "b":
        raise ValueError(f"{path}: full must be a bool, got {full!r}")
    for name in names[2:]:
        getattr(buffer, name)[...] = data[name]
    buffer.pos, buffer.full = int(pos), bool(full)


# -- the model -----------------------------------------------------------------------------------------------

_RUNTIME = ("_last_obs", "_last_episode_starts", "_last_original_obs", "ep_info_buffer", "ep_success_buffer",
            "_last_lstm_states", "lr_schedule")  # fmt: skip
"""Pickled entries of a model's data that SB3 rebuilds itself (``_setup_model``, ``learn``) when they are None."""


def _model_data(path: Path) -> dict[str, Any]:
    """The JSON ``data`` entry of a model zip, unpickling nothing; errors name the file."""
    try:
        with zipfile.ZipFile(path) as archive:
            text = archive.read("data").decode("utf-8")
        data = json.loads(text)
    except FileNotFoundError:
        raise
    except KeyError:
        raise ValueError(
            f"{path}: not a stable-baselines3 model zip (no 'data' entry: truncated, or not a model)"
        ) from None
    except (zipfile.BadZipFile, OSError, EOFError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ValueError(f"{path}: not a readable stable-baselines3 model zip ({type(err).__name__}: {err})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: not a stable-baselines3 model (its data is not a JSON object)")
    return data


def stored_shape(path: Path, key: str) -> tuple[int, ...] | None:
    """The shape of the space ``key`` (``"observation_space"``, ``"action_space"``) as a model zip describes it
    next to its pickle, read without unpickling; None if the zip does not describe it."""
    shape = _model_data(path).get(key, {})
    shape = shape.get("_shape") if isinstance(shape, dict) else None
    if not isinstance(shape, list) or not all(isinstance(n, int) and not isinstance(n, bool) for n in shape):
        return None
    return tuple(shape)


def _serialized(value: Any) -> bool:
    return isinstance(value, dict) and ":serialized:" in value


def _stored_repr(value: Any) -> Any:
    """How SB3's ``data_to_json`` describes an entry of a pickled dict next to the pickle: JSON as JSON, else str."""
    try:
        return json.loads(json.dumps(value))
    except (TypeError, ValueError, OverflowError):
        return str(value)


def _constructor_defaults(cls: type) -> dict[str, Any]:
    params = {}
    for klass in reversed(cls.__mro__):
        init = klass.__dict__.get("__init__")
        if init is not None:
            params.update({k: p.default for k, p in inspect.signature(init).parameters.items()
                           if p.default is not inspect.Parameter.empty})  # fmt: skip
    return params


def load_model(
    cls: type,
    path: Path,
    *,
    policy_class: Any,
    policy_kwargs: Mapping[str, Any],
    algo_kwargs: Mapping[str, Any],
    observation_space: Any,
    action_space: Any,
    env: Any = None,
    trust_pickle: bool = False,
    **load_kwargs: Any,
) -> Any:
    """``cls.load(path, env, **load_kwargs)`` with every pickled entry of the zip's data replaced by what the run's
    config gives (``policy_class``, ``policy_kwargs``, the algorithm's keyword arguments, the spaces) or left for
    SB3 to rebuild (buffers, last observations, the learning-rate schedule), so that nothing is unpickled. Refused
    (:class:`UntrustedFileError`) if the zip pickles an entry not rebuilt here, or if what the zip says of its
    ``policy_kwargs`` and spaces differs from the rebuilt ones, unless ``trust_pickle`` (then SB3 loads the zip as
    it is). Every error names the file."""
    data = _model_data(path)
    if trust_pickle:
        return _sb3_load(cls, path, env=env, **load_kwargs)
    defaults = _constructor_defaults(cls)
    rebuilt: dict[str, Any] = {
        "policy_class": policy_class,
        "policy_kwargs": dict(policy_kwargs),
        "observation_space": observation_space,
        "action_space": action_space,
        **dict.fromkeys(_RUNTIME),
    }
    custom: dict[str, Any] = {}
    for key, value in data.items():
        if not _serialized(value):
            continue
        if key in rebuilt:
            custom[key] = rebuilt[key]
        elif key in algo_kwargs:
            custom[key] = algo_kwargs[key]
        elif key in defaults:
            custom[key] = defaults[key]
        else:
            raise UntrustedFileError(
                f"{path}: its entry {key!r} is pickled and cannot be rebuilt from the run's config; {TRUST_HINT}"
            )
    _check_described(path, data, "policy_kwargs", custom.get("policy_kwargs"))
    for key in ("observation_space", "action_space"):
        stored = data.get(key)
        if isinstance(stored, dict) and stored.get("_shape") != list(rebuilt[key].shape):
            raise ValueError(
                f"{path}: the model's {key} has shape {stored.get('_shape')}, the run's config and the env give "
                f"{list(rebuilt[key].shape)} (another env or other residual options?)"
            )
    return _sb3_load(cls, path, env=env, custom_objects=custom, **load_kwargs)


def _check_described(path: Path, data: Mapping[str, Any], key: str, rebuilt: Any) -> None:
    """Refuse a pickled dict entry whose JSON description differs from the rebuilt value (the model was trained
    with other settings than the config says)."""
    stored = data.get(key)
    if not _serialized(stored) or rebuilt is None:
        return
    described = {k: v for k, v in stored.items() if k not in (":type:", ":serialized:")}
    mine = {k: _stored_repr(v) for k, v in rebuilt.items()}
    diff = sorted(k for k in set(described) | set(mine) if described.get(k, "<absent>") != mine.get(k, "<absent>"))
    if diff:
        stored_text = {k: described.get(k) for k in diff}
        config_text = {k: mine.get(k) for k in diff}
        raise UntrustedFileError(
            f"{path}: its {key} differ from the run's config.yaml in {', '.join(diff)} (stored {stored_text}, "
            f"config {config_text}); {TRUST_HINT}"
        )


def _sb3_load(cls: type, path: Path, **kwargs: Any) -> Any:
    try:
        return cls.load(path, **kwargs)
    except (
        AssertionError, KeyError, EOFError, zipfile.BadZipFile, RuntimeError, ValueError, pickle.UnpicklingError
    ) as err:  # fmt: skip
        raise ValueError(f"{path}: not a loadable stable-baselines3 model ({type(err).__name__}: {err})") from None
