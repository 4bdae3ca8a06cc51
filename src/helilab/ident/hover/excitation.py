"""Pilot-like small-signal excitations: doublets, 3-2-1-1 and frequency sweeps.

The schedule has two tracks, one for the cyclic inputs (u_lat, u_lon) and one for the
collectives (u_m, u_t), which drive the decoupled horizontal and vertical models. Each
track excites one input at a time (as a pilot does), alternating its two inputs and
cycling through the three manoeuvre types, so every input is excited throughout the
record (identification and validation parts alike). Pulse widths, sweep ranges,
amplitudes and signs are drawn from the caller's generator; every manoeuvre is followed
by a rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from helilab.errors import ConfigurationError
from helilab.ident.hover.data import INPUTS

#: Default manoeuvre amplitudes per input [-] (normalised commands; chosen so that the
#: Table 2 helicopter stays within a few degrees and about 1 m/s of hover).
DEFAULT_AMPLITUDE = {"u_lat": 0.18, "u_lon": 0.18, "u_m": 0.36, "u_t": 0.12}
KINDS = ("doublet", "3211", "sweep")


def doublet(t: np.ndarray, t0: float, width: float, amp: float) -> np.ndarray:
    """+amp for ``width`` s from ``t0``, then -amp for ``width`` s."""
    s = t - t0
    return amp * (((s >= 0) & (s < width)).astype(float) - ((s >= width) & (s < 2 * width)))


def pulses_3211(t: np.ndarray, t0: float, unit: float, amp: float) -> np.ndarray:
    """3-2-1-1: +amp for 3 units, -amp for 2, +amp for 1, -amp for 1 (``unit`` in s)."""
    out = np.zeros_like(t, dtype=float)
    edge = t0
    for length, sign in ((3, 1.0), (2, -1.0), (1, 1.0), (1, -1.0)):
        out[(t >= edge) & (t < edge + length * unit)] = sign * amp
        edge += length * unit
    return out


def sweep(t: np.ndarray, t0: float, duration: float, f0: float, f1: float, amp: float
          ) -> np.ndarray:
    """Exponential frequency sweep from ``f0`` to ``f1`` [Hz] over ``duration`` s, tapered."""
    s = t - t0
    inside = (s >= 0) & (s < duration)
    k = np.log(f1 / f0) / duration
    phase = 2 * np.pi * f0 * (np.expm1(k * s) / k)
    taper = np.clip(np.minimum(s, duration - s) / 0.5, 0.0, 1.0)  # 0.5 s fade in/out
    return np.where(inside, amp * taper * np.sin(phase), 0.0)


@dataclass(frozen=True)
class Manoeuvre:
    """One scheduled manoeuvre."""

    input: str
    kind: str
    t0: float          #: start [s]
    length: float      #: duration [s]
    amplitude: float   #: signed amplitude [-]
    width: float       #: pulse width / 3211 unit [s] (sweeps: start frequency [Hz])
    f1: float = 0.0    #: sweep end frequency [Hz]


TRACKS = (("u_lat", "u_lon"), ("u_m", "u_t"))


def schedule(duration: float, rng: np.random.Generator, *, lead_in: float = 2.0,
             amplitude: dict[str, float] | None = None) -> list[Manoeuvre]:
    """Draw a manoeuvre schedule filling ``duration`` seconds after a hover ``lead_in``."""
    amp = dict(DEFAULT_AMPLITUDE, **(amplitude or {}))
    bad = set(amp) - set(INPUTS)
    if bad:
        raise ConfigurationError(f"amplitude for unknown input(s) {sorted(bad)}")
    out: list[Manoeuvre] = []
    for track in TRACKS:
        t, i = lead_in, 0
        while True:
            m = _manoeuvre(track[i % 2], KINDS[(i // 2) % 3], t, amp, rng)
            if m.t0 + m.length > duration - 0.5:
                break
            out.append(m)
            t = m.t0 + m.length + rng.uniform(1.0, 2.5)
            i += 1
    return sorted(out, key=lambda m: m.t0)


def _manoeuvre(name: str, kind: str, t: float, amp: dict[str, float],
               rng: np.random.Generator) -> Manoeuvre:
    a = amp[name] * rng.uniform(0.7, 1.0) * rng.choice([-1.0, 1.0])
    if kind == "doublet":
        width = rng.uniform(0.4, 1.2)
        return Manoeuvre(name, kind, t, 2 * width, a, width)
    if kind == "3211":
        unit = rng.uniform(0.25, 0.6)
        return Manoeuvre(name, kind, t, 7 * unit, a, unit)
    return Manoeuvre(name, kind, t, rng.uniform(6.0, 10.0), 0.7 * a, rng.uniform(0.1, 0.2),
                     rng.uniform(1.5, 3.0))


def render(manoeuvres: list[Manoeuvre], t: np.ndarray) -> np.ndarray:
    """Excitation signals ``(len(t), 4)`` in :data:`INPUTS` order."""
    out = np.zeros((t.size, len(INPUTS)))
    for m in manoeuvres:
        col = INPUTS.index(m.input)
        if m.kind == "doublet":
            out[:, col] += doublet(t, m.t0, m.width, m.amplitude)
        elif m.kind == "3211":
            out[:, col] += pulses_3211(t, m.t0, m.width, m.amplitude)
        else:
            out[:, col] += sweep(t, m.t0, m.length, m.width, m.f1, m.amplitude)
    return out
