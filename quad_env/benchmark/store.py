"""The results of an output directory: reading, checking, merging and writing its results.json, under a lock.

A run's outcome reaches its ``--out`` directory through :func:`commit`: under a file lock on the directory
(:func:`locked`, :data:`LOCK_FILE`) the results.json there *now* is re-read, checked (:func:`check_mergeable`,
:func:`check_replacements`), the run's own document merged into it (:func:`merge_documents`) and the outputs
written (:func:`write_outputs`, atomically), and only then is the lock released. Two runs into one directory
that finish together therefore both keep their entrants: the second commit merges into what the first wrote.
:func:`merge_files` combines results.json files of several machines or directories the same way (the CLI's
``--merge``; :func:`combine` is its merge without files).

A results file to merge is checked per episode first (:func:`read_results_file`): each IAE a finite number >= 0,
and ``iae`` the sum of ``iae_transient`` and ``iae_tracking`` (to :data:`IAE_SUM_RTOL`); a file that fails is
refused, naming it and the field.

Merge rules, in both cases: documents merge only with equal results format, suite name, version, task digest and
run settings; an entrant in one document only is kept as it is; an entrant in both is a row of the *same origin*
(suite entrant, ad-hoc policy or model, :func:`origin`) or is replaced only when the caller allows it (``--replace``).
Which of two records of one entrant stays: the newer document's in a commit (the later commit wins), the one that
finished last in :func:`combine`. The ``runs`` lists are concatenated (a run record already present is not
repeated), every entrant's ``run`` index points into the combined list, and the scores are recomputed
(:func:`~quad_env.benchmark.scores.compute_scores`).
"""

from __future__ import annotations

import contextlib
import datetime
import json
import os
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any

import pydantic
from filelock import FileLock, Timeout

from quad_env.benchmark.html import render_html
from quad_env.benchmark.markdown import render_markdown
from quad_env.benchmark.schema import LeaderboardError
from quad_env.benchmark.scores import compute_scores
from quad_env.files import write_atomic_many

__all__ = [
    "HTML_FILE",
    "IAE_SUM_RTOL",
    "LOCK_FILE",
    "LOCK_TIMEOUT",
    "MARKDOWN_FILE",
    "RESULTS_FILE",
    "RESULTS_FORMAT",
    "ResultsLocked",
    "check_mergeable",
    "check_replacements",
    "combine",
    "commit",
    "describe_origin",
    "locked",
    "merge_documents",
    "merge_files",
    "origin",
    "read_results",
    "read_results_file",
    "results_path",
    "write_outputs",
]

RESULTS_FORMAT = 2
"""Layout version of results.json (not the suite's version). 2: paired scores with bootstrap CIs and pairwise wins
(:func:`~quad_env.benchmark.compute_scores`), transient IAEs that include the time after in-episode events; 1:
unpaired scores (ratios of IQM IAEs), transients of the episode's start only."""

RESULTS_FILE, MARKDOWN_FILE, HTML_FILE = "results.json", "leaderboard.md", "leaderboard.html"
"""The output files of a run, in its output directory."""

LOCK_FILE = ".results.json.lock"
"""The lock file in an output directory: held by a run (or a merge) while it reads, merges and writes the outputs.
The operating system releases it when its holder exits, however it exits, so a crashed run never leaves it held."""

LOCK_TIMEOUT = 300.0
"""Seconds :func:`locked` waits for another holder of the lock before it gives up (:class:`ResultsLocked`). A
holder keeps it only while it merges and renders the pages; waiting longer means that holder is stuck."""

_DERIVED = ("machine", "runs", "entrants", "scores", "ranking", "wins", "written")
"""The keys of a results document that a merge builds; the others (the header) are taken over as they are."""


IAE_SUM_RTOL = 1e-9
"""Relative tolerance of ``iae == iae_transient + iae_tracking`` per episode in a results file to merge (the two
parts are sums over complementary steps: they add up to round-off)."""

_IAE = Annotated[float, pydantic.Field(strict=True, ge=0.0, allow_inf_nan=False)]
"""An episode's IAE: a finite number >= 0 (not a string, bool or null)."""


class _Episodes(pydantic.BaseModel):
    """A task result's per-episode IAEs (its other metrics are not checked here)."""

    model_config = pydantic.ConfigDict(extra="allow")

    iae: list[_IAE]
    iae_transient: list[_IAE]
    iae_tracking: list[_IAE]

    @pydantic.model_validator(mode="after")
    def _parts_add_up(self) -> _Episodes:
        n = len(self.iae)
        if len(self.iae_transient) != n or len(self.iae_tracking) != n:
            raise ValueError(
                f"iae, iae_transient and iae_tracking must have one value per episode, got {n}, "
                f"{len(self.iae_transient)} and {len(self.iae_tracking)}"
            )
        parts = zip(self.iae, self.iae_transient, self.iae_tracking, strict=True)
        for i, (total, transient, tracking) in enumerate(parts):
            if abs(total - (transient + tracking)) > IAE_SUM_RTOL * max(total, transient + tracking):
                raise ValueError(
                    f"iae[{i}] = {total!r} is not iae_transient[{i}] + iae_tracking[{i}] = {transient!r} + "
                    f"{tracking!r} (to a relative {IAE_SUM_RTOL:g})"
                )
        return self


class _TaskResult(pydantic.BaseModel):
    model_config = pydantic.ConfigDict(extra="allow")

    episodes: _Episodes


class _EntrantResult(pydantic.BaseModel):
    model_config = pydantic.ConfigDict(extra="allow")

    tasks: dict[str, _TaskResult] = {}


class _Results(pydantic.BaseModel):
    model_config = pydantic.ConfigDict(extra="allow")

    entrants: dict[str, _EntrantResult]


def _check_episodes(doc: Mapping[str, Any], path: Path) -> None:
    """Refuse (LeaderboardError) a results document whose per-episode IAEs are not numbers >= 0 that add up
    (:class:`_Episodes`); the message names ``path`` and the first bad fields."""
    try:
        _Results.model_validate(doc)
    except pydantic.ValidationError as err:
        errors = err.errors(include_url=False)
        shown = []
        for e in errors[:3]:
            where = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in e["loc"]).lstrip(".")
            got = f" (got {e['input']!r})" if e["type"] != "value_error" else ""
            shown.append(f"{where}: {e['msg'].removeprefix('Value error, ')}{got}")
        more = f"; and {len(errors) - 3} more" if len(errors) > 3 else ""
        hint = "give a results.json a leaderboard run wrote"
        raise LeaderboardError(f"{path}: {'; '.join(shown)}{more}; {hint}") from None


class ResultsLocked(TimeoutError):
    """The lock of an output directory stayed held by another run for the whole timeout; the message names the
    lock file."""


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def _load(path: Path, what: str, hint: str) -> dict[str, Any]:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise LeaderboardError(f"cannot read {what}{path}: {err}; {hint}") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("entrants"), dict):
        raise LeaderboardError(f"{what}{path} is not a leaderboard results file; {hint}")
    return doc


def read_results(out_dir: Path) -> dict[str, Any] | None:
    """The results.json in ``out_dir``, or None if there is none."""
    path = Path(out_dir) / RESULTS_FILE
    if not path.exists():
        return None
    return _load(path, "the existing ", "remove it or use another --out")


def results_path(path: str | Path) -> Path:
    """The results.json that ``path`` names: the file itself, or the one in the directory ``path``;
    :data:`~quad_env.benchmark.schema.LeaderboardError` if there is none."""
    path = Path(path)
    if path.is_dir():
        if not (path / RESULTS_FILE).is_file():
            raise LeaderboardError(f"{path} is a directory without a {RESULTS_FILE}")
        return path / RESULTS_FILE
    if not path.is_file():
        raise LeaderboardError(f"{path}: no such file or directory")
    return path


def read_results_file(path: str | Path) -> dict[str, Any]:
    """The results document in the file ``path`` (or in ``path``/results.json), its per-episode IAEs checked (see
    the module docstring); the error names the file and the field."""
    path = results_path(path)
    doc = _load(path, "", "give a results.json a leaderboard run wrote")
    _check_episodes(doc, path)
    return doc


def check_mergeable(
    existing: Mapping[str, Any], header: Mapping[str, Any], path: Path, other: str | Path | None = None
) -> None:
    """Refuse (LeaderboardError) to merge into results of another suite, version, task digest or settings.

    ``existing`` is the document in ``path``, ``header`` that of the run (or, with ``other``, the document in the
    file ``other``: then the messages name both files). Every message names what differs."""
    hint = "results are only merged within one suite version and identical run settings; use another --out"
    this, now = ("this run", "now") if other is None else (str(other), f"in {other}")
    if existing.get("format") != RESULTS_FORMAT:
        raise LeaderboardError(
            f"{path} has results format {existing.get('format')!r}, not {RESULTS_FORMAT}: its scores and transient "
            f"IAEs are defined otherwise (format {RESULTS_FORMAT} pairs the episodes and counts the time after "
            f"in-episode events as transient); {hint}"
        )
    old, new = existing.get("suite") or {}, header.get("suite") or {}
    if old.get("name") != new.get("name"):
        raise LeaderboardError(f"{path} holds suite {old.get('name')!r}, {this} is suite {new.get('name')!r}; {hint}")
    if old.get("version") != new.get("version"):
        raise LeaderboardError(
            f"{path} holds suite {new.get('name')!r} version {old.get('version')!r}, {this} is version "
            f"{new.get('version')!r}; {hint}"
        )
    if old.get("digest") != new.get("digest"):
        what = f"since {path} was written" if other is None else f"between {other} and {path}"
        raise LeaderboardError(
            f"the tasks of suite {new.get('name')!r} version {new.get('version')!r} changed {what} "
            f"(digest {old.get('digest')} -> {new.get('digest')}): give the changed suite a new version; {hint}"
        )
    old_s, new_s = existing.get("settings") or {}, header.get("settings") or {}
    diff = [k for k in sorted(set(old_s) | set(new_s)) if old_s.get(k) != new_s.get(k)]
    if diff:
        changes = "; ".join(f"{k}: {old_s.get(k)!r} there, {new_s.get(k)!r} {now}" for k in diff)
        raise LeaderboardError(f"{path} was produced with other run settings ({changes}); {hint}")


def origin(record: Mapping[str, Any]) -> tuple[Any, Any]:
    """What an entrant's row is: its ``source`` (suite, policy, model) and its ``model`` (None but for models).
    A row is re-evaluated, or merged, only by a record of the same origin unless ``--replace`` says otherwise."""
    return record.get("source"), record.get("model")


def describe_origin(record: Mapping[str, Any]) -> str:
    """The origin in words: ``model <path>`` or ``<source> entrant <policy>``."""
    model = record.get("model")
    return f"model {model}" if model else f"{record.get('source')} entrant {record.get('policy')}"


def check_replacements(
    old: Mapping[str, Mapping[str, Any]], new: Mapping[str, Mapping[str, Any]], path: Path, replace: bool
) -> None:
    """Refuse (LeaderboardError, unless ``replace``) to put a record of ``new`` into the row of a record of ``old``
    (the entrants in ``path``) of the same name but another :func:`origin`."""
    clashes = [
        f"{name!r} is {describe_origin(old[name])} there, {describe_origin(rec)} now"
        for name, rec in new.items()
        if name in old and origin(old[name]) != origin(rec)
    ]
    if clashes and not replace:
        raise LeaderboardError(
            f'{path} already has {"; ".join(clashes)}: give the model another name ("name" in its policy.json), '
            "use another --out, or pass --replace to replace the row"
        )


def _finished(record: Mapping[str, Any]) -> datetime.datetime:
    """When an entrant's evaluation finished (its ``finished`` timestamp, at zone +00:00 if it names none); the earliest
    time if it has none."""
    try:
        t = datetime.datetime.fromisoformat(record["finished"])
    except (KeyError, TypeError, ValueError):
        return datetime.datetime.min.replace(tzinfo=datetime.timezone.utc)
    return t if t.tzinfo else t.replace(tzinfo=datetime.timezone.utc)


def _newer(old: Mapping[str, Any], new: Mapping[str, Any]) -> bool:
    """Whether ``new`` finished no earlier than ``old``: on a tie the later document wins."""
    return _finished(new) >= _finished(old)


def _same_run(a: Mapping[str, Any], b: Mapping[str, Any]) -> bool:
    """One run's record twice (as it is after merging the same file again): equal but for ``merged_from``."""
    return {k: v for k, v in a.items() if k != "merged_from"} == {k: v for k, v in b.items() if k != "merged_from"}


def _same_record(a: Mapping[str, Any], b: Mapping[str, Any]) -> bool:
    """One entrant's record twice: equal but for its ``run`` index (which depends on the document)."""
    return {k: v for k, v in a.items() if k != "run"} == {k: v for k, v in b.items() if k != "run"}


def merge_documents(
    base: Mapping[str, Any] | None,
    new: Mapping[str, Any],
    *,
    replace: bool = True,
    path: Path | str | None = None,
    newest: bool = False,
    merged_from: str | None = None,
    scores: bool = True,
) -> dict[str, Any]:
    """``new`` merged into ``base`` (None: nothing yet), both already checked with :func:`check_mergeable`;
    returns a new document, leaves both as they are.

    The header (format, suite, settings, reference, tasks) and ``machine`` are ``new``'s; ``new``'s runs are
    appended to ``base``'s (a record ``base`` already has is not repeated), tagged ``merged_from`` (if given and the
    record has no tag yet), and ``new``'s entrants point to them by index. An entrant in one document only is kept;
    one in both takes ``new``'s record, or with ``newest`` the one that finished last (on a tie ``new``'s). A record
    of another :func:`origin` than ``base``'s under the same name is refused unless ``replace``
    (:func:`check_replacements`, naming ``path``). ``scores`` recomputes scores, ranking and wins (a merge of
    several documents does it once, at the end). ``written`` is now."""
    base = base or {}
    check_replacements(base.get("entrants", {}), new["entrants"], Path(path or RESULTS_FILE), replace)
    doc = {k: v for k, v in {**base, **new}.items() if k not in _DERIVED}
    runs = [dict(r) for r in base.get("runs", [])]
    index: dict[int, int] = {}
    for i, run in enumerate(new.get("runs", [])):
        run = dict(run)
        if merged_from is not None:
            run.setdefault("merged_from", merged_from)
        j = next((j for j, r in enumerate(runs) if _same_run(r, run)), None)
        if j is None:
            runs.append(run)
            j = len(runs) - 1
        index[i] = j
    entrants = dict(base.get("entrants", {}))
    for name, rec in new["entrants"].items():
        rec = {**rec, "run": index.get(rec.get("run"))}
        if newest and name in entrants and not _newer(entrants[name], rec):
            continue
        entrants.pop(name, None)  # a re-evaluated entrant moves to the end, as a new one
        entrants[name] = rec
    doc["machine"] = new.get("machine", base.get("machine"))
    doc.update(runs=runs, entrants=entrants)
    if scores:
        doc.update(compute_scores(doc))
    doc["written"] = _now()
    return doc


def _sort_runs(doc: dict[str, Any]) -> None:
    """Order ``doc``'s runs by when they finished (the last is the latest: the report's footnote describes it) and
    make the entrants' ``run`` indices follow."""
    order = sorted(range(len(doc["runs"])), key=lambda i: (_finished(doc["runs"][i]), i))
    moved = {old: new for new, old in enumerate(order)}
    doc["runs"] = [doc["runs"][i] for i in order]
    for rec in doc["entrants"].values():
        rec["run"] = moved.get(rec.get("run"))


def _check_sources(sources: Sequence[tuple[str | Path, Mapping[str, Any]]], replace: bool) -> None:
    """Every document merges with the first (:func:`check_mergeable`, naming both files), and no entrant name has
    records of two origins (unless ``replace``)."""
    first_path, first = sources[0]
    for path, doc in sources:
        check_mergeable(doc, first, Path(path), None if doc is first else first_path)
    seen: dict[str, tuple[str | Path, Mapping[str, Any]]] = {}
    clashes = []
    for path, doc in sources:
        for name, rec in doc["entrants"].items():
            if name not in seen:
                seen[name] = (path, rec)
            elif origin(seen[name][1]) != origin(rec):
                there, old = seen[name]
                clashes.append(f"{name!r} is {describe_origin(old)} in {there}, {describe_origin(rec)} in {path}")
    if clashes and not replace:
        raise LeaderboardError(
            f'entrants of one name but different origins: {"; ".join(clashes)}: rename one ("name" in its '
            "policy.json) and evaluate it again, or pass --replace to keep the record that finished last"
        )


def combine(
    sources: Sequence[tuple[str | Path, Mapping[str, Any]]],
    *,
    base: tuple[str | Path, Mapping[str, Any]] | None = None,
    replace: bool = False,
    note: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """The documents of ``sources`` (``(path, document)``, e.g. from :func:`read_results_file`) merged into one,
    after ``base`` (the results already in the output directory, if any): what ``--merge`` writes.

    Refuses (LeaderboardError) documents that do not merge with the first (:func:`check_mergeable`, the message
    names both files), an entrant name with records of two origins unless ``replace``, and a result without the
    reference entrant. An entrant in several documents keeps the record that finished last (on a tie: the later
    document's); ``note`` is told which, where the records differ. The runs of ``sources`` are tagged
    ``merged_from`` (the path), ordered by when they finished; the scores are recomputed."""
    everything = [*([base] if base is not None else []), *sources]
    if not everything:
        raise LeaderboardError("nothing to merge")
    _check_sources(everything, replace)
    doc: dict[str, Any] | None = None
    holder: dict[str, str | Path] = {}
    for path, src in everything:
        for name, rec in src["entrants"].items():
            old = doc["entrants"].get(name) if doc is not None else None
            if old is not None and not _same_record(old, rec) and note is not None:
                kept, dropped = (rec, old) if _newer(old, rec) else (old, rec)
                where = path if kept is rec else holder[name]
                note(
                    f"note: entrant {name!r} is in {holder[name]} and {path}: kept the record that finished "
                    f"{kept.get('finished')} (of {where}), not the one that finished {dropped.get('finished')}"
                )
            if old is None or _newer(old, rec):
                holder[name] = path
        tag = None if base is not None and src is base[1] else str(path)
        doc = merge_documents(doc, src, replace=True, newest=True, merged_from=tag, scores=False)
    assert doc is not None
    if doc.get("reference") not in doc["entrants"]:
        raise LeaderboardError(
            f"the reference entrant {doc.get('reference')!r} (the scores are relative to it) is in none of "
            f"{', '.join(str(p) for p, _ in everything)}: merge a results file that has it too"
        )
    _sort_runs(doc)
    if doc["runs"]:
        doc["machine"] = doc["runs"][-1].get("machine", doc.get("machine"))
    doc.update(compute_scores(doc))
    return doc


@contextlib.contextmanager
def locked(
    out_dir: str | Path, timeout: float | None = None, note: Callable[[str], None] | None = None
) -> Iterator[Path]:
    """Hold the lock of the output directory ``out_dir`` (:data:`LOCK_FILE` in it; the directory is created if
    need be) for the ``with`` block; yields the lock file's path. If another run holds it, ``note`` is told so and
    the call waits up to ``timeout`` s (default :data:`LOCK_TIMEOUT`), then raises :class:`ResultsLocked` naming the
    lock file. A lock between processes and between threads alike (``filelock.FileLock``, an OS file lock)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / LOCK_FILE
    wait = LOCK_TIMEOUT if timeout is None else timeout
    lock = FileLock(path)
    try:
        try:
            lock.acquire(timeout=0)
        except Timeout:
            if note is not None:
                note(f"waiting for {path}: another run is writing into {out_dir}")
            lock.acquire(timeout=wait)
    except Timeout:
        raise ResultsLocked(
            f"{path} is held by another run writing into {out_dir}; gave up waiting after {wait:g} s"
        ) from None
    try:
        yield path
    finally:
        lock.release()


def write_outputs(out_dir: Path, doc: Mapping[str, Any]) -> list[Path]:
    """Write results.json, leaderboard.md and leaderboard.html into ``out_dir``, atomically and together: all
    three are rendered and staged before any replaces its old version (:func:`quad_env.files.write_atomic_many`),
    so a failure leaves the previous outputs untouched. Returns the paths."""
    markdown, page = render_markdown(doc), render_html(doc)
    return write_atomic_many(
        [
            (out_dir / RESULTS_FILE, lambda fh: json.dump(doc, fh, indent=1, allow_nan=False)),
            (out_dir / MARKDOWN_FILE, markdown),
            (out_dir / HTML_FILE, page),
        ]
    )


Writer = Callable[[Path, Mapping[str, Any]], object]
"""Writes a document's outputs into a directory: :func:`write_outputs`, or a stand-in (the CLI's, a test's)."""


def commit(
    out_dir: str | Path,
    run_doc: Mapping[str, Any],
    *,
    replace: bool = False,
    timeout: float | None = None,
    note: Callable[[str], None] | None = None,
    write: Writer | None = None,
) -> dict[str, Any]:
    """Merge a run's own results document ``run_doc`` (:func:`~quad_env.benchmark.evaluate` without
    ``existing``) into the results of ``out_dir`` and write all outputs, under the directory's lock (:func:`locked`,
    ``timeout`` and ``note`` as there): the results.json there now is re-read, checked (:func:`check_mergeable`;
    :func:`check_replacements`, a row of another origin replaced only with ``replace``), merged
    (:func:`merge_documents`: this run's records win, its run record is appended) and written (``write``, default
    :func:`write_outputs`). Returns the merged document. On any error nothing in ``out_dir`` has changed."""
    out_dir = Path(out_dir)
    path = out_dir / RESULTS_FILE
    with locked(out_dir, timeout, note):
        current = read_results(out_dir)
        if current is not None:
            check_mergeable(current, run_doc, path)
        doc = merge_documents(current, run_doc, replace=replace, path=path)
        (write or write_outputs)(out_dir, doc)
    return doc


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def merge_files(
    paths: Sequence[str | Path],
    out_dir: str | Path,
    *,
    replace: bool = False,
    timeout: float | None = None,
    note: Callable[[str], None] | None = None,
    write: Writer | None = None,
) -> dict[str, Any]:
    """Merge the results files ``paths`` (each a results.json or a directory with one) into ``out_dir``'s results
    (:func:`combine`, those of ``out_dir`` first) and write all outputs there, under its lock as :func:`commit`
    does. The files are read and checked against each other before the lock is taken, so a mismatch fails without
    touching ``out_dir``. Returns the merged document."""
    out_dir = Path(out_dir)
    out_file = out_dir / RESULTS_FILE
    files: list[Path] = []
    for p in paths:
        f = results_path(p)
        if any(_same_file(f, g) for g in files):
            continue  # given twice
        if _same_file(f, out_file):
            if note is not None:
                note(f"note: {p} is --out's own results: merged into, not from")
            continue
        files.append(f)
    sources = [(f, read_results_file(f)) for f in files]
    if sources:
        _check_sources(sources, replace)
    with locked(out_dir, timeout, note):
        existing = read_results(out_dir)
        doc = combine(sources, base=None if existing is None else (out_file, existing), replace=replace, note=note)
        (write or write_outputs)(out_dir, doc)
    return doc
