"""Bubble tracking between consecutive frames (docs/physics.md §4).

Matching, frame n → n+1 (interval Δt):

1. Predicted position of each bubble of frame n: its centroid plus its track's
   last velocity times Δt (the centroid itself for a bubble with no history).
2. **Events from overlap.** The label raster of frame n, each bubble shifted by
   its predicted displacement (rounded to pixels), is overlaid on frame n+1's.
   A bubble of n that overlaps two or more bubbles of n+1 has **split**; a
   bubble of n+1 that overlaps two or more bubbles of n is a **coalescence**.
   Fragments smaller than ``fragment_fraction`` × the other bubble's area are
   ignored (default 0: every detected fragment counts; small noise is removed
   earlier by the detection's ``min_area``). Without label rasters the overlap
   is judged from equivalent circles: |x_b − x̂_a| < (D_a + D_b)/2.
   Every bubble involved in a split or coalescence ends its track (frame n) or
   starts a new one (frame n+1). The centroid of a bubble that loses or gains a
   fragment jumps by (fragment area / total area) × (fragment distance), which
   is not motion; ending the tracks means no such jump becomes a velocity.
3. **One-to-one matching** of the remaining bubbles by predicted position: the
   pair must satisfy |x_b − x̂_a| ≤ search_radius and
   max(A_b/A_a, A_a/A_b) ≤ area_ratio_max; among admissible pairs the total
   distance is minimised (Hungarian assignment, ``linear_sum_assignment``).
   ``search_radius`` defaults to ``max_speed·Δt + 2·max(pixel Δx, Δz)``.

Rise velocity of a step: u = (x_{n+1} − x_n)/(t_{n+1} − t_n), only between
points of one track, so never across a split or a coalescence.

The same tracker follows the bubbles of a 3-D void fraction
(:class:`fluidbed.analysis.bubbles3d.BubbleFrame3D`): positions, pixels and the
overlap are then in (x, y, z), the size compared is the volume, and the
track set has the y column too. What it reads of a frame: ``centres()``,
``spacing``, ``size``, ``diameter``, ``labels``, ``frame``, ``time``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from .bubbles import BubbleFrame

__all__ = ["BubbleTracker", "TrackSet", "track_bubbles", "TRACK_COLUMNS"]

# how a track starts / ends: "first_frame" / "last_frame" (edges of the record), "appear" /
# "lost" (no match: a new bubble, or one that left: joined the freeboard, fell below
# min_area or changed beyond the area bound), "split" / "merge" (the events above)
START_EVENTS = ("first_frame", "appear", "split", "merge")
END_EVENTS = ("last_frame", "lost", "split", "merge")


@dataclass
class _Track:
    track_id: int
    start_event: str
    frames: list = field(default_factory=list)
    times: list = field(default_factory=list)
    bubbles: list = field(default_factory=list)
    centres: list = field(default_factory=list)
    size: list = field(default_factory=list)
    diameter: list = field(default_factory=list)
    end_event: str = ""

    def add(self, fr, j: int, centre: np.ndarray) -> None:
        """Bubble j of frame ``fr``, whose centroid is ``centre`` (row j of ``fr.centres()``)."""
        self.frames.append(fr.frame)
        self.times.append(fr.time)
        self.bubbles.append(j)
        self.centres.append(centre)
        self.size.append(float(fr.size[j]))
        self.diameter.append(float(fr.diameter[j]))

    def velocity(self, dim: int) -> np.ndarray:
        if len(self.times) < 2:
            return np.zeros(dim)
        return (self.centres[-1] - self.centres[-2]) / (self.times[-1] - self.times[-2])


@dataclass
class TrackSet:
    """All tracks: a flat table of points (sorted by track, then frame) and per-track columns.

    Point columns: ``track_id, frame, time, bubble`` (index in its frame),
    ``x, z, area, diameter`` and ``u_x, u_z``, the velocity of the step that
    ends at the point (NaN at a track's first point). Of 3-D bubbles ``area``
    is the volume [m³], and ``y``, ``u_y`` are there too (None in 2-D).
    Per-track columns (index = track id): ``start_event``, ``end_event``,
    ``offsets`` (points of track k are ``offsets[k]:offsets[k+1]``).
    ``t_first``, ``t_last``: the time span of the frames that were tracked.
    """

    track_id: np.ndarray
    frame: np.ndarray
    time: np.ndarray
    bubble: np.ndarray
    x: np.ndarray
    z: np.ndarray
    area: np.ndarray
    diameter: np.ndarray
    u_x: np.ndarray
    u_z: np.ndarray
    offsets: np.ndarray
    start_event: np.ndarray
    end_event: np.ndarray
    t_first: float
    t_last: float
    n_frames: int
    y: np.ndarray | None = None
    u_y: np.ndarray | None = None

    @property
    def n_tracks(self) -> int:
        return int(self.offsets.size - 1)

    @property
    def duration(self) -> float:
        return float(self.t_last - self.t_first)

    def points(self, k: int) -> slice:
        return slice(int(self.offsets[k]), int(self.offsets[k + 1]))

    def track_of_bubble(self) -> dict[tuple[int, int], int]:
        """Map (frame, bubble index) → track id."""
        return {(int(f), int(b)): int(t) for f, b, t in zip(self.frame, self.bubble, self.track_id)}

    def summary_table(self) -> np.ndarray:
        """One row per track (``TRACK_COLUMNS``) as a structured array."""
        n = self.n_tracks
        dt = [
            ("track_id", "i8"), ("n_points", "i8"), ("start_frame", "i8"), ("end_frame", "i8"),
            ("t_start", "f8"), ("t_end", "f8"), ("start_event", "U12"), ("end_event", "U12"),
            ("x_start", "f8"), ("z_start", "f8"), ("x_end", "f8"), ("z_end", "f8"),
            ("mean_diameter", "f8"), ("mean_u_x", "f8"), ("mean_u_z", "f8"),
        ]
        out = np.zeros(n, dtype=dt)
        for k in range(n):
            s = self.points(k)
            i0, i1 = s.start, s.stop - 1
            dur = self.time[i1] - self.time[i0]
            out[k] = (
                k, s.stop - s.start, self.frame[i0], self.frame[i1], self.time[i0], self.time[i1],
                self.start_event[k], self.end_event[k], self.x[i0], self.z[i0], self.x[i1],
                self.z[i1], self.diameter[s].mean(),
                (self.x[i1] - self.x[i0]) / dur if dur > 0 else np.nan,
                (self.z[i1] - self.z[i0]) / dur if dur > 0 else np.nan,
            )
        return out


TRACK_COLUMNS = (
    "track_id", "n_points", "start_frame", "end_frame", "t_start", "t_end", "start_event",
    "end_event", "x_start", "z_start", "x_end", "z_end", "mean_diameter", "mean_u_x", "mean_u_z",
)


class BubbleTracker:
    """Incremental tracker: feed :class:`BubbleFrame` objects in time order with
    :meth:`update`, then call :meth:`finish`. Only the previous frame's label
    raster is kept, so long runs can be streamed."""

    def __init__(
        self,
        *,
        search_radius: float | None = None,
        max_speed: float = 3.0,
        area_ratio_max: float = 1.5,
        fragment_fraction: float = 0.0,
        use_overlap: bool = True,
    ) -> None:
        if area_ratio_max < 1:
            raise ValueError("area_ratio_max must be >= 1")
        self.search_radius = search_radius
        self.max_speed = max_speed
        self.area_ratio_max = area_ratio_max
        self.fragment_fraction = fragment_fraction
        self.use_overlap = use_overlap
        self._tracks: list[_Track] = []
        self._prev: BubbleFrame | None = None
        self._prev_track: np.ndarray = np.zeros(0, dtype=int)  # bubble index -> track id
        self._t_first: float | None = None
        self._t_last: float = 0.0
        self._n_frames = 0

    # ------------------------------------------------------------------ helpers
    def _new_track(self, fr: BubbleFrame, j: int, event: str, centres: np.ndarray) -> int:
        tid = len(self._tracks)
        t = _Track(track_id=tid, start_event=event)
        t.add(fr, j, centres[j])
        self._tracks.append(t)
        return tid

    def _links(self, a, b, pred: np.ndarray) -> np.ndarray:
        """Boolean (na, nb): bubble a (moved to its prediction) overlaps bubble b."""
        na, nb = len(a), len(b)
        if na == 0 or nb == 0:
            return np.zeros((na, nb), dtype=bool)
        la, lb = a.labels, b.labels
        if self.use_overlap and la is not None and lb is not None and la.shape == lb.shape:
            index = np.nonzero(la)
            ia = la[index] - 1
            shift = np.rint((pred - a.centres()) / np.asarray(a.spacing)).astype(int)
            moved = [i + shift[ia, axis] for axis, i in enumerate(index)]
            ok = np.all([(i >= 0) & (i < n) for i, n in zip(moved, lb.shape)], axis=0)
            ia, ib = ia[ok], lb[tuple(i[ok] for i in moved)] - 1
            hit = ib >= 0
            links = np.zeros((na, nb), dtype=bool)
            links[ia[hit], ib[hit]] = True
            return links
        d = np.linalg.norm(pred[:, None, :] - b.centres()[None, :, :], axis=2)
        return d < 0.5 * (a.diameter[:, None] + b.diameter[None, :])

    # ------------------------------------------------------------------ public
    def update(self, fr) -> None:
        """Add the next frame (its time must be later than the previous one's)."""
        self._n_frames += 1
        if self._t_first is None:
            self._t_first = fr.time
        prev = self._prev
        centres = fr.centres()  # (m, dim), once per frame
        if prev is None:
            self._prev_track = np.array([self._new_track(fr, j, "first_frame", centres) for j in range(len(fr))],
                                        dtype=int)
            self._prev, self._t_last = fr, fr.time
            return
        dt = fr.time - prev.time
        if not dt > 0:
            raise ValueError("frames must be given in increasing time")
        na, nb = len(prev), len(fr)
        dim = len(prev.spacing)
        pred = prev.centres() + dt * np.array([self._tracks[t].velocity(dim) for t in self._prev_track]).reshape(na, dim)

        links = self._links(prev, fr, pred)
        ff = self.fragment_fraction
        sig_child = links & (fr.size[None, :] >= ff * prev.size[:, None])
        sig_parent = links & (prev.size[:, None] >= ff * fr.size[None, :])
        split = sig_child.sum(axis=1) >= 2  # (na,)
        merged = sig_parent.sum(axis=0) >= 2  # (nb,)
        end_as = np.full(na, "", dtype=object)
        start_as = np.full(nb, "", dtype=object)
        end_as[split] = "split"
        start_as[np.any(sig_child[split], axis=0)] = "split"
        merge_parents = np.any(sig_parent[:, merged], axis=1)
        end_as[merge_parents & ~split] = "merge"
        start_as[merged] = "merge"

        # one-to-one matching among bubbles not involved in an event
        match_b = np.full(na, -1, dtype=int)
        free_a = np.nonzero(end_as == "")[0]
        free_b = np.nonzero(start_as == "")[0]
        if free_a.size and free_b.size:
            radius = self.search_radius
            if radius is None:
                radius = self.max_speed * dt + 2.0 * max(prev.spacing)
            d = np.linalg.norm(pred[free_a][:, None, :] - centres[free_b][None, :, :], axis=2)
            ratio = fr.size[None, free_b] / prev.size[free_a, None]
            ratio = np.maximum(ratio, 1.0 / ratio)
            ok = (d <= radius) & (ratio <= self.area_ratio_max)
            if ok.any():
                big = 1e6 * (1.0 + d.max())
                cost = np.where(ok, d, big)
                r, c = linear_sum_assignment(cost)
                good = ok[r, c]
                match_b[free_a[r[good]]] = free_b[c[good]]

        new_track = np.full(nb, -1, dtype=int)
        for j in range(na):
            t = self._tracks[self._prev_track[j]]
            if match_b[j] >= 0:
                t.add(fr, match_b[j], centres[match_b[j]])
                new_track[match_b[j]] = t.track_id
            else:
                t.end_event = end_as[j] or "lost"
        for k in range(nb):
            if new_track[k] < 0:
                new_track[k] = self._new_track(fr, k, start_as[k] or "appear", centres)
        self._prev, self._prev_track, self._t_last = fr, new_track, fr.time

    def finish(self) -> TrackSet:
        """Close open tracks (``end_event = "last_frame"``) and return the :class:`TrackSet`."""
        for t in self._tracks:
            if not t.end_event:
                t.end_event = "last_frame"
        tracks = self._tracks
        lens = np.array([len(t.frames) for t in tracks], dtype=int)
        offsets = np.concatenate([[0], np.cumsum(lens)]).astype(int)

        def cat(name, dtype=float):
            if not tracks:
                return np.zeros(0, dtype=dtype)
            return np.concatenate([np.asarray(getattr(t, name), dtype=dtype) for t in tracks])

        time = cat("times")
        dim = 2 if self._prev is None else len(self._prev.spacing)
        centres = np.concatenate([np.reshape(t.centres, (-1, dim)) for t in tracks]) if tracks else np.zeros((0, dim))
        u = np.full(centres.shape, np.nan)
        if time.size > 1:
            dtp = np.diff(time)
            cont = np.ones(time.size - 1, dtype=bool)
            cont[offsets[1:-1] - 1] = False  # no step across track boundaries
            with np.errstate(divide="ignore", invalid="ignore"):
                u[1:] = np.where(cont[:, None], np.diff(centres, axis=0) / dtp[:, None], np.nan)
        three_d = dim == 3
        return TrackSet(
            track_id=np.repeat(np.arange(len(tracks)), lens),
            frame=cat("frames", int),
            time=time,
            bubble=cat("bubbles", int),
            x=centres[:, 0],
            z=centres[:, -1],
            area=cat("size"),
            diameter=cat("diameter"),
            u_x=u[:, 0],
            u_z=u[:, -1],
            y=centres[:, 1] if three_d else None,
            u_y=u[:, 1] if three_d else None,
            offsets=offsets,
            start_event=np.array([t.start_event for t in tracks], dtype="U12"),
            end_event=np.array([t.end_event for t in tracks], dtype="U12"),
            t_first=float(self._t_first if self._t_first is not None else 0.0),
            t_last=float(self._t_last),
            n_frames=self._n_frames,
        )


def track_bubbles(frames, **kwargs) -> TrackSet:
    """Track a sequence of :class:`BubbleFrame` (time order); kwargs go to :class:`BubbleTracker`."""
    tr = BubbleTracker(**kwargs)
    for fr in frames:
        tr.update(fr)
    return tr.finish()
