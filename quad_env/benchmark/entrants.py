"""Entrants: resolving ``"module:attr"`` names, trained models of run directories, kwargs, building policies.

Entrants are named by strings and imported only when the CLI runs (:func:`resolve`), so ``quad_env`` never imports
``baselines`` or ``train``. A trained model is a run directory holding ``policy.json`` with
``{"loader": "module:attr"}``, or a ``.zip`` in it or in its ``checkpoints/`` (:func:`model_entrant`); optional keys
``"name"`` (default: the directory's name) and ``"privileged"``. A run directory is the entrant ``<name>``; one of
its model files is ``<name>-best`` (``best_model.zip``), ``<name>-final`` (``model.zip``), ``<name>-steps<N>``
(``checkpoints/model_<N>.zip``) or ``<name>-<stem>``, so a checkpoint never takes the row of its run.

A run directory may come from someone else, so its ``policy.json`` does not choose what code runs: its ``loader``
must be one of :func:`loaders` -- the project's (:data:`PROJECT_LOADERS`) or one that an installed package declares
as an entry point of the group :data:`LOADER_GROUP` (installing the package is trusting it), e.g. in its
``pyproject.toml``::

    [project.entry-points."quad_env.loaders"]
    my_agents = "my_agents.load:load_policy"     # policy.json: {"loader": "my_agents.load:load_policy"}

A loader is called as ``loader(model_path, env)``, and as ``loader(model_path, env, trust_pickle=True)`` for the
entrant of ``model_entrant(path, trust_pickle=True)``: then it may unpickle the run's files, which runs any code
they hold (see ``train.load_policy``).
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from dataclasses import dataclass
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from quad_env.benchmark.schema import (
    Entrant,
    KwargsFile,
    LeaderboardError,
    ModelEntrant,
    RunPolicy,
)
from quad_env.schema import build_from_env, load_yaml, resolve_target, validate
from quad_env.vector_env import QuadSO3TrackVectorEnv

__all__ = [
    "LOADER_GROUP",
    "PROJECT_LOADERS",
    "Prepared",
    "TrustedModelEntrant",
    "effective_kwargs",
    "loaders",
    "model_entrant",
    "prepare",
    "resolve",
]

PROJECT_LOADERS = ("train.common:load_policy", "train.export:load_export")
"""The project's model loaders, as ``policy.json`` names them: ``train``'s runs, and exported controllers
(``python -m train.export``; an ONNX export is data, a C export is code and needs ``trust_pickle``)."""

LOADER_GROUP = "quad_env.loaders"
"""The entry-point group of the model loaders that installed packages declare; the entry point's value is the
``"module:attr"`` that ``policy.json`` names."""


def resolve(target: str, who: str) -> Any:
    """Import ``"module:attr"`` (:func:`quad_env.schema.resolve_target`) and check it is callable; errors are
    LeaderboardErrors that name ``who``."""
    try:
        obj = resolve_target(target)
    except ValueError as err:
        raise LeaderboardError(f"{who}: {err}") from None
    if not callable(obj):
        raise LeaderboardError(f"{who}: {target!r} is not callable (need a class with from_env or a factory)")
    return obj


def loaders() -> dict[str, Callable[[], Any]]:
    """``{"module:attr": load}`` of the loaders ``policy.json`` may name: :data:`PROJECT_LOADERS` and the entry
    points of :data:`LOADER_GROUP`; ``load()`` imports the loader (nothing is imported before)."""
    known: dict[str, Callable[[], Any]] = {}
    for ep in entry_points(group=LOADER_GROUP):
        known.setdefault(ep.value.replace(" ", ""), ep.load)
    for target in PROJECT_LOADERS:
        known[target] = lambda target=target: resolve(target, f"the project's loader {target!r}")
    return known


def _loader(target: str, where: str) -> Callable[[], Any]:
    """The import of a ``policy.json`` loader, if it is one of :func:`loaders`; else a LeaderboardError (a
    ValueError) naming ``where``, the key and the allowed values."""
    known = loaders()
    if target not in known:
        raise LeaderboardError(
            f"{where}: loader: {target!r} is not a known model loader; allowed: {', '.join(sorted(known))} (the "
            f"project's, and the entry points of group {LOADER_GROUP!r} of installed packages): a run directory "
            "does not choose which code runs"
        )
    return known[target]


class TrustedModelEntrant(ModelEntrant):
    """A :class:`~quad_env.benchmark.schema.ModelEntrant` whose loader may unpickle the run's files
    (``model_entrant(path, trust_pickle=True)``)."""

    trust_pickle: bool = True


def model_entrant(path: str | Path, *, trust_pickle: bool = False) -> ModelEntrant:
    """The entrant for ``--model PATH`` (a run directory, or a ``.zip`` in one or in its ``checkpoints/``), from
    the run's ``policy.json``, whose ``loader`` must be one of :func:`loaders`. ``trust_pickle``: the loader may
    unpickle the run's files, which runs any code they hold (only for runs from someone you trust)."""
    given = Path(path)
    if given.is_dir():
        run_dir = given
    elif given.is_file() and given.suffix == ".zip":
        run_dir = next((d for d in given.parents[:2] if (d / "policy.json").is_file()), given.parent)
    elif not given.exists():
        raise LeaderboardError(f"--model {given}: no such file or directory")
    else:
        raise LeaderboardError(f"--model {given}: expected a run directory or a .zip model file")
    meta_path = run_dir / "policy.json"
    if not meta_path.is_file():
        raise LeaderboardError(
            f"--model {given}: {meta_path} not found (a run directory names its loader there: "
            '{"loader": "module:attr"})'
        )
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise LeaderboardError(f"--model {given}: cannot read {meta_path}: {err}") from None
    run = validate(RunPolicy, meta, f"--model {given}: {meta_path}")
    _loader(run.loader, f"--model {given}: {meta_path}")
    name = run.name if run.name is not None else run_dir.resolve().name
    return (TrustedModelEntrant if trust_pickle else ModelEntrant)(
        name=name if given.is_dir() else f"{name}-{_model_label(given.stem)}",
        policy=run.loader,
        privileged=run.privileged,
        model=str(given.resolve()),
        run_dir=str(run_dir.resolve()),
    )


def _model_label(stem: str) -> str:
    """What a model file of a run is, for its entrant's name (see the module docstring)."""
    steps = re.fullmatch(r"model_(\d+)", stem)
    return {"best_model": "best", "model": "final"}.get(stem) or (f"steps{steps[1]}" if steps else stem)


def effective_kwargs(entrant: Entrant, relative_to: str | Path | None = None) -> dict[str, Any] | None:
    """``kwargs`` with ``kwargs_file`` laid over them; None if the file does not exist (the entrant is skipped).

    A relative ``kwargs_file`` starts at ``relative_to`` (a suite's :attr:`~quad_env.benchmark.Suite.directory`;
    default the working directory)."""
    if entrant.kwargs_file is None:
        return dict(entrant.kwargs)
    path = Path(relative_to or ".") / entrant.kwargs_file  # an absolute kwargs_file stays as it is
    if not path.exists():
        return None
    extra = load_yaml(path, f"kwargs_file of entrant {entrant.name!r}")
    return {**entrant.kwargs, **validate(KwargsFile, extra, f"kwargs_file {path} of entrant {entrant.name!r}").root}


@dataclass(frozen=True)
class Prepared:
    """An entrant ready to run: ``make(env)`` builds its policy for an env."""

    entrant: Entrant
    kwargs: dict[str, Any]
    make: Callable[[QuadSO3TrackVectorEnv], Any]


def prepare(entrant: Entrant, kwargs: dict[str, Any]) -> Prepared:
    """Resolve the entrant's ``policy`` (imports it) and bind ``kwargs`` (see :func:`effective_kwargs`): a class
    with ``from_env`` is built by ``from_env(env, **kwargs)``, a factory by ``f(env, **kwargs)``
    (:func:`quad_env.schema.build_from_env`), a model's loader by ``loader(model_path, env)`` (one of
    :func:`loaders` only; with ``trust_pickle=True`` for a :class:`TrustedModelEntrant`)."""
    if isinstance(entrant, ModelEntrant):
        loader = _loader(entrant.policy, f"model {entrant.model} (policy.json of {entrant.run_dir})")()
        model = Path(entrant.model)
        if getattr(entrant, "trust_pickle", False):
            return Prepared(entrant, kwargs, lambda env: loader(model, env, trust_pickle=True))
        return Prepared(entrant, kwargs, lambda env: loader(model, env))
    obj = resolve(entrant.policy, f"entrant {entrant.name!r}")
    return Prepared(entrant, kwargs, lambda env: build_from_env(obj, env, kwargs))
