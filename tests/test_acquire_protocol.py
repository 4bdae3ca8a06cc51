"""The board protocol, the potentiometer scaling and the acquisition files (no board)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from helilab.errors import DataError, HardwareError, ParameterError
from helilab.hw import protocol as proto
from helilab.hw.calibration import AxisCalibration, Calibration, load_calibration
from helilab.hw.recording import (
    SIDECAR_SUFFIX,
    CsvRecorder,
    XlsxRecorder,
    open_recorder,
    read_recording,
    sidecar_to_xlsx,
)


# ------------------------------------------------------------------------------ protocol
def _crc8_bitwise(data: bytes) -> int:
    crc = 0
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x07) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc


def test_crc8_table_equals_the_bitwise_definition():
    rng = np.random.default_rng(7)
    for n in range(0, 80):
        data = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
        assert proto.crc8(data) == _crc8_bitwise(data)


def test_crc8_catalogue_check_value():
    # CRC-8 (poly 0x07, init 0, no reflection, no xorout): check value of "123456789" is
    # 0xF4 in the CRC catalogue (reveng, "CRC-8/SMBUS").
    assert proto.crc8(b"123456789") == 0xF4
    assert proto.crc8(b"") == 0


@pytest.mark.parametrize("cmd", sorted(proto.COMMANDS))
def test_command_round_trip(cmd):
    args = tuple(range(-3, -3 + len(proto.COMMANDS[cmd])))
    line = proto.encode_command(cmd, *args)
    assert line.endswith(b"\n") and len(line) <= proto.MAX_LINE
    assert proto.decode_command(line) == proto.Command(cmd, args)


def test_reply_round_trip_and_wrap():
    line = proto.encode_reply("S", 2**32 + 5, 2**32 + 7, 100, 1023)
    r = proto.decode_reply(line)
    assert (r.tag, r.seq, r.t_us, r.ints()) == ("S", 5, 7, (100, 1023))
    assert r.named() == {"adc_pitch": "100", "adc_yaw": "1023"}
    worst = proto.encode_reply("STA", 2**32 - 1, 2**32 - 1, 1, 1_000_000, -12000, -12000, 10000,
                               2**32 - 1)
    assert len(worst) <= proto.MAX_REPLY_LINE
    # differences across the uint32 wrap
    assert proto.elapsed_us(5, 2**32 - 5) == 10
    assert proto.seq_gap(0, 2**32 - 1) == 0
    assert proto.seq_gap(3, 2**32 - 1) == 3
    assert proto.seq_gap(7, None) == 0


def test_every_single_byte_corruption_is_detected():
    line = proto.encode_reply("S", 123, 456789, 511, 2)
    body_len = line.index(b"*")
    for i in range(body_len):
        for delta in (1, 2, 7, 64):
            bad = bytearray(line)
            bad[i] = (bad[i] + delta) % 128 or 1
            if bad[i] == ord("\n"):
                continue
            with pytest.raises(proto.FrameError):
                proto.decode_reply(bytes(bad))


def test_framing_rejects_bad_bodies_and_lines():
    with pytest.raises(HardwareError, match="must not contain"):
        proto.frame("MOT 1*2")
    with pytest.raises(HardwareError, match="longer than"):
        proto.frame("X" * proto.MAX_LINE)
    with pytest.raises(HardwareError, match="takes 2 argument"):
        proto.encode_command("MOT", 1)
    with pytest.raises(HardwareError, match="integer"):
        proto.encode_command("MOT", 1.5, 0)
    with pytest.raises(HardwareError, match="unknown protocol command"):
        proto.encode_command("FLY")
    with pytest.raises(proto.FrameError, match="checksum"):
        proto.decode_reply(b"OK 1 2 STP\n")
    with pytest.raises(proto.FrameError, match="needs 2 fields"):
        proto.decode_reply(proto.frame("S 1 2 3"))


@pytest.mark.parametrize(("line", "code", "cmd"), [
    (b"MOT 1 2*00\n", "CRC", "?"),
    (b"MOT 1 2\n", "FMT", "?"),
    (proto.frame("FLY 1"), "CMD", "?"),
    (proto.frame("MOT 1"), "ARG", "MOT"),
    (proto.frame("MOT 1 x"), "ARG", "MOT"),
])
def test_board_side_refusals(line, code, cmd):
    with pytest.raises(proto.CommandError) as info:
        proto.decode_command(line)
    assert (info.value.code, info.value.cmd) == (code, cmd)
    assert code in proto.ERROR_CODES


# ---------------------------------------------------------------------------- calibration
def test_potentiometer_scaling_round_trip_and_ends():
    axis = AxisCalibration()  # 300 degrees over 1023 counts, zero at 512
    assert axis.rad_per_count == pytest.approx(math.radians(300) / 1023)
    for counts in (0, 1, 300, 512, 777, 1023):
        assert axis.to_counts(axis.to_angle(counts)) == counts
    assert axis.to_angle(512) == 0.0
    assert axis.to_counts(math.radians(200)) == 1023  # beyond the pot's travel
    assert axis.to_counts(-math.radians(200)) == 0
    assert axis.saturated(0) and axis.saturated(1023) and not axis.saturated(1022)
    flipped = AxisCalibration(rad_per_count=-axis.rad_per_count)
    assert flipped.to_angle(600) == pytest.approx(-axis.to_angle(600))


def test_calibration_file(tmp_path):
    path = tmp_path / "cal.json"
    path.write_text('{"yaw": {"zero_counts": 400, "rad_per_count": -0.01}}')
    cal = load_calibration(path)
    assert cal.pitch == AxisCalibration()
    assert cal.yaw.to_angle(410) == pytest.approx(-0.1)
    path.write_text('{"yaw": {"gain": 1}}')
    with pytest.raises(ParameterError, match="keys among"):
        load_calibration(path)
    with pytest.raises(ParameterError, match="non-zero"):
        AxisCalibration(rad_per_count=0.0)
    with pytest.raises(ParameterError, match="unknown sensor"):
        Calibration().axis("roll")


# ------------------------------------------------------------------------------ recording
def _count_rows(path):
    lines = path.read_text().splitlines()
    return sum(1 for ln in lines if not ln.startswith("#")) - 1


def test_csv_is_readable_while_written_and_finalized_atomically(tmp_path):
    path = tmp_path / "run.csv"
    rec = CsvRecorder(path, ("pitch", "yaw"), {"status": "running", "samples": 0})
    for k in range(5):
        rec.append(0.01 * k, (0.1 * k, -0.2 * k))
    # as if the process died here: everything appended is in the file
    mid = read_recording(path)
    assert mid.metadata["status"] == "running"
    assert list(mid.data.columns) == ["t", "pitch", "yaw"]
    np.testing.assert_allclose(mid.data["yaw"], -0.2 * np.arange(5))
    rec.append(0.05, (0.5, -1.0))
    rec.finalize({"status": "complete", "samples": 6, "crc_errors": 0})
    done = read_recording(path)
    assert done.metadata == {"format": "helilab-acquisition 1", "status": "complete",
                             "samples": 6, "crc_errors": 0}
    np.testing.assert_allclose(done.data["t"], 0.01 * np.arange(6))
    assert _count_rows(path) == 6
    assert [p.name for p in tmp_path.iterdir()] == ["run.csv"]  # no temporary left


def test_xlsx_goes_through_a_sidecar(tmp_path):
    path = tmp_path / "run.xlsx"
    rec = XlsxRecorder(path, ("yaw",), {"status": "running"})
    rec.append(0.0, (0.25,))
    rec.append(0.01, (0.5,))
    sidecar = tmp_path / ("run.xlsx" + SIDECAR_SUFFIX)
    assert sidecar.exists() and not path.exists()
    assert len(read_recording(sidecar).data) == 2
    rec.finalize({"status": "complete", "samples": 2})
    assert path.exists() and not sidecar.exists()
    back = read_recording(path)
    assert back.metadata["status"] == "complete" and back.metadata["samples"] == 2
    np.testing.assert_allclose(back.data.to_numpy(), [[0.0, 0.25], [0.01, 0.5]])


def test_left_over_sidecar_converts(tmp_path):
    path = tmp_path / "crash.xlsx"
    rec = XlsxRecorder(path, ("pitch",), {"status": "running"})
    rec.append(0.0, (1.0,))  # then the process is killed: no finalize
    out = sidecar_to_xlsx(rec.sidecar)
    assert out == path
    assert read_recording(path).data["pitch"].tolist() == [1.0]


def test_output_names_are_checked(tmp_path):
    (tmp_path / "old.csv").write_text("precious")
    with pytest.raises(DataError, match="exists"):
        open_recorder(tmp_path / "old.csv", ("pitch",), {})
    assert (tmp_path / "old.csv").read_text() == "precious"
    with pytest.raises(DataError, match=r"\.csv or \.xlsx"):
        open_recorder(tmp_path / "run.txt", ("pitch",), {})
    with pytest.raises(DataError, match="folder"):
        open_recorder(tmp_path / "nope" / "run.csv", ("pitch",), {})
    with pytest.raises(DataError, match="one line"):
        open_recorder(tmp_path / "m.csv", ("pitch",), {"message": "a\nb"})
