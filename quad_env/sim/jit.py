"""The compiler's settings: every kernel of the simulator is compiled by one of these decorators.

All are numba ``njit`` with the disk cache on and numpy's semantics for division by zero. They differ in two
choices: whether a kernel is IR-inlined where it is called (``inline="always"``: it is then compiled with its
caller, under the caller's flags), and whether fused multiply-adds are allowed (``fastmath={"contract"}``, for the
integrator's vectorized loops only). A kernel's results depend on both, so each kernel keeps the decorator it was
validated with.
"""

from __future__ import annotations

import types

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
    "cache_is_warm",
    "PARALLEL_THRESHOLD",
]

PARALLEL_THRESHOLD = 256
"""Batches at least this large are advanced on all cores; smaller ones on one (thread start-up costs more)."""

prange = nb.prange
"""The parallel loop of a ``parallel=True`` kernel (a plain ``range`` in the serial builds)."""

kernel = nb.njit(cache=True, error_model="numpy")
"""A compiled kernel: cached on disk, numpy semantics for division by zero."""

inline_kernel = nb.njit(cache=True, error_model="numpy", inline="always")
"""A small kernel inlined where it is called: a kernel that takes arrays and calls another that the compiler does
not inline pays a reference count on each array it takes, which costs more than these."""

fast_kernel = nb.njit(cache=True, error_model="numpy", fastmath={"contract"})
"""A kernel of the integrator's vectorized loops: fused multiply-adds allowed."""

fast_inline = nb.njit(cache=True, error_model="numpy", fastmath={"contract"}, inline="always")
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
    return nb.njit(cache=True, error_model="numpy", parallel=parallel, inline="always" if inline else "never")(twin)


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


def cache_is_warm() -> bool:
    """Whether numba's disk cache holds the serial control steps of :mod:`quad_env.sim.step` (full and lean),
    compiled from their current source by this numba: False on a first run, or after the simulator's source or numba
    changed, when compiling the kernels takes a minute or more. Reads the cache's index files through numba's own
    locator and freshness check (source stamp, numba version); compiles and loads nothing. False, too, if an index
    is unreadable or numba keeps its cache objects elsewhere than numba 0.68 does."""
    from quad_env.sim import step  # (step imports this module)

    for serial, _ in step._CONTROL:
        try:
            if not serial._cache._cache_file._load_index():
                return False
        except Exception:  # numba's private cache objects moved, or the index is corrupt
            return False
    return True
