"""Speed of the acquisition chain: protocol, file writer, simulated board, end to end.

Figures (``run()``):

* ``encode_decode_us``: frame + parse one sample line [µs];
* ``csv_append_us``: append and flush one row [µs];
* ``board_sample_us``: board-sim work per streamed sample at 10 ms (10 RK4 steps of the
  2-DOF model, ADC, framing) when catching up [µs];
* ``e2e_*``: a real acquisition through pyserial and the pty at the fastest period
  (5 ms, 5 s): samples, gaps, checksum errors, wall time and its excess over the duration.

Run as a script to print the figures as JSON.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

from helilab.hw import protocol as proto
from helilab.hw.acquire import StepTest, acquire
from helilab.hw.boardsim import BoardSim
from helilab.hw.recording import CsvRecorder


def _per_call_us(fn, n: int) -> float:
    t0 = time.perf_counter()
    for i in range(n):
        fn(i)
    return (time.perf_counter() - t0) / n * 1e6


def _board_catch_up_us(n: int = 5000) -> float:
    board = BoardSim()  # not started: we drive it by hand
    try:
        board._cmd_str(0, 10_000, 6000, 0)
        t0 = time.perf_counter()
        board._stream_due(n * 10_000)  # n samples overdue at once
        per = (time.perf_counter() - t0) / n * 1e6
        board._out.clear()
        return per
    finally:
        board.close()


def _end_to_end(period: float = 0.005, duration: float = 5.0) -> dict:
    with BoardSim() as board, tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = acquire(board.port, StepTest("yaw", 6.0, ("pitch", "yaw"), duration, period),
                      Path(tmp) / "bench.csv")
        wall = time.perf_counter() - t0
    meta = res.metadata
    return {"e2e_period_s": period, "e2e_duration_s": duration,
            "e2e_samples": meta["samples"], "e2e_samples_expected": meta["samples_expected"],
            "e2e_seq_gaps": meta["seq_gaps"], "e2e_crc_errors": meta["crc_errors"],
            "e2e_wall_s": round(wall, 3), "e2e_overhead_s": round(wall - duration, 3)}


def run() -> dict:
    """Measure and return the figures (see the module docstring)."""
    line = proto.encode_reply("S", 123_456, 987_654_321, 511, 1023)  # a typical sample line
    enc = _per_call_us(lambda i: proto.decode_reply(proto.encode_reply("S", i, i, 511, 512)),
                       20_000)
    with tempfile.TemporaryDirectory() as tmp:
        rec = CsvRecorder(Path(tmp) / "b.csv", ("pitch", "yaw"), {"status": "bench"})
        app = _per_call_us(lambda i: rec.append(i * 0.01, (0.1, 0.2)), 20_000)
        rec.finalize({"status": "bench"})
    return {"line_bytes": len(line), "encode_decode_us": round(enc, 2),
            "csv_append_us": round(app, 2), "board_sample_us": round(_board_catch_up_us(), 1),
            **_end_to_end()}


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
