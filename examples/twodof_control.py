"""2-DOF helicopter control: LQR, LQR+I (Quanser weights) and PID with anti-windup.

Runs the scenarios ``twodof-lqr-step`` and ``twodof-pid-step`` (quanser-2dof plant, 1 kHz,
noise and encoder quantisation on), once with the exact model and once with a 20 % model
mismatch, and prints the settling of each step. The artefacts (trajectory.csv,
metrics.json, response.png, step_responses.png) go to ``--out``.

    python examples/twodof_control.py --out runs/example-twodof-control
"""

from __future__ import annotations

import argparse
from pathlib import Path

from helilab import scenarios


def _line(label: str, steps: list[dict]) -> str:
    cells = [f"{s['channel']}@{s['t_step']:g}s: {s['overshoot_pct']:4.1f}% "
             f"err {s['final_error_deg']:+.2f} deg" for s in steps]
    return f"{label:<22} " + " | ".join(cells)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/example-twodof-control"))
    parser.add_argument("--duration", type=float, default=30.0, help="simulated time [s]")
    args = parser.parse_args(argv)
    results = {}
    for mismatch in (None, 0.2):
        lqr = scenarios.run("twodof-lqr-step", duration=args.duration, mismatch=mismatch)
        pid = scenarios.run("twodof-pid-step", duration=args.duration, mismatch=mismatch)
        tag = "exact model" if mismatch is None else f"{mismatch:.0%} mismatch"
        print(_line(f"LQR, {tag}", lqr.metrics["lqr"]["steps"]))
        print(_line(f"LQR+I, {tag}", lqr.metrics["lqr_i"]["steps"]))
        print(_line(f"PID, {tag}", pid.metrics["pid"]["steps"]))
        results[tag] = {"lqr": lqr.metrics, "pid": pid.metrics}
        if mismatch is None:
            lqr.write(args.out / "lqr")
            pid.write(args.out / "pid")
    print(f"wrote {args.out}/lqr and {args.out}/pid")
    return results


if __name__ == "__main__":
    main()
