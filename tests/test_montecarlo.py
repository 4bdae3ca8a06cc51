"""Monte-Carlo campaigns (issue 3 items 4-5): dispersion, tables, resume, Dask, CLI.

Independent references: the dispersion rules written out, a direct
:func:`helilab.loops.quanser3dof.run` of the nominal set-up, the same campaign run locally,
chunked differently, interrupted and resumed, and on an in-process Dask ``LocalCluster``.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from helilab.campaign import CampaignConfig, make_draws, run_campaign
from helilab.campaign import quanser3dof as cq
from helilab.cli import app
from helilab.errors import ParameterError, UnknownNameError
from helilab.loops import quanser3dof as q3
from helilab.scenarios.quanser3dof import reference_setup

NOMINAL = reference_setup().plant
NAMES = cq.dispersible(NOMINAL)
SMALL = dict(scenario="quanser3dof-reference", n=4, spread=0.1, seed=11, duration=1.5,
             chunk_size=3)


def test_fixed_sets_and_random_draws_follow_the_rules():
    draws = make_draws(NOMINAL, NAMES, spread=0.2, n=3000, sets=("nominal", "lower", "upper",
                                                                 "random"),
                       rng=np.random.default_rng(1))
    assert [d.set for d in draws[:3]] == ["nominal", "lower", "upper"] and len(draws) == 3003
    for name in NAMES:
        p = getattr(NOMINAL, name)
        assert draws[0].values[name] == p
        assert draws[1].values[name] == pytest.approx(0.8 * p, rel=1e-15)
        assert draws[2].values[name] == pytest.approx(1.2 * p, rel=1e-15)
        rel = np.array([d.values[name] / p - 1.0 for d in draws[3:]])
        assert rel.min() >= -0.2 and rel.max() <= 0.2
        # Uniform on [-S, S]: mean 0 and variance S^2/3 (4-sigma bands for 3000 draws).
        assert abs(rel.mean()) < 4 * 0.2 / math.sqrt(3 * 3000)
        assert rel.var() == pytest.approx(0.2**2 / 3, rel=0.1)
    again = make_draws(NOMINAL, NAMES, spread=0.2, n=5, sets=("random",),
                       rng=np.random.default_rng(1))
    assert [d.values for d in again] == [d.values for d in draws[3:8]]
    # A run's values follow from its own seed alone.
    d = draws[10]
    u = np.random.default_rng(d.seed).uniform(-1, 1, len(NAMES))
    expected = {k: getattr(NOMINAL, k) * (1 + 0.2 * ui) for k, ui in zip(NAMES, u, strict=True)}
    assert d.values == expected


@pytest.mark.parametrize(("kwargs", "error", "match"), [
    ({"spread": 1.0}, ParameterError, r"\[0, 1\)"), ({"spread": -0.1}, ParameterError, "spread"),
    ({"spread": math.nan}, ParameterError, "spread"), ({"n": 0}, ParameterError, "--n"),
    ({"sets": "nominal,worst"}, UnknownNameError, "worst"),
    ({"scenario": "quanser3dof-referense"}, UnknownNameError, "did you mean"),
    ({"params": ("l1", "mass")}, UnknownNameError, "mass")])
def test_bad_campaign_input(kwargs, error, match):
    with pytest.raises(error, match=match):
        CampaignConfig(**(SMALL | kwargs)).draws()


def _table(tmp_path, name, **kw) -> pd.DataFrame:
    return run_campaign(CampaignConfig(**(SMALL | kw)), tmp_path / name).table


def test_campaign_outputs_and_the_nominal_row_equal_a_direct_run(tmp_path):
    res = run_campaign(CampaignConfig(**SMALL), tmp_path / "a")
    out = tmp_path / "a"
    for f in ("runs.parquet", "runs.csv", "summary.json", "envelope.png", "histograms.png"):
        assert (out / f).stat().st_size > 0
    table = pd.read_parquet(out / "runs.parquet")
    assert len(table) == 7 and list(table["set"][:3]) == ["nominal", "lower", "upper"]
    assert {f"param_{k}" for k in NAMES} <= set(table.columns)
    assert (table["status"] == "ok").all() and not table["failed"].any()
    # The nominal row is the scenario itself.
    direct = q3.run(dataclasses.replace(reference_setup(), duration=1.5)).metrics
    row = table.iloc[0]
    for k in ("lambda", "epsilon", "theta"):
        assert row[f"rms_error_deg_{k}"] == pytest.approx(direct["rms_error_deg"][k], rel=1e-9)
    assert row["control_effort_rms_voltage_V_v1"] == pytest.approx(
        direct["control_effort"]["rms_voltage_V"]["v1"], rel=1e-9)
    # Drawn parameters are in the table and differ between runs.
    assert table["param_m3"].nunique() == 7
    # Summary: percentiles over the random runs, ordered, and consistent with the table.
    s = json.loads((out / "summary.json").read_text())
    assert s == res.summary and s["complete"] and s["runs"] == 7 and s["failed"] == 0
    st = s["metrics"]["rms_error_deg_epsilon"]
    rnd = table.loc[table["set"] == "random", "rms_error_deg_epsilon"].to_numpy(float)
    assert st["p5"] <= st["median"] <= st["p95"]
    assert st["median"] == pytest.approx(np.median(rnd), rel=1e-12)
    csv = (out / "runs.csv").read_text()
    assert "nan" not in csv.lower()


def test_results_do_not_depend_on_chunking(tmp_path):
    a = _table(tmp_path, "a", chunk_size=2)
    b = _table(tmp_path, "b", chunk_size=7)
    pd.testing.assert_frame_equal(a, b)


def test_failed_runs_are_recorded_and_never_abort(tmp_path):
    # Lower set at S = 0.99 on the rotor arm and mass: pitch inertia 1e-6 of nominal, the
    # explicit integrator diverges; the nominal run still completes.
    t = _table(tmp_path, "div", sets="nominal,lower", spread=0.99, params=("l3", "d2", "m2"))
    assert list(t["status"]) == ["ok", "diverged"] and list(t["failed"]) == [False, True]
    assert "non-finite" in t["reason"][1] and pd.isna(t["rms_error_deg_lambda"][1])
    assert not pd.isna(t["rms_error_deg_lambda"][0])
    # An envelope narrower than the initial elevation (10 deg): every run fails it.
    env = run_campaign(CampaignConfig(**(SMALL | {"envelope_deg": 5.0})), tmp_path / "env")
    assert (env.table["status"] == "envelope").all() and env.summary["failed"] == 7
    assert env.summary["left_envelope"] == 7 and env.summary["diverged"] == 0


def test_an_interrupted_campaign_keeps_its_runs_and_resumes(tmp_path):
    cfg = CampaignConfig(**SMALL)
    seen = []

    def stop_after_first(chunk):
        seen.append(chunk.index)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_campaign(cfg, tmp_path / "r", on_chunk=stop_after_first)
    partial = pd.read_parquet(tmp_path / "r" / "runs.parquet")
    assert len(partial) == 3 and seen == [0]
    assert json.loads((tmp_path / "r" / "summary.json").read_text())["complete"] is False
    done = []
    resumed = run_campaign(cfg, tmp_path / "r", on_chunk=lambda c: done.append(c.index))
    assert done == [1, 2] and resumed.complete  # the finished chunk was not rerun
    pd.testing.assert_frame_equal(resumed.table, _table(tmp_path, "full"))


def test_dask_cluster_gives_the_local_results(tmp_path):
    from distributed import LocalCluster

    local = _table(tmp_path, "local")
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                      dashboard_address=None) as cluster:
        remote = run_campaign(CampaignConfig(**SMALL), tmp_path / "dask",
                              scheduler=cluster.scheduler_address).table
    pd.testing.assert_frame_equal(remote, local)


def test_cli_montecarlo_json_and_errors(tmp_path):
    runner = CliRunner()
    out = tmp_path / "cli"
    res = runner.invoke(app, ["montecarlo", "quanser3dof-reference", "--n", "2", "--spread",
                              "0.05", "--seed", "3", "--sets", "nominal,random", "--duration",
                              "1", "--out", str(out), "--json", "--no-figures"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert summary["runs"] == 3 and summary["spread"] == 0.05 and summary["seed"] == 3
    assert len(pd.read_parquet(out / "runs.parquet")) == 3
    for bad in (["--spread", "1"], ["--spread", "-0.2"], ["--n", "0"], ["--sets", "typo"],
                ["--scheduler", "tcp://127.0.0.1:1"], ["--params", "l1,nope"]):
        r = runner.invoke(app, ["montecarlo", "quanser3dof-reference", "--duration", "1",
                                "--out", str(tmp_path / "bad"), *bad])
        assert r.exit_code == 2, (bad, r.output)
    r = runner.invoke(app, ["montecarlo", "no-such-scenario", "--out", str(tmp_path / "x")])
    assert r.exit_code == 2 and "unknown campaign scenario" in r.output


def test_example_script_runs_headless(tmp_path):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "examples" / "montecarlo.py"
    spec = importlib.util.spec_from_file_location("example_montecarlo", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = module.main(["--quick", "--out", str(tmp_path / "ex")])
    assert out["summary"]["runs"] == 9 and out["summary"]["failed"] == 0
    assert (tmp_path / "ex" / "envelope.png").exists() and len(out["batch_rms_eps_deg"]) == 64
    assert out["env_mean_return"] < 0
