"""train.report: trained agents grouped by config, tables from the results file, and the target's verdict."""

from __future__ import annotations

import json

import pytest

from train import report


def _aggregate(iqm: float, width: float = 0.1) -> dict:
    out = {}
    for key in ("iae_iqm", "iae_transient_iqm", "iae_tracking_iqm"):
        out[key], out[f"{key}_ci"] = iqm, [iqm * (1 - width), iqm * (1 + width)]
    return out


def _results(agents: dict[str, dict[str, float]]) -> dict:
    """A results file with two tasks; ``agents``: entrant -> task -> IQM. Names ending in -seed<S> are models."""
    tasks = ["nominal", "payload"]
    classical = {
        "pd_paper": {"nominal": 1.0, "payload": 1.0},
        "pd_tuned": {"nominal": 0.5, "payload": 0.5},
        "geometric_tuned": {"nominal": 0.6, "payload": 0.45},  # worse overall than pd_tuned (0.52 > 0.5)
        "adaptive": {"nominal": 0.9, "payload": 0.8},
        "pd_true_inertia": {"nominal": 1.0, "payload": 0.7},
    }
    entrants, scores = {}, {}
    for name, iqms in {**classical, **agents}.items():
        entrants[name] = {
            "model": f"runs/{name}" if "-seed" in name else None,
            "privileged": name == "pd_true_inertia",
            "tasks": {t: {"aggregate": _aggregate(iqms[t])} for t in tasks},
        }
        for t in tasks:
            entrants[name]["tasks"][t]["aggregate"]["action_rate_mean"] = 0.01 * (1 + ("-seed" in name))
        scores[name] = {"overall": (iqms["nominal"] * iqms["payload"]) ** 0.5, "tasks": dict(iqms)}
    # paired comparisons with pd_tuned (the best classical entrant), as the leaderboard's wins record them
    wins = {name: {"pd_tuned": {"ratio": scores[name]["overall"] / 0.5, "ci": [0.8 * scores[name]["overall"] / 0.5,
                                0.95 * scores[name]["overall"] / 0.5], "tasks_won": 1, "tasks_lost": 0}}
            for name in agents}  # fmt: skip
    return {"entrants": entrants, "scores": scores, "wins": wins, "reference": "pd_paper", "settings": {"tasks": tasks}}


def test_report_groups_seeds_and_judges_the_target():
    results = _results({
        "cfg-seed1": {"nominal": 0.52, "payload": 0.3},  # beats pd_tuned on payload (CI top 0.33 < 0.5)
        "cfg-seed2": {"nominal": 2.0, "payload": 2.0},
        "other-seed7": {"nominal": 0.5, "payload": 0.47},  # CI top 0.517 > 0.5: not a win
    })  # fmt: skip
    text = report.report(results)
    assert "| config | seeds: overall score | mean | best seed |" in text
    assert "| cfg | 1: 0.395, 2: 2 | 1.2 | cfg-seed1 (0.395) |" in text
    assert "| other | 7: 0.485 | 0.485 | other-seed7 (0.485) |" in text
    assert "`pd_tuned`" in text and "`adaptive`" in text and "`pd_true_inertia`" in text
    assert "cfg-seed2" not in text.split("## IQM IAE")[1]  # only the best seed of a config is tabulated
    assert "| payload | 1 [0.9, 1.1] | 0.5 [0.45, 0.55] | 0.45 [0.405, 0.495] |" in text  # best tuned first
    assert "## Target: every run against `pd_tuned` (the best classical entrant)" in text
    # cfg-seed1: sqrt(0.52 * 0.3) / 0.5 = 0.78994, CI x 0.8 and x 0.95; worst task nominal 0.52 / 0.5 = 1.04 > 1.02
    assert "| cfg-seed1 | 0.395 | 0.7899 [0.6319, 0.7504] | 1 / 0 | 1.040 | - | 0.02 | no |" in text
    assert "| cfg-seed2 | 2 | 4.0000 [3.2000, 3.8000] | 1 / 0 | 4.000 | - | 0.02 | no |" in text
    # other-seed7: sqrt(0.5 * 0.47) / 0.5 = 0.96954, not <= 0.90; worst task nominal 0.5 / 0.5
    assert "| other-seed7 | 0.485 | 0.9695 [0.7756, 0.9211] | 1 / 0 | 1.000 | - | 0.02 | no |" in text
    assert "action rate (`pd_tuned`: 0.01)" in text
    good = _results({"cfg-seed1": {"nominal": 0.45, "payload": 0.36}})  # sqrt(0.162) / 0.5 = 0.80498; worst 0.9
    assert "| cfg-seed1 | 0.402 | 0.8050 [0.6440, 0.7647] | 1 / 0 | 0.900 | - | 0.02 | yes |" in report.report(good)
    good["scores"]["cfg-seed1"]["headroom"] = {"overall": 0.5}
    assert "| cfg-seed1 | 0.402 | 0.8050 [0.6440, 0.7647] | 1 / 0 | 0.900 | 50% | 0.02 | yes |" in report.report(good)
    for phase in ("whole", "transient", "tracking"):
        assert f"## IQM IAE [95% CI], {phase}" in text


def test_report_cli_writes_the_file_and_rejects_results_without_agents(tmp_path, capsys):
    path = tmp_path / "results.json"
    path.write_text(json.dumps(_results({"cfg-seed1": {"nominal": 1.0, "payload": 1.0}})))
    assert report.main([str(path), "--out", str(tmp_path / "report.md")]) == 0
    assert (tmp_path / "report.md").read_text() == capsys.readouterr().out
    path.write_text(json.dumps(_results({})))
    with pytest.raises(SystemExit) as exit_info:
        report.main([str(path)])
    assert exit_info.value.code == 2 and "no trained agents" in capsys.readouterr().err
