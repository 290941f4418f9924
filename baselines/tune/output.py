"""The output file ``<out>/<controller>.yaml``: the tuned kwargs after a comment header whose metadata block is
YAML (:func:`metadata`, :func:`render`), written atomically (:func:`write_tuned`) and read back
(:func:`read_metadata`). The suites' tuned files are such files: their format is fixed.
"""

from __future__ import annotations

import datetime
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from baselines.tune.errors import TuneError
from baselines.tune.gains import CONTROLLERS, Gain
from baselines.tune.search import SIGNIFICANT_DIGITS
from baselines.tune.tuning import TuneResult
from quad_env.benchmark import SEED_STRIDE, Suite
from quad_env.files import write_atomic

_META_BEGIN = "# --- metadata (YAML after stripping '# '; baselines.tune.read_metadata) ---"
_META_END = "# --- end metadata ---"


def _r(x: float) -> float:
    return float(f"{x:.6g}")


def metadata(result: TuneResult, suite: Suite, command: str) -> dict[str, Any]:
    """The header block of the output file (see :mod:`baselines.tune`)."""
    spec = CONTROLLERS[result.controller]
    return {
        "tuned_by": "baselines.tune",
        "controller": result.controller,
        "policy": result.policy,
        "policy_source_sha256": result.source_sha256,
        "kwargs_file_of": spec.tuned_entrant,
        "published_entrant": spec.published_entrant,
        "objective": (
            "leaderboard overall score: geometric mean over the tasks of exp(IQM of the per-episode log(IAE / IAE of "
            f"{suite.reference})) (lower is better; 1 = the reference), on the tuning seeds below"
        ),
        "objective_published": _r(result.objective_published),
        "objective_tuned": _r(result.objective_tuned),
        "gains_published": result.gains_published,
        "gains_tuned": result.gains_tuned,
        "scores_published": {t: _r(v) for t, v in result.scores_published.items()},
        "scores_tuned": {t: _r(v) for t, v in result.scores_tuned.items()},
        "bounds": {g.name: [g.low, g.high] for g in spec.gains},
        "units": {g.name: g.unit for g in spec.gains if g.unit},
        "sets": {g.name: _setting(g) for g in spec.gains if g.target or g.axes},
        "method": (
            "scipy.optimize.minimize Nelder-Mead in log-gain space from the published gains, initial simplex "
            f"{_factors(spec.gains)}, bounds clipped, gains rounded to {SIGNIFICANT_DIGITS} significant digits, best "
            "evaluated point"
        ),
        "budget": result.budget,
        "evaluations": result.search.nfev,
        "stopped": result.search.message,
        "suite": {"name": suite.name, "version": suite.version, "digest": suite.digest(), "file": suite.path},
        "reference": suite.reference,
        "tasks": result.tasks,
        "episodes": result.episodes,
        "steps": result.steps,
        "transient_s": suite.transient,
        "seed_offset": result.seed_offset,
        "seed_rule": f"task k (suite index) resets with seed_offset + {SEED_STRIDE} k; env i gets that + i",
        "seeds": result.seeds,
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "command": command,
        "wall_time_s": round(result.wall_time_s, 1),
    }


def _factors(gains: Sequence[Gain]) -> str:
    """The initial simplex's steps in words: ``+35 % per gain`` or ``+35 % per gain, x4 on observer_bound_...``."""
    other = [f"x{g.factor:g} on {g.name}" for g in gains if g.factor != 1.35]
    return ", ".join(["+35 % per gain", *other])


def _setting(g: Gain) -> str:
    """What a gain sets, for the metadata: ``observer_bound[0, 1]``, ``attitude_filter.rate_cutoff``."""
    axes = f"[{', '.join(map(str, g.axes))}]" if g.axes else ""
    return ".".join(g.path) + axes


def render(kwargs: Mapping[str, Any], meta: Mapping[str, Any]) -> str:
    """The output file's text: comment header with the metadata block, then the kwargs mapping."""
    header = [
        f"# Gains of {meta.get('policy', '?')}, tuned by baselines.tune on the tuning seeds:",
        f"# the kwargs_file of the leaderboard entrant {meta.get('kwargs_file_of', '?')}. Objective (leaderboard score "
        f"vs {meta.get('reference', '?')}):",
        f"# published {meta.get('objective_published', '?')} -> tuned {meta.get('objective_tuned', '?')}. "
        "Regenerate with the command below.",
    ]
    block = yaml.safe_dump(dict(meta), sort_keys=False, default_flow_style=None, width=110, allow_unicode=True)
    lines = [*header, "#", _META_BEGIN, *(f"# {line}".rstrip() for line in block.splitlines()), _META_END, ""]
    body = yaml.safe_dump(dict(kwargs), sort_keys=False, default_flow_style=False)
    return "\n".join(lines) + "\n" + body


def write_tuned(path: str | Path, kwargs: Mapping[str, Any], meta: Mapping[str, Any]) -> Path:
    """Write the kwargs file atomically: temporary file in the same directory, fsync, ``os.replace``. On any failure
    the temporary file is removed and an existing file stays as it was."""
    path = Path(path)
    text = render(kwargs, meta)
    loaded = yaml.safe_load(text)
    if loaded != dict(kwargs):  # the header must stay comments: the file is exactly the kwargs
        raise TuneError(f"internal error: {path} would not load as the kwargs mapping")
    write_atomic(path, text)
    return path


def read_metadata(path: str | Path) -> dict[str, Any]:
    """The metadata block of a file written by :func:`write_tuned`."""
    lines = Path(path).read_text(encoding="utf-8").splitlines()
    try:
        begin, end = lines.index(_META_BEGIN), lines.index(_META_END)
    except ValueError:
        raise TuneError(f"{path} has no baselines.tune metadata block") from None
    block = [line[2:] if line.startswith("# ") else line[1:] for line in lines[begin + 1 : end]]
    return yaml.safe_load("\n".join(block)) or {}
