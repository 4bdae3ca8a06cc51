"""End to end: `helilab board-sim` and `helilab acquire` as real processes, and kills."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from typer.testing import CliRunner

from helilab.cli import app
from helilab.hw.boardsim import BoardSim
from helilab.hw.link import SerialLink
from helilab.hw.recording import SIDECAR_SUFFIX, read_recording

HELILAB = [sys.executable, "-c", "from helilab.cli import main; main()"]


def _acquire_args(port, out, *extra):
    return [*HELILAB, "acquire", "--port", str(port), "--motor", "pitch", "--amplitude", "4",
            "--out", str(out), *extra]


def _rows(path) -> int:
    if not path.exists():
        return 0
    lines = path.read_text().splitlines()
    return max(0, sum(1 for ln in lines if not ln.startswith("#")) - 1)


def _wait_rows(path, n, proc, timeout=30.0) -> None:
    end = time.monotonic() + timeout
    while _rows(path) < n:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < end, f"no {n} rows in {path} after {timeout} s"
        time.sleep(0.05)


def test_ten_second_step_gives_1000_samples_without_gaps(tmp_path):
    """Acceptance: 10 s at 10 ms from the simulated board -> 1000 +- 1 samples, no gaps."""
    link = tmp_path / "ttyBOARD"
    sim = subprocess.Popen([*HELILAB, "board-sim", "--link", str(link)], stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    try:
        device = sim.stdout.readline().strip()
        assert device.startswith("/dev/") and os.path.realpath(link) == device
        out = tmp_path / "step.csv"
        run = subprocess.run([*HELILAB, "acquire", "--port", str(link), "--motor", "yaw",
                              "--amplitude", "6", "--sensor", "both", "--duration", "10",
                              "--period", "0.01", "--out", str(out), "--json"],
                             capture_output=True, text=True, timeout=120)
        assert run.returncode == 0, run.stderr
        meta = json.loads(run.stdout)
        rec = read_recording(out)
        assert abs(len(rec.data) - 1000) <= 1
        assert meta["samples"] == len(rec.data) == rec.metadata["samples"]
        assert (meta["seq_gaps"], meta["crc_errors"], meta["samples_missing"]) == (0, 0, 0)
        np.testing.assert_allclose(np.diff(rec.data["t"]), 0.01, atol=1e-9)
        assert rec.data["t"].iloc[0] == 0.0 and list(rec.data.columns) == ["t", "pitch", "yaw"]
        with SerialLink(str(link)) as board:  # the board itself says: 0 V, not streaming
            board.identify()
            st = board.status()
        assert (st["mv_pitch"], st["mv_yaw"], st["streaming"], st["wdg_trips"]) == (0, 0, 0, 0)
    finally:
        sim.send_signal(signal.SIGINT)
        _, err = sim.communicate(timeout=10)
    assert sim.returncode == 0, err
    assert not link.exists() and not link.is_symlink()  # symlink removed on exit


@pytest.mark.parametrize(("sig", "suffix"), [(signal.SIGINT, ".csv"), (signal.SIGTERM, ".xlsx")])
def test_killing_acquire_mid_run_keeps_samples_and_zeroes_motors(tmp_path, sig, suffix):
    out = tmp_path / f"run{suffix}"
    written = out if suffix == ".csv" else tmp_path / (out.name + SIDECAR_SUFFIX)
    with BoardSim() as board:
        proc = subprocess.Popen(_acquire_args(board.port, out, "--duration", "60"),
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        _wait_rows(written, 40, proc)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=20)
        st = board.state()
    assert proc.returncode == 128 + sig, err
    assert "interrupted by" in err and "motors at 0 V: confirmed" in err
    assert (st.mv_pitch, st.mv_yaw, st.streaming, st.wdg_trips) == (0, 0, False, 0)
    assert st.commands[-1] == "STP"
    rec = read_recording(out)
    assert rec.metadata["status"] == "interrupted"
    assert rec.metadata["samples"] == len(rec.data) >= 40
    np.testing.assert_allclose(np.diff(rec.data["t"]), 0.01, atol=1e-9)
    assert not written.exists() or written == out


def test_hard_kill_leaves_readable_file_and_board_watchdog_stops_motors(tmp_path):
    out = tmp_path / "killed.csv"
    with BoardSim() as board:
        proc = subprocess.Popen(_acquire_args(board.port, out, "--duration", "60"),
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        _wait_rows(out, 30, proc)
        assert board.state().mv_pitch == 4000
        proc.kill()  # SIGKILL: no clean-up possible on the host
        proc.communicate(timeout=10)
        end = time.monotonic() + 5.0
        while board.state().mv_pitch != 0 and time.monotonic() < end:
            time.sleep(0.05)
        st = board.state()
    assert (st.mv_pitch, st.streaming, st.wdg_trips) == (0, False, 1)
    rec = read_recording(out)
    assert rec.metadata["status"] == "running" and len(rec.data) >= 30
    np.testing.assert_allclose(np.diff(rec.data["t"]), 0.01, atol=1e-9)


runner = CliRunner()


@pytest.mark.parametrize(("args", "message"), [
    (["--amplitude", "12.5"], "'--amplitude'"),
    (["--amplitude", "-13"], "'--amplitude'"),
    (["--amplitude", "nan"], "'--amplitude'"),
    (["--motor", "roll"], "roll"),
    (["--sensor", "roll"], "roll"),
    (["--period", "0.0001"], "period"),
])
def test_cli_rejects_bad_options(tmp_path, args, message):
    base = {"--port": "/dev/null", "--motor": "pitch", "--amplitude": "1", "--duration": "1",
            "--out": str(tmp_path / "o.csv")}
    for key, value in zip(args[::2], args[1::2], strict=True):
        base[key] = value
    result = runner.invoke(app, ["acquire", *[x for kv in base.items() for x in kv]])
    assert result.exit_code == 2, result.output
    assert message in result.output
    assert not any(tmp_path.iterdir())


def test_cli_unknown_port_and_silent_board_exit_2(tmp_path):
    res = subprocess.run([*HELILAB, "acquire", "--port", "/dev/ttyNOPE", "--motor", "pitch",
                          "--amplitude", "1", "--duration", "1", "--out", str(tmp_path / "a.csv")],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and "cannot open serial port '/dev/ttyNOPE'" in res.stderr
    master, slave = os.openpty()
    try:
        result = runner.invoke(app, ["acquire", "--port", os.ttyname(slave), "--motor", "yaw",
                                     "--amplitude", "1", "--duration", "1", "--connect-timeout",
                                     "0.3", "--out", str(tmp_path / "b.csv")])
    finally:
        os.close(master)
        os.close(slave)
    assert result.exit_code == 2 and "no board answers" in result.output
    assert not any(tmp_path.iterdir())


def test_cli_refuses_to_overwrite_and_board_sim_bad_link(tmp_path):
    out = tmp_path / "keep.csv"
    out.write_text("earlier run")
    with BoardSim() as board:
        result = runner.invoke(app, ["acquire", "--port", board.port, "--motor", "pitch",
                                     "--amplitude", "1", "--duration", "0.2", "--out", str(out)])
        assert result.exit_code == 2 and "exists" in result.output
        assert board.state().commands == ()  # refused before touching the board
    assert out.read_text() == "earlier run"
    result = runner.invoke(app, ["board-sim", "--link", str(out)])
    assert result.exit_code == 2 and "not a symbolic link" in result.output
    result = runner.invoke(app, ["board-sim", "--set", "nope"])
    assert result.exit_code == 2 and "workstation-2016" in result.output
    result = runner.invoke(app, ["board-sim", "--vmax", "nan"])
    assert result.exit_code == 2 and "--vmax" in result.output
