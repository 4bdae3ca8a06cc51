"""Figures of a simulated automatic flight (as Figs. 11 and 12 of seed 001).

Each function returns a writer ``path -> path`` for :class:`helilab.scenarios.ScenarioResult`
(drawn only when written, Agg backend).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from helilab.control import hover_autopilot as ap
from helilab.plants import hover_flight as hf
from helilab.plotting import figure, save
from helilab.scenarios.hover_metrics import min_enclosing_circle


def path3d_figure(df: pd.DataFrame, plan: ap.FlightPlan, title: str):
    """Writer of the 3-D flight path with the waypoints (as Fig. 11 of seed 001)."""

    def write(path: Path) -> Path:
        import matplotlib.pyplot as plt

        fig = plt.figure(figsize=(7.0, 5.5))
        ax = fig.add_subplot(projection="3d")
        ax.plot(df["p_y"], df["p_x"], df["h"], lw=1.2, label="flight path")
        wp = plan.points
        route = np.vstack([[wp[0, 0], wp[0, 1], 0.0], wp, [wp[-1, 0], wp[-1, 1], 0.0]])
        ax.plot(route[:, 1], route[:, 0], route[:, 2], "k:", lw=1, label="planned")
        for k, (n, e, h) in enumerate(route):
            ax.text(e, n, h, chr(ord("A") + k), fontsize=9)
        ax.set_xlabel("east [m]")
        ax.set_ylabel("north [m]")
        ax.set_zlabel("altitude [m]")
        ax.set_title(title)
        ax.legend(loc="upper left", fontsize=8)
        return save(fig, path)

    return write


def horizontal_figure(df: pd.DataFrame, plan: ap.FlightPlan, metrics: dict[str, Any],
                      title: str):
    """Writer of the horizontal track with the hover circle (as Fig. 12 of seed 001)."""

    def write(path: Path) -> Path:
        fig, ax = figure(1, 1, height=6.0, width=7.0)
        a = ax[0, 0]
        wp = plan.points
        a.plot(wp[:, 1], wp[:, 0], "k:", lw=1, label="polyline")
        for k, (n, e, _) in enumerate(wp):
            a.annotate(chr(ord("B") + k), (e, n), fontsize=9)
        a.plot(df["p_y"], df["p_x"], lw=1.2, label="flight")
        hover = df["mode"].to_numpy() == ap.HOVER
        if hover.any():
            c, r = min_enclosing_circle(df[["p_x", "p_y"]].to_numpy()[hover])
            t = np.linspace(0, 2 * np.pi, 200)
            a.plot(c[1] + r * np.sin(t), c[0] + r * np.cos(t), "r-", lw=1,
                   label=f"hover circle {2 * r:.2f} m")
        a.set_xlabel("east [m]")
        a.set_ylabel("north [m]")
        a.set_aspect("equal", adjustable="datalim")
        a.legend(fontsize=8)
        a.set_title(title)
        return save(fig, path)

    return write


def time_figure(df: pd.DataFrame, title: str):
    """Writer of positions, attitude and commands against time."""

    def write(path: Path) -> Path:
        fig, ax = figure(3, 1, height=2.2)
        t = df["t"]
        for name, ref, lab in (("p_x", "x_ref", "north"), ("p_y", "y_ref", "east")):
            ax[0, 0].plot(t, df[name], label=lab)
            ax[0, 0].plot(t, df[ref], "k:", lw=0.8)
        ax[0, 0].plot(t, df["h"], label="altitude")
        ax[0, 0].plot(t, -df["z_ref"], "k:", lw=0.8)
        ax[0, 0].set_ylabel("position [m]")
        for name in ("theta", "phi", "psi"):
            ax[1, 0].plot(t, np.degrees(df[name]), label=name)
        ax[1, 0].set_ylabel("attitude [deg]")
        for name in hf.INPUT_NAMES:
            ax[2, 0].plot(t, df[f"{name}_sat"], label=name)
        ax[2, 0].set_ylabel("command [-]")
        ax[2, 0].set_xlabel("t [s]")
        for a in ax[:, 0]:
            a.legend(fontsize=7, loc="upper right")
        ax[0, 0].set_title(title)
        return save(fig, path)

    return write
