"""Robustness campaign, batch API and Gymnasium environment of the 3-DOF benchmark.

1. A Monte-Carlo campaign: every plant parameter of ``quanser3dof-reference`` dispersed by
   +-10 % (nominal, lower and upper sets plus random draws), the controller nominal, run in
   compiled batches on all cores; writes runs.parquet/csv, summary.json, envelope.png and
   histograms.png and prints the headline percentiles. ``--scheduler tcp://host:8786``
   sends the chunks to a Dask cluster instead (see docs/scaling.md).
2. The batch API directly: the same loop with 64 different elevation references in one call.
3. The vectorised Gymnasium environment: 256 rigs stepped with a constant hover thrust.

    python examples/montecarlo.py --n 200 --out runs/example-montecarlo

``HELILAB_TEST_EXAMPLES=1`` (or ``--quick``) shrinks it to a few short runs.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np


def campaign(n: int, duration: float, out: Path, scheduler: str | None) -> dict:
    from helilab.campaign import CampaignConfig, run_campaign

    config = CampaignConfig("quanser3dof-reference", n=n, spread=0.1, seed=2026,
                            duration=duration, chunk_size=50)
    result = run_campaign(config, out, scheduler=scheduler, progress=True)
    s = result.summary
    print(f"{s['runs']} runs, {s['failed']} failed (|epsilon| > {s['envelope_deg']:g} deg "
          f"or diverged); written to {out}")
    for name in ("rms_error_deg_lambda", "rms_error_deg_epsilon", "max_abs_deg_epsilon"):
        m = s["metrics"][name]
        print(f"  {name:<24} median {m['median']:7.3f}  5-95 % [{m['p5']:.3f}, {m['p95']:.3f}]")
    return s


def batch(duration: float) -> np.ndarray:
    from helilab.campaign import quanser3dof as cq
    from helilab.loops import quanser3dof as q3
    from helilab.scenarios.quanser3dof import reference_setup
    from helilab.sim.batch import simulate_batch

    setup = reference_setup()
    loop = q3.build_loop(setup)
    eps_r = np.linspace(5.0, 15.0, 64)
    refs = np.array([q3.Reference(times=(0.0,), lambda_deg=(0.0,), epsilon_deg=(e,)).pack()
                     for e in eps_r])
    x0 = np.array(setup.x0)
    res = simulate_batch(loop, duration, x0, x0, options=setup.options(), reference_params=refs,
                         metrics=cq.metric_spec(setup))
    rms = np.array([res.run_metrics(i)["rms_error_deg"]["epsilon"] for i in range(res.n_runs)])
    print(f"64 elevation set-points in {res.wall_time_s * 1e3:.0f} ms: RMS eps error "
          f"{rms.min():.2f}-{rms.max():.2f} deg (largest at eps_r = {eps_r[rms.argmax()]:.1f} deg)")
    return rms


def environment(steps: int) -> float:
    import gymnasium as gym

    import helilab.envs  # noqa: F401  (registers helilab/Quanser3DOF-v0)

    env = gym.make_vec("helilab/Quanser3DOF-v0", num_envs=256,
                       vectorization_mode="vector_entry_point")
    env.reset(seed=0)
    total = np.zeros(256)
    for _ in range(steps):
        _, reward, *_ = env.step(np.full((256, 2), 0.55, dtype=np.float32))
        total += reward
    print(f"256 environments x {steps} steps (open-loop hover thrust): mean return "
          f"{total.mean():.2f}")
    return float(total.mean())


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=200, help="random runs")
    parser.add_argument("--duration", type=float, default=45.0, help="simulated time [s]")
    parser.add_argument("--out", type=Path, default=Path("runs/example-montecarlo"))
    parser.add_argument("--scheduler", default=None, help="Dask scheduler address")
    parser.add_argument("--quick", action="store_true", help="a few short runs")
    args = parser.parse_args(argv)
    if args.quick or os.environ.get("HELILAB_TEST_EXAMPLES") == "1":
        args.n, args.duration = 6, 3.0
    summary = campaign(args.n, args.duration, args.out, args.scheduler)
    rms = batch(min(args.duration, 10.0))
    ret = environment(50 if args.duration < 10 else 500)
    return {"summary": summary, "batch_rms_eps_deg": rms, "env_mean_return": ret}


if __name__ == "__main__":
    main()
