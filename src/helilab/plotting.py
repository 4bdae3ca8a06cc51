"""Matplotlib set-up shared by all figures (non-interactive Agg backend)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402


def figure(nrows: int = 1, ncols: int = 1, *, height: float = 2.2, width: float = 9.0,
           sharex: bool = True):
    """Create a figure with ``nrows x ncols`` axes, sized for reports."""
    fig, axes = plt.subplots(nrows, ncols, figsize=(width, height * nrows), sharex=sharex,
                             squeeze=False)
    return fig, axes


def save(fig, path: str | Path) -> Path:
    """Save and close a figure; returns the path."""
    path = Path(path)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
