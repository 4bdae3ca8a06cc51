"""The Quanser 3-DOF benchmark: reference-code and paper controllers on the multibody plant.

Runs the public Simulink benchmark (``quanser3dof-reference``), then the same travel steps
with the paper's controller (Table I model, Table III gains), and with the controller flying
its own control model as the plant; prints the tracking metrics and writes the artefacts of
the reference run (trajectory.csv, metrics.json, response.png). See docs/quanser3dof.md.

    python examples/quanser3dof_benchmark.py --out runs/example-quanser3dof
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from helilab import scenarios
from helilab.loops import quanser3dof as q3
from helilab.scenarios.quanser3dof import reference_setup


def _line(name: str, metrics: dict) -> str:
    rms = metrics["rms_error_deg"]
    after = [s["error_after_deg"] for s in metrics["lambda_steps"]]
    after = ", ".join("-" if a is None else f"{a:.2f}" for a in after)
    return (f"{name:<34} RMS lambda/eps/theta {rms['lambda']:6.2f} {rms['epsilon']:5.2f} "
            f"{rms['theta']:5.2f} deg | lambda error 8 s after each step: {after}")


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/example-quanser3dof"))
    parser.add_argument("--duration", type=float, default=45.0, help="simulated time [s]")
    args = parser.parse_args(argv)

    ref = scenarios.run("quanser3dof-reference", duration=args.duration)
    ref.write(args.out)
    base = reference_setup()
    paper = q3.run(dataclasses.replace(base, gains=q3.fl_variant("paper"),
                                       controller_model=q3.control_params("paper")),
                   duration=args.duration)
    own = q3.run(dataclasses.replace(base, plant=q3.control_params("reference-code")),
                 duration=args.duration)
    print(_line("reference-code controller", ref.metrics))
    print(_line("paper controller", paper.metrics))
    print(_line("reference-code on the control model", own.metrics))
    print(f"wrote {args.out}/trajectory.csv, metrics.json, response.png "
          f"(simulation {ref.metrics['wall_time_s']:.3f} s for {args.duration:g} s)")
    return {"reference": ref.metrics, "paper": paper.metrics, "control_model": own.metrics}


if __name__ == "__main__":
    main()
