"""Run every ``benchmarks/bench_*.py`` and print / store their figures as JSON.

Each benchmark file defines ``run() -> dict`` of figures (and runs as a script on its own).
``make bench`` and ``helilab bench`` call this file; results go to
``bench-results/bench-<UTC time>.json`` and ``bench-results/latest.json``.

Usage: ``python benchmarks/run_all.py [--only sim,twodof] [--quick]``. ``--quick`` sets
``HELILAB_BENCH_QUICK=1`` for benchmarks that offer a small smoke-test size.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as dt
import importlib.util
import json
import os
import platform
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def discover(folder: Path = HERE) -> dict[str, Path]:
    """``{name: path}`` of the benchmark files (``bench_<name>.py``), sorted by name."""
    return {p.stem.removeprefix("bench_"): p for p in sorted(folder.glob("bench_*.py"))}


@contextlib.contextmanager
def _quick(enabled: bool):
    old = os.environ.get("HELILAB_BENCH_QUICK")
    if enabled:
        os.environ["HELILAB_BENCH_QUICK"] = "1"
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("HELILAB_BENCH_QUICK", None)
        else:
            os.environ["HELILAB_BENCH_QUICK"] = old


def run_all(folder: Path = HERE, names: list[str] | None = None, quick: bool = False) -> dict:
    """Run the selected benchmarks (all by default); ``{name: figures}``."""
    found = discover(Path(folder))
    chosen = list(found) if names is None else names
    unknown = [n for n in chosen if n not in found]
    if unknown:
        raise KeyError(f"unknown benchmark(s) {', '.join(unknown)}; known: {', '.join(found)}")
    results = {}
    with _quick(quick or os.environ.get("HELILAB_BENCH_QUICK") == "1"):
        for name in chosen:
            spec = importlib.util.spec_from_file_location(f"helilab_bench_{name}", found[name])
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
            t0 = time.perf_counter()
            figures = dict(module.run())
            figures.setdefault("bench_wall_s", time.perf_counter() - t0)
            results[name] = figures
    return results


def write_results(results: dict, folder: Path, quick: bool = False) -> Path:
    """Store results with a timestamp and machine description; returns the file."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    stamp = dt.datetime.now(dt.UTC)
    doc = {"date": stamp.isoformat(timespec="seconds"),
           "machine": {"platform": platform.platform(), "cpus": os.cpu_count(),
                       "python": sys.version.split()[0]},
           "quick": quick, "results": results}
    path = folder / f"bench-{stamp.strftime('%Y%m%dT%H%M%SZ')}.json"
    text = json.dumps(doc, indent=2) + "\n"
    path.write_text(text)
    (folder / "latest.json").write_text(text)
    return path


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", default=None, help="comma-separated benchmark names")
    parser.add_argument("--quick", action="store_true", help="small smoke-test sizes")
    parser.add_argument("--out", default="bench-results", help="results folder")
    args = parser.parse_args(argv)
    names = None if args.only is None else [s for s in args.only.split(",") if s]
    results = run_all(HERE, names, quick=args.quick)
    path = write_results(results, Path(args.out), quick=args.quick)
    print(json.dumps(results, indent=2))
    print(f"wrote {path}", file=sys.stderr)


if __name__ == "__main__":
    main()
