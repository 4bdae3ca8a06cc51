"""The 2-DOF example scripts run headless, quickly, and print what their docs say."""

import importlib.util
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_identify_example(tmp_path, capsys):
    report = _load("twodof_identify").main(["--out", str(tmp_path), "--duration", "20"])
    assert (tmp_path / "fit.png").is_file() and (tmp_path / "record.csv").is_file()
    assert report["rms_deg"]["theta"] < 0.3
    assert report["nominal_rms_deg"]["theta"] > 10 * report["rms_deg"]["theta"]
    assert "free-run RMS, identified" in capsys.readouterr().out


def test_control_example(tmp_path, capsys):
    results = _load("twodof_control").main(["--out", str(tmp_path), "--duration", "12"])
    assert (tmp_path / "lqr" / "response.png").is_file()
    assert (tmp_path / "pid" / "metrics.json").is_file()
    steps = results["exact model"]["lqr"]["lqr"]["steps"]
    assert abs(steps[0]["final_error_deg"]) == pytest.approx(0.0, abs=0.1)
    assert "LQR+I, 20% mismatch" in capsys.readouterr().out
