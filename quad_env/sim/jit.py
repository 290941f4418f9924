"""The compiler's settings: every kernel of the simulator is compiled by one of these decorators.

All are numba ``njit`` with the disk cache on, numpy's semantics for division by zero, and the GIL released while
they run (``nogil``: another Python thread can step another env meanwhile). They differ in two
choices: whether a kernel is IR-inlined where it is called (``inline="always"``: it is then compiled with its
caller, under the caller's flags), and whether fused multiply-adds are allowed (``fastmath={"contract"}``, for the
integrator's vectorized loops only). A kernel's results depend on both, so each kernel keeps the decorator it was
validated with.
"""

from __future__ import annotations

import atexit
import hashlib
import os
import pickle
import subprocess
import sys
import types
from pathlib import Path

import numba as nb

__all__ = [
    "kernel",
    "inline_kernel",
    "fast_kernel",
    "fast_inline",
    "kernel_twin",
    "parallel_kernel",
    "compiled_entry",
    "compile_ahead",
    "COMPILE_AHEAD",
    "prange",
    "set_num_threads",
    "PARALLEL_THRESHOLD",
]


def _sources_digest() -> str:
    """A fingerprint of every source file of this package."""
    here = Path(__file__).resolve().parent
    return hashlib.sha256(b"".join(p.read_bytes() for p in sorted(here.glob("*.py")))).hexdigest()


SOURCES_TAG = _sources_digest()[:12]
"""Part of every kernel's cache name. numba keys a cached kernel on its name and its own file's timestamp only, so
a change in another module that it calls or inlines, or in a layout constant that it reads
(:mod:`~quad_env.sim.layout`), would load machine code compiled for the old sources (wrong offsets, silently).
With the fingerprint of all the package's sources in the name, a kernel cached from other sources, by a process that
started before an edit included, is never loaded."""


def _drop_other_sources_kernels() -> None:
    """Remove cached kernels of other sources than these from numba's default cache location (``__pycache__``
    beside the sources; they would only take up space): once per change of the sources."""
    cache = Path(__file__).resolve().parent / "__pycache__"
    stamp = cache / "kernels-sources.tag"
    try:
        if stamp.read_text() == SOURCES_TAG:
            return
    except OSError:  # no stamp yet
        pass
    try:
        cache.mkdir(exist_ok=True)
        for entry in cache.glob("*.nb[ic]"):
            if SOURCES_TAG not in entry.name:
                entry.unlink(missing_ok=True)
        tmp = cache / f".{stamp.name}.{os.getpid()}.tmp"
        tmp.write_text(SOURCES_TAG)
        tmp.replace(stamp)
    except OSError:  # a read-only install: numba caches elsewhere (NUMBA_CACHE_DIR)
        pass


_drop_other_sources_kernels()


def _compiler(**options):
    """An ``njit`` decorator with the cache on, numpy's division semantics, ``nogil`` and ``options``, that puts
    :data:`SOURCES_TAG` into the kernel's cache name."""

    def compile_(fn):
        if not fn.__qualname__.endswith(SOURCES_TAG):
            fn.__qualname__ = f"{fn.__qualname__}_{SOURCES_TAG}"
        return nb.njit(cache=True, error_model="numpy", nogil=True, **options)(fn)

    return compile_


PARALLEL_THRESHOLD = 256
"""Batches at least this large are advanced on all cores; smaller ones on one (thread start-up costs more)."""

prange = nb.prange
"""The parallel loop of a ``parallel=True`` kernel (a plain ``range`` in the serial builds)."""

kernel = _compiler()
"""A compiled kernel: cached on disk, numpy semantics for division by zero, the GIL released."""

inline_kernel = _compiler(inline="always")
"""A small kernel inlined where it is called: a kernel that takes arrays and calls another that the compiler does
not inline pays a reference count on each array it takes, which costs more than these."""

fast_kernel = _compiler(fastmath={"contract"})
"""A kernel of the integrator's vectorized loops: fused multiply-adds allowed."""

fast_inline = _compiler(fastmath={"contract"}, inline="always")
""":data:`fast_kernel`, inlined where it is called."""


def kernel_twin(fn, suffix: str, *, parallel: bool = False, inline: bool = False, **names):
    """A second compilation of a kernel's Python function, cached under its own name (``<name>_<suffix>``): numba's
    disk cache keys on the function's name, so compiling the same function object twice would load one variant's
    machine code for the other. ``parallel``: multi-threaded (``prange``); ``inline``: IR-inlined where it is
    called, like :data:`inline_kernel`; ``names`` rebinds global names of ``fn`` for this variant: the compiled
    functions it calls, or constants (numba reads a global as a constant when it compiles, and prunes a branch on
    one before typing what the branch calls)."""
    namespace = {**fn.__globals__, **names} if names else fn.__globals__
    twin = types.FunctionType(fn.__code__, namespace, f"{fn.__name__}_{suffix}", fn.__defaults__, fn.__closure__)
    twin.__qualname__ = f"{fn.__qualname__}_{suffix}"
    twin.__doc__ = fn.__doc__
    return _compiler(parallel=parallel, inline="always" if inline else "never")(twin)


def parallel_kernel(fn):
    """The multi-threaded (``prange``) compilation of a kernel's Python function (see :func:`kernel_twin`)."""
    return kernel_twin(fn, "parallel", parallel=True)


def compiled_entry(dispatcher, args: tuple):
    """The compiled code ``dispatcher`` runs for arguments of the types of ``args`` (compiled, or loaded from the
    cache, if need be; after the helper of :func:`compile_ahead`, if one compiles it), as a callable that skips the
    dispatcher's type resolution of every argument on each call (about 30 ns per argument). It does not check the
    arguments: call it only with arguments of those types."""
    sig = tuple(dispatcher.typeof_pyval(a) for a in args)
    helper, owner = _helpers.pop((dispatcher, sig), (None, None))
    if helper is not None and owner == os.getpid():  # (a forked child inherits the table, not the helpers)
        try:
            helper.wait(timeout=HELPER_TIMEOUT)
        except subprocess.TimeoutExpired:  # (then it is compiled here)
            helper.kill()
            helper.wait()
    return dispatcher.compile(sig)


COMPILE_AHEAD = "QUAD_ENV_COMPILE_AHEAD"
"""The environment variable that turns :func:`compile_ahead` off when set to ``0``."""

HELPER_TIMEOUT = 900.0
"""Seconds :func:`compiled_entry` waits for a helper of :func:`compile_ahead` before it compiles the kernel itself."""

_HELPER = """
import importlib, pickle, sys
sys.path[:] = pickle.load(sys.stdin.buffer)
module, name, sig = pickle.load(sys.stdin.buffer)
getattr(importlib.import_module(module), name).compile(sig)
"""
"""What a helper of :func:`compile_ahead` runs: this process's import path first (the signature's types may name
the package's classes), then the kernel's module, global name and signature, from its standard input."""

_helpers: dict[tuple, tuple[subprocess.Popen, int]] = {}
"""The helpers still to wait for, and the process that started them, by (dispatcher, signature)."""


def compile_ahead(dispatcher, args: tuple) -> bool:
    """Start compiling ``dispatcher`` for the types of ``args`` in a helper process, and return at once: the helper
    leaves the kernel in numba's disk cache, and :func:`compiled_entry` waits for it and loads the kernel from there.
    A first run (an empty cache) compiles the rest of what it needs in the meantime, on another core.

    Returns whether a helper started. It does not if the kernel is compiled in this process or cached already, if
    numba has no disk cache for it, on a single core, or if ``QUAD_ENV_COMPILE_AHEAD=0``; if a helper fails,
    :func:`compiled_entry` compiles the kernel here as it would have."""
    sig = tuple(dispatcher.typeof_pyval(a) for a in args)
    if os.environ.get(COMPILE_AHEAD) == "0" or _cores() < 2 or (dispatcher, sig) in _helpers:
        return False
    if sig in dispatcher.overloads or _cached(dispatcher, sig):
        return False
    module = sys.modules[dispatcher.py_func.__module__]
    name = next((k for k, v in vars(module).items() if v is dispatcher), None)
    if name is None or module.__name__ == "__main__":  # the helper could not import it
        return False
    try:
        helper = subprocess.Popen(
            [sys.executable, "-c", _HELPER], stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
    except OSError:
        return False
    try:
        with helper.stdin:
            pickle.dump(sys.path, helper.stdin)
            pickle.dump((module.__name__, name, sig), helper.stdin)
    except OSError:  # the helper ended at once (a broken pipe)
        helper.kill()
        helper.wait()
        return False
    _helpers[dispatcher, sig] = helper, os.getpid()
    return True


def _cores() -> int:
    """Cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def _cached(dispatcher, sig) -> bool:
    """Whether numba's disk cache holds ``dispatcher``'s kernel for ``sig`` (through numba's own cache objects;
    True if they are not where numba 0.68 keeps them, or there is no cache: nothing to compile ahead then)."""
    try:
        cache = dispatcher._cache
        cache._impl.locator.ensure_cache_path()
        return cache._index_key(sig, dispatcher.targetctx.codegen()) in cache._cache_file._load_index()
    except Exception:
        return True


@atexit.register
def _stop_helpers() -> None:
    """Stop the helpers no kernel waited for (numba writes its cache files whole, by renaming)."""
    for helper, owner in _helpers.values():
        if owner == os.getpid():
            helper.kill()
            helper.wait()
    _helpers.clear()


def set_num_threads(n: int) -> None:
    """Threads of the parallel kernels (at most the machine's cores): one process per core wants 1."""
    nb.set_num_threads(max(1, min(int(n), nb.config.NUMBA_NUM_THREADS)))
