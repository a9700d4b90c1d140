"""Bubble statistics at a measuring height (docs/physics.md §4, the paper's Table 3).

A *crossing* is a step n → n+1 of one track whose centroid goes upwards through
the height h: z_n < h ≤ z_{n+1}. At the crossing (fraction s = (h − z_n)/(z_{n+1} − z_n)):

- diameter D_b = D_n + s (D_{n+1} − D_n) (linear interpolation),
- rise velocity u_b: centroid displacement over time, as the least-squares
  slope of z(t) over the points n − w + 1 … n + w of the same track
  (w = ``velocity_window``; w = 1 is Δz/Δt of the crossing step alone, the
  paper's "centroid displacement between frames"). Default w = 2 (four points,
  three intervals): on a grid of cells comparable to the step, the centroid of
  a thresholded region moves in jumps, and one step is off by up to ±50 % for a
  disc moving half a cell per frame, while w = 2 brings it to a few per cent
  (tests/test_analysis_bubbles.py); the track is never extended across a split
  or a coalescence, so the window only shrinks near a track's ends,
- only the first upward crossing of a track counts (a centroid jittering about
  h is one bubble, not several).

Of the crossings with D_b ≥ min_diameter (paper: h = 0.8 m, D_b ≥ 0.13 m):
mean diameter and mean rise velocity with standard errors s/√n, and the
frequency f = n / (T W) [1/(s·m)] with Poisson error √n / (T W), T the
duration of the tracked record and W the bed width.

Consistency ratio: f · (π D̄_b²/4) / (U0 − U_mf), the fraction of the excess gas
that the counted bubbles carry, as volume per unit width and time divided by the
excess superficial velocity (≈ 0.2 in the paper's experiment).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .tracking import TrackSet

__all__ = [
    "CROSSING_COLUMNS",
    "BubbleStatistics",
    "bubble_crossings",
    "bubble_statistics",
    "consistency_ratio",
    "mean_and_se",
]

CROSSING_COLUMNS = ("track_id", "time", "x", "diameter", "u_b", "frame")


def bubble_crossings(
    tracks: TrackSet,
    height: float = 0.8,
    *,
    velocity_window: int = 2,
    once_per_track: bool = True,
) -> np.ndarray:
    """Upward crossings of ``height`` by tracked centroids (structured array, ``CROSSING_COLUMNS``).

    ``frame`` is the frame that ends the crossing step; ``time`` and ``x`` are
    interpolated to the crossing like the diameter.
    """
    if velocity_window < 1:
        raise ValueError("velocity_window must be >= 1")
    dtype = [("track_id", "i8"), ("time", "f8"), ("x", "f8"), ("diameter", "f8"),
             ("u_b", "f8"), ("frame", "i8")]
    rows = []
    for k in range(tracks.n_tracks):
        s = tracks.points(k)
        z = tracks.z[s]
        if z.size < 2:
            continue
        up = np.nonzero((z[:-1] < height) & (z[1:] >= height))[0]
        if once_per_track:
            up = up[:1]
        t, x, d = tracks.time[s], tracks.x[s], tracks.diameter[s]
        for n in up:
            frac = (height - z[n]) / (z[n + 1] - z[n])
            lo = max(0, n - (velocity_window - 1))
            hi = min(z.size - 1, n + velocity_window)
            tt, zz = t[lo : hi + 1], z[lo : hi + 1]
            if tt.size == 2:
                u = (zz[1] - zz[0]) / (tt[1] - tt[0])
            else:
                u = np.polyfit(tt - tt.mean(), zz, 1)[0]
            rows.append((
                k,
                t[n] + frac * (t[n + 1] - t[n]),
                x[n] + frac * (x[n + 1] - x[n]),
                d[n] + frac * (d[n + 1] - d[n]),
                u,
                int(tracks.frame[s][n + 1]),
            ))
    return np.array(rows, dtype=dtype)


def consistency_ratio(frequency: float, mean_diameter: float, u0: float, u_mf: float) -> float:
    """f · (π D_b²/4) / (U0 − U_mf) [-] (docs/physics.md §4; ≈ 0.2 in the experiment)."""
    return float(frequency * np.pi * mean_diameter**2 / 4.0 / (u0 - u_mf))


@dataclass
class BubbleStatistics:
    """Table 3 quantities with counts and standard errors (None where undefined)."""

    height: float
    min_diameter: float
    duration: float  # T [s]
    bed_width: float  # W [m]
    n_crossings_all: int  # before the size filter
    count: int  # after the size filter
    mean_diameter: float | None
    mean_diameter_se: float | None
    mean_rise_velocity: float | None
    mean_rise_velocity_se: float | None
    frequency: float  # [1/(s m)]
    frequency_se: float
    u0: float | None = None
    u_mf: float | None = None
    consistency_ratio: float | None = None
    consistency_ratio_se: float | None = None

    def to_dict(self) -> dict:
        return asdict(self)


def mean_and_se(v: np.ndarray):
    """(mean, standard error of the mean) of ``v``; None for what is undefined (no values, or one for the SE)."""
    if v.size == 0:
        return None, None
    m = float(np.mean(v))
    se = float(np.std(v, ddof=1) / np.sqrt(v.size)) if v.size > 1 else None
    return m, se


def bubble_statistics(
    tracks: TrackSet,
    height: float = 0.8,
    min_diameter: float = 0.13,
    *,
    bed_width: float,
    duration: float | None = None,
    u0: float | None = None,
    u_mf: float | None = None,
    velocity_window: int = 2,
    crossings: np.ndarray | None = None,
) -> BubbleStatistics:
    """Mean D_b, mean u_b and frequency of bubbles crossing ``height`` with D_b ≥ ``min_diameter``.

    f = n/(T W), se(f) = √n/(T W) (Poisson); se of means = s/√n.
    ``duration`` defaults to the tracked record's span ``t_last − t_first``.
    With ``u0`` and ``u_mf`` also the consistency ratio f·(πD̄²/4)/(U0 − U_mf)
    and its error from the relative errors of f and D̄ (δr/r = √((δf/f)² + (2δD/D)²)).
    """
    if crossings is None:
        crossings = bubble_crossings(tracks, height, velocity_window=velocity_window)
    T = float(tracks.duration if duration is None else duration)
    if not T > 0:
        raise ValueError("duration must be positive")
    sel = crossings[crossings["diameter"] >= min_diameter]
    n = int(sel.size)
    d_m, d_se = mean_and_se(sel["diameter"])
    u_m, u_se = mean_and_se(sel["u_b"])
    f = n / (T * bed_width)
    f_se = np.sqrt(n) / (T * bed_width)
    cr = cr_se = None
    if u0 is not None and u_mf is not None and d_m is not None and u0 > u_mf:
        cr = consistency_ratio(f, d_m, u0, u_mf)
        if n > 0 and d_se is not None:
            cr_se = float(cr * np.hypot(f_se / f, 2.0 * d_se / d_m))
    return BubbleStatistics(
        height=float(height), min_diameter=float(min_diameter), duration=T,
        bed_width=float(bed_width), n_crossings_all=int(crossings.size), count=n,
        mean_diameter=d_m, mean_diameter_se=d_se, mean_rise_velocity=u_m,
        mean_rise_velocity_se=u_se, frequency=float(f), frequency_se=float(f_se),
        u0=None if u0 is None else float(u0), u_mf=None if u_mf is None else float(u_mf),
        consistency_ratio=cr, consistency_ratio_se=cr_se,
    )
