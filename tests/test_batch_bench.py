"""``helilab bench`` / ``benchmarks/run_all.py``: discovery, keys of the simulation figures."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from helilab.cli import app
from helilab.cli._batch import benchmarks_folder

KEYS = ("single_run_s", "realtime_factor", "baseline_run_s", "speedup_vs_baseline",
        "batch_runs_per_s", "cold_start_s", "env_steps_per_s")


def test_bench_cli_quick_sim_run_writes_the_issue_keys(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # bench-results/ goes here
    res = CliRunner().invoke(app, ["bench", "--only", "sim", "--quick", "--json"])
    assert res.exit_code == 0, res.output
    figures = json.loads(res.stdout)["sim"]
    for k in KEYS:
        assert figures[k] > 0, k
    assert figures["realtime_factor"] == 45.0 / figures["single_run_s"]
    assert figures["speedup_vs_baseline"] == figures["baseline_run_s"] / figures["single_run_s"]
    assert max(figures["agreement_max_deg"].values()) <= 0.05
    stored = json.loads((tmp_path / "bench-results" / "latest.json").read_text())
    assert stored["quick"] is True and stored["results"]["sim"]["cold_start_s"] > 0


def test_bench_discovery_and_unknown_names(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert (benchmarks_folder() / "bench_sim.py").exists()
    res = CliRunner().invoke(app, ["bench", "--only", "no-such-bench"])
    assert res.exit_code == 2 and "unknown benchmark" in res.output
