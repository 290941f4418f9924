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


def test_fidelity_compares_the_same_episodes_against_the_1_ms_step():
    """The reference row is exact; on the ideal plant RKMK4 at 5 ms stays within 1e-6 rad of the 1 ms run; with a
    latency of 5 ms, which a 2 ms step rounds to 4 ms, the attitude and the IAE change."""
    ideal = bench.fidelity("nominal", (1e-3, 5e-3), "pd_paper", "v3", episodes=2, steps=200)
    assert [r["physics_dt"] for r in ideal] == [1e-3, 5e-3]
    assert ideal[0]["max_angle"] == ideal[0]["mean_angle"] == ideal[0]["iae_change"] == 0.0
    assert 0 < ideal[1]["max_angle"] < 1e-6 and ideal[1]["terminated"] == 0
    lagged = bench.fidelity("realistic", (1e-3, 2e-3), "pd_paper", "v3", episodes=2, steps=200)
    assert lagged[1]["max_angle"] > 1e-4 and lagged[1]["iae_change"] > 1e-3


def test_bench_prints_the_fidelity_table(capsys):
    bench.main(["--seconds", "0.01", "--sizes", "2", "--tasks", "nominal", "--controllers", "--physics-dt", "0.002",
                "--fidelity", "nominal"])  # fmt: skip
    out = capsys.readouterr().out
    assert "vector env, task nominal, 2 ms" in out
    rows = [line.split() for line in out.splitlines() if line.strip().startswith("nominal ")]
    assert [r[1] for r in rows] == ["1", "2", "5", "10"] and all(float(r[-1].replace(",", "")) > 0 for r in rows)


def test_peers_prints_crazyflow_beside_quad_env(tmp_path, capsys):
    """--peers runs its timing in another interpreter and reads its lines (here a stand-in that prints them)."""
    fake = tmp_path / "python"
    fake.write_text("#!/bin/sh\necho 'a warning of its own'\necho 'quad_env-peer 3 1000.0 500 500'\n")
    fake.chmod(0o755)
    bench.main(["--seconds", "0.01", "--sizes", "3", "--tasks", "nominal", "--controllers", "--peers", str(fake)])
    lines = capsys.readouterr().out.splitlines()
    row = next(line for line in lines if line.strip().startswith("N = 3 ") and "crazyflow" in line)
    assert "(crazyflow: 1 step(s) of 2 ms)" in row and "1,000" in row


def test_peers_without_crazyflow_says_how_to_install_it(tmp_path):
    fake = tmp_path / "python"  # (an interpreter without crazyflow: the timing script's own answer)
    fake.write_text("#!/bin/sh\necho \"missing No module named 'crazyflow'\"\nexit 3\n")
    fake.chmod(0o755)
    with pytest.raises(SystemExit, match="crazyflow did not run .missing No module named 'crazyflow'.; install"):
        bench.main(["--seconds", "0.01", "--sizes", "2", "--controllers", "--peers", str(fake)])
