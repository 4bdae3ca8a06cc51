"""Preprocessing of a flight record: zero-phase moving average (25) and trim removal."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.signal

from helilab.errors import ConfigurationError, DataError
from helilab.ident.hover.data import INPUTS, OUTPUTS, FlightRecord

#: Shortest identification or validation part accepted [samples].
MIN_PART = 50


@dataclass(frozen=True)
class Prepared:
    """A preprocessed record: filtered, trim removed, split into identification/validation.

    Attributes
    ----------
    t : ndarray, shape (M,)
        Time [s].
    u : ndarray, shape (M, 4)
        Inputs :data:`INPUTS` minus trim [-].
    y : ndarray, shape (M, 8)
        Outputs :data:`OUTPUTS` minus trim (SI).
    dt : float
        Sample step [s].
    n_id : int
        Samples ``0..n_id-1`` identify, ``n_id..M-1`` validate.
    trim : dict
        Removed trim value of every channel.
    filter_points : int
        Length of the moving average (1 = unfiltered).
    """

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    dt: float
    n_id: int
    trim: dict[str, float]
    filter_points: int

    @property
    def n(self) -> int:
        """Number of samples."""
        return self.t.size

    @property
    def has_validation(self) -> bool:
        """Whether a validation part exists."""
        return self.n_id < self.n

    def inputs(self, names: tuple[str, ...]) -> np.ndarray:
        """Columns of ``u`` by name."""
        return np.ascontiguousarray(self.u[:, [INPUTS.index(n) for n in names]])

    def outputs(self, names: tuple[str, ...]) -> np.ndarray:
        """Columns of ``y`` by name."""
        return np.ascontiguousarray(self.y[:, [OUTPUTS.index(n) for n in names]])


def moving_average_filtfilt(x: np.ndarray, points: int = 10) -> np.ndarray:
    """The ``points``-point moving average of eq. (25), run forward and backward.

    Parameters
    ----------
    x : ndarray, shape (M,) or (M, k)
        Signals along axis 0.
    points : int
        Window length (10 in the paper); 1 returns a copy.

    Notes
    -----
    Zero phase like MATLAB ``filtfilt`` (scipy's odd-extension padding of 3 window lengths);
    the amplitude response is the square of the moving average's.
    """
    if points < 1:
        raise ConfigurationError(f"filter length must be >= 1, got {points}")
    x = np.asarray(x, dtype=np.float64)
    if points == 1:
        return x.copy()
    if x.shape[0] <= 3 * points:
        raise DataError(f"record of {x.shape[0]} samples is too short for a {points}-point "
                        "zero-phase filter")
    b = np.full(points, 1.0 / points)
    return scipy.signal.filtfilt(b, [1.0], x, axis=0)


def preprocess(record: FlightRecord, *, validation_split: float = 0.3,
               filter_points: int = 10, trim_window_s: float | None = None) -> Prepared:
    """Filter every channel, remove the trim, split identification/validation.

    Parameters
    ----------
    record : FlightRecord
        Validated raw record.
    validation_split : float
        Fraction of the record, at its end, kept for validation [-], ``0 <= split < 1``
        (0: no validation part).
    filter_points : int
        Moving-average length (10 as in the paper; 1 disables filtering).
    trim_window_s : float, optional
        Trim = mean over the first ``trim_window_s`` seconds (a steady hover before the
        excitations); default: mean over the identification part.

    Notes
    -----
    Inputs and outputs go through the same linear filter, so for the LTI model the filtered
    outputs are the response to the filtered inputs (up to end transients).
    """
    if not 0.0 <= validation_split < 1.0:
        raise ConfigurationError(f"validation split must be in [0, 1), got {validation_split}")
    M = record.n
    n_id = int(round(M * (1.0 - validation_split)))
    if n_id < MIN_PART or (n_id < M and M - n_id < MIN_PART):
        raise DataError(f"record of {M} samples split {1 - validation_split:.2f}/"
                        f"{validation_split:.2f} leaves fewer than {MIN_PART} samples in a part")
    u = moving_average_filtfilt(np.column_stack([record.column(c) for c in INPUTS]),
                                filter_points)
    y = moving_average_filtfilt(np.column_stack([record.column(c) for c in OUTPUTS]),
                                filter_points)
    if trim_window_s is None:
        n_trim = n_id
    else:
        n_trim = int(round(trim_window_s / record.dt))
        if not 1 <= n_trim <= M:
            raise ConfigurationError(f"trim window {trim_window_s} s does not fit the record "
                                     f"({M * record.dt:.3g} s)")
    u_trim = u[:n_trim].mean(axis=0)
    y_trim = y[:n_trim].mean(axis=0)
    trim = dict(zip(INPUTS + OUTPUTS, np.concatenate([u_trim, y_trim]).tolist(), strict=True))
    return Prepared(record.column("t"), u - u_trim, y - y_trim, record.dt, n_id, trim,
                    filter_points)
