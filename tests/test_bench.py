"""The benchmark script runs and reports every figure (its speed is measured by running it, not here)."""

import pytest

from quad_env import bench


def test_bench_prints_every_section(capsys):
    bench.main(["--seconds", "0.01", "--sizes", "1", "3", "--tasks", "nominal", "realistic", "--controllers",
                "pd_paper", "indi", "--batch", "4"])  # fmt: skip
    out = capsys.readouterr().out
    for line in ("Pendulum-v1", "x Pendulum", "vector env, task nominal", "vector env, task realistic",
                 "physics core", "dynamics.step", "N = 3", "controllers of suite v3, N = 4"):  # fmt: skip
        assert line in out
    costs = {row.split()[0]: row.split() for row in out.splitlines() if row.startswith("  pd_paper") or
             row.startswith("  indi")}  # fmt: skip
    assert set(costs) == {"pd_paper", "indi"} and costs["indi"][-1] == "(baselines.indi:INDI)"
    assert all(float(c[2]) > 0 and float(c[1].replace(",", "")) > 0 for c in costs.values())
    rates = [float(row.split()[-1].replace(",", "")) for row in out.splitlines() if row.strip().startswith("N = ")]
    assert len(rates) == 4 * 2 and all(r > 0 for r in rates)


@pytest.mark.parametrize("argv", [["--seconds", "0"], ["--sizes", "0"], ["--tasks", "no_such_task"], ["--batch", "0"]])
def test_bench_rejects_bad_arguments(argv, capsys):
    with pytest.raises(SystemExit):
        bench.main(argv)
    assert "error" in capsys.readouterr().err
