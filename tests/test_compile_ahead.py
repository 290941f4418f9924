"""Compiling ahead in a helper process (``quad_env.sim.jit.compile_ahead``): on a first run, the kernel that the
helper compiled is the one loaded, from numba's disk cache, and nothing compiles twice. Each test runs in a fresh
interpreter with an empty cache (``NUMBA_CACHE_DIR``)."""

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from quad_env.sim import jit


def run_cold(tmp_path, *code: str, **env) -> str:
    """The pieces of ``code`` in a fresh interpreter with the numba cache ``tmp_path / "cache"`` (empty at first)
    and ``env``; its stdout."""
    environ = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"), **env}
    program = "".join(textwrap.dedent(piece) for piece in code)
    out = subprocess.run([sys.executable, "-c", program], env=environ, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    return out.stdout


needs_two_cores = pytest.mark.skipif(jit._cores() < 2, reason="compile_ahead needs a second core")

KERNEL = """
import numpy as np
from quad_env.sim import jit, so3
z = np.array([[0.3, -0.2, 0.1]])
"""


@needs_two_cores
def test_the_helpers_kernel_is_loaded_from_the_cache(tmp_path):
    out = run_cold(
        tmp_path,
        KERNEL,
        """
        assert jit.compile_ahead(so3.exp_batch, (z,))
        assert not jit.compile_ahead(so3.exp_batch, (z,))  # one helper for a kernel and signature
        entry = jit.compiled_entry(so3.exp_batch, (z,))  # waits for it
        stats = so3.exp_batch.stats
        print(sum(stats.cache_hits.values()), sum(stats.cache_misses.values()))
        np.testing.assert_array_equal(entry(z), so3.exp_batch.py_func(z))
        assert not jit.compile_ahead(so3.exp_batch, (z,))  # compiled here now
        """,
    )
    assert out.split() == ["1", "0"]  # loaded, not compiled


def test_no_helper_when_turned_off_or_when_cached(tmp_path):
    code = "print(jit.compile_ahead(so3.exp_batch, (z,)), len(jit._helpers))"
    assert run_cold(tmp_path, KERNEL, code, QUAD_ENV_COMPILE_AHEAD="0").split() == ["False", "0"]
    run_cold(tmp_path, KERNEL, "so3.exp_batch(z)")  # compiled into the cache
    assert run_cold(tmp_path, KERNEL, code).split() == ["False", "0"]


def test_no_helper_for_a_kernel_it_could_not_import():
    local = jit.kernel(lambda x: x + 1.0)  # not a module global
    assert not jit.compile_ahead(local, (np.zeros(2),))
    assert not any(dispatcher is local for dispatcher, _ in jit._helpers)


@needs_two_cores
def test_a_first_run_loads_the_control_step_the_helper_compiled(tmp_path):
    """The signature the core gives the helper when it is made is the one of its first step."""
    out = run_cold(
        tmp_path,
        """
        import gymnasium as gym, numpy as np
        import quad_env
        from quad_env.sim import step
        env = gym.make("QuadSO3Track-v0")
        env.reset(seed=0)
        env.step(np.zeros(3, dtype=np.float32))
        stats = step._CONTROL[True][False].stats
        print(sum(stats.cache_hits.values()), sum(stats.cache_misses.values()))
        """,
    )
    assert out.split() == ["1", "0"]
