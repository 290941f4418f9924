"""The compiler's settings: every kernel of the simulator is compiled by one of these decorators.

All are numba ``njit`` with the disk cache on and numpy's semantics for division by zero. They differ in two
choices: whether a kernel is IR-inlined where it is called (``inline="always"``: it is then compiled with its
caller, under the caller's flags), and whether fused multiply-adds are allowed (``fastmath={"contract"}``, for the
integrator's vectorized loops only). A kernel's results depend on both, so each kernel keeps the decorator it was
validated with.
"""

from __future__ import annotations

import hashlib
import os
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
    """An ``njit`` decorator with the cache on, numpy's division semantics and ``options``, that puts
    :data:`SOURCES_TAG` into the kernel's cache name."""

    def compile_(fn):
        if not fn.__qualname__.endswith(SOURCES_TAG):
            fn.__qualname__ = f"{fn.__qualname__}_{SOURCES_TAG}"
        return nb.njit(cache=True, error_model="numpy", **options)(fn)

    return compile_


PARALLEL_THRESHOLD = 256
"""Batches at least this large are advanced on all cores; smaller ones on one (thread start-up costs more)."""

prange = nb.prange
"""The parallel loop of a ``parallel=True`` kernel (a plain ``range`` in the serial builds)."""

kernel = _compiler()
"""A compiled kernel: cached on disk, numpy semantics for division by zero."""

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
    cache, if need be), as a callable that skips the dispatcher's type resolution of every argument on each call
    (about 30 ns per argument). It does not check the arguments: call it only with arguments of those types."""
    return dispatcher.compile(tuple(dispatcher.typeof_pyval(a) for a in args))


def set_num_threads(n: int) -> None:
    """Threads of the parallel kernels (at most the machine's cores): one process per core wants 1."""
    nb.set_num_threads(max(1, min(int(n), nb.config.NUMBA_NUM_THREADS)))
