"""Bubble detection on one void-fraction field (docs/physics.md §4).

A bubble is a connected region of cells with ε ≥ threshold (default 0.8; the
paper also reports 0.85), 8-connected, that is **not connected to the
freeboard**, with equivalent diameter D_b = √(4A/π) and a centroid.

Freeboard rule (chosen here): the freeboard is every component that touches
the top row of the (possibly refined) raster. Above the bed surface each column
has ε ≥ threshold up to the top of the domain, so those cells belong to a
component that touches the top row; a bubble that erupts through the surface
joins that component and is dropped. This is the same as removing the region
above the per-column bed surface (:func:`bed_surface_height`) and everything
connected to it, without having to decide a surface in columns where a bubble
is just breaking through. Components touching the side walls or the distributor
are kept (wall bubbles are bubbles).

Aspect ratio (chosen here): from axis-aligned second moments of the region,
``aspect_ratio = sqrt(var_z / var_x)`` (height/width; 1 for a disc, b/a for an
ellipse with semi-axes a along x and b along z). Each pixel is treated as a
uniform rectangle, so ``var = var(pixel centres) + h²/12``, exact for
rectangles. The bounding-box width and height are reported as well.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from scipy.interpolate import RegularGridInterpolator

__all__ = [
    "BubbleFrame",
    "refine_field",
    "void_mask",
    "detect_bubbles",
    "detect_bubbles_series",
    "bed_surface_height",
    "bubble_table",
    "BUBBLE_COLUMNS",
]

EIGHT_CONNECTED = np.ones((3, 3), dtype=bool)


@dataclass
class BubbleFrame:
    """The bubbles found in one ε field; one entry per bubble in every array.

    ``labels`` (optional) is the label raster on which the bubbles were found
    (0 = no bubble, j + 1 = bubble j), shape ``(nx * refine, nz * refine)``;
    the tracker uses it to see splits and coalescences by overlap.
    """

    area: np.ndarray  # A [m²]
    diameter: np.ndarray  # D_b = sqrt(4 A / pi) [m]
    x: np.ndarray  # centroid x [m]
    z: np.ndarray  # centroid z [m]
    width: np.ndarray  # bounding box extent along x [m]
    height: np.ndarray  # bounding box extent along z [m]
    aspect_ratio: np.ndarray  # sqrt(var_z / var_x), second moments [-]
    n_pixels: np.ndarray  # pixels on the detection raster
    frame: int = 0
    time: float = 0.0
    threshold: float = 0.8
    pixel_dx: float = 0.0  # detection raster spacing [m]
    pixel_dz: float = 0.0
    x0: float = 0.0  # centre of pixel (0, 0) [m]
    z0: float = 0.0
    labels: np.ndarray | None = field(default=None, repr=False)

    def __len__(self) -> int:
        return int(self.area.size)

    @property
    def size(self) -> np.ndarray:
        """What the tracker compares between frames: the area [m²]."""
        return self.area

    @property
    def spacing(self) -> tuple[float, float]:
        """The detection raster's pixel sizes (Δx, Δz) [m]."""
        return (self.pixel_dx, self.pixel_dz)

    def centres(self) -> np.ndarray:
        """Centroids (m, 2) [m], (x, z)."""
        return np.column_stack([self.x, self.z])

    def drop_labels(self) -> "BubbleFrame":
        self.labels = None
        return self


def _raster(x_c: np.ndarray, z_c: np.ndarray, refine: int):
    """Pixel centres of the raster refined by ``refine`` inside the same cells."""
    x_c = np.asarray(x_c, float)
    z_c = np.asarray(z_c, float)
    dx = float(x_c[1] - x_c[0]) if x_c.size > 1 else 1.0
    dz = float(z_c[1] - z_c[0]) if z_c.size > 1 else 1.0
    if refine == 1:
        return x_c, z_c, dx, dz
    fx = (np.arange(x_c.size * refine) + 0.5) / refine - 0.5
    fz = (np.arange(z_c.size * refine) + 0.5) / refine - 0.5
    return x_c[0] + fx * dx, z_c[0] + fz * dz, dx / refine, dz / refine


def refine_field(eps: np.ndarray, x_c: np.ndarray, z_c: np.ndarray, refine: int):
    """Bilinear interpolation of ``eps[i, k]`` onto a raster ``refine`` times finer.

    Each coarse cell is split into refine × refine pixels; values between cell
    centres are bilinear, values in the outer half cells take the edge value
    (constant extrapolation). Returns ``(eps_fine, x_fine, z_fine, dx_f, dz_f)``.
    """
    refine = int(refine)
    if refine < 1:
        raise ValueError("refine must be a positive integer")
    xf, zf, dxf, dzf = _raster(x_c, z_c, refine)
    eps = np.asarray(eps, float)
    if refine == 1:
        return eps, xf, zf, dxf, dzf
    x_c = np.asarray(x_c, float)
    z_c = np.asarray(z_c, float)
    if x_c.size < 2 or z_c.size < 2:
        fine = np.repeat(np.repeat(eps, refine, axis=0), refine, axis=1)
        return fine, xf, zf, dxf, dzf
    interp = RegularGridInterpolator((x_c, z_c), eps, method="linear")
    X, Z = np.meshgrid(np.clip(xf, x_c[0], x_c[-1]), np.clip(zf, z_c[0], z_c[-1]), indexing="ij")
    fine = interp(np.stack([X.ravel(), Z.ravel()], axis=1)).reshape(X.shape)
    return fine, xf, zf, dxf, dzf


def void_mask(eps: np.ndarray, threshold: float = 0.8) -> np.ndarray:
    """Cells counted as gas for bubble detection: ε ≥ threshold."""
    return np.asarray(eps) >= threshold


def bed_surface_height(eps: np.ndarray, z_c: np.ndarray, threshold: float = 0.8) -> np.ndarray:
    """Per-column bed surface: the lowest z above which ε ≥ threshold up to the top.

    Returned as the lower face of the lowest cell of that top run of gas cells
    (``z_c[k] - dz/2``), so a column filled with solids to row k_s gives
    ``z_c[k_s] + dz/2``. A column without gas at the top gives the domain top;
    a column that is gas all the way down gives the domain bottom.
    """
    eps = np.asarray(eps)
    z_c = np.asarray(z_c, float)
    dz = float(z_c[1] - z_c[0]) if z_c.size > 1 else 1.0
    gas = eps >= threshold  # (nx, nz)
    # length of the run of gas cells ending at the top row, per column
    rev = gas[:, ::-1]
    run = np.where(rev.all(axis=1), gas.shape[1], np.argmin(rev, axis=1))
    k_low = gas.shape[1] - run  # index of lowest cell in that run (nz = none)
    faces = np.append(z_c - dz / 2, z_c[-1] + dz / 2)
    return faces[k_low]


def detect_bubbles(
    eps: np.ndarray,
    x_c: np.ndarray,
    z_c: np.ndarray,
    threshold: float = 0.8,
    *,
    refine: int = 1,
    min_area: float = 0.0,
    drop_freeboard: bool = True,
    keep_labels: bool = True,
    frame: int = 0,
    time: float = 0.0,
) -> BubbleFrame:
    """Find bubbles in one field ``eps[i, k]`` (i along x, k along z).

    Cells (or refined pixels) with ε ≥ ``threshold`` are labelled with
    ``scipy.ndimage.label`` and 8-connectivity; components touching the top row
    (the freeboard, see module docs) are dropped if ``drop_freeboard``; then
    components with area < ``min_area`` [m²] are dropped. Per bubble:
    A = n_pixels·Δx·Δz, D_b = √(4A/π) (docs/physics.md §4), centroid = mean pixel
    centre, aspect ratio from second moments (height/width).
    """
    fine, xf, zf, pdx, pdz = refine_field(eps, x_c, z_c, refine)
    mask = void_mask(fine, threshold)
    lab, n = ndimage.label(mask, structure=EIGHT_CONNECTED)
    keep = np.ones(n + 1, dtype=bool)
    keep[0] = False
    if drop_freeboard and n:
        keep[np.unique(lab[:, -1])] = False
        keep[0] = False
    counts = np.bincount(lab.ravel(), minlength=n + 1).astype(float)
    pix_area = pdx * pdz
    keep &= counts * pix_area >= min_area
    old_ids = np.nonzero(keep)[0]
    remap = np.zeros(n + 1, dtype=np.int32)
    remap[old_ids] = np.arange(1, old_ids.size + 1, dtype=np.int32)
    labels = remap[lab]
    m = old_ids.size

    empty = np.zeros(0)
    if m == 0:
        return BubbleFrame(
            area=empty, diameter=empty.copy(), x=empty.copy(), z=empty.copy(),
            width=empty.copy(), height=empty.copy(), aspect_ratio=empty.copy(),
            n_pixels=np.zeros(0, dtype=int), frame=frame, time=float(time),
            threshold=threshold, pixel_dx=pdx, pixel_dz=pdz, x0=float(xf[0]),
            z0=float(zf[0]), labels=labels if keep_labels else None,
        )

    ii, kk = np.nonzero(labels)
    lb = labels[ii, kk] - 1
    npix = np.bincount(lb, minlength=m).astype(float)
    xs, zs = xf[ii], zf[kk]
    sx = np.bincount(lb, xs, m)
    sz = np.bincount(lb, zs, m)
    cx, cz = sx / npix, sz / npix
    var_x = np.bincount(lb, (xs - cx[lb]) ** 2, m) / npix + pdx**2 / 12.0
    var_z = np.bincount(lb, (zs - cz[lb]) ** 2, m) / npix + pdz**2 / 12.0
    objs = ndimage.find_objects(labels, max_label=m)
    width = np.array([(s[0].stop - s[0].start) * pdx for s in objs])
    height = np.array([(s[1].stop - s[1].start) * pdz for s in objs])
    area = npix * pix_area
    return BubbleFrame(
        area=area,
        diameter=np.sqrt(4.0 * area / np.pi),
        x=cx,
        z=cz,
        width=width,
        height=height,
        aspect_ratio=np.sqrt(var_z / var_x),
        n_pixels=npix.astype(int),
        frame=int(frame),
        time=float(time),
        threshold=float(threshold),
        pixel_dx=pdx,
        pixel_dz=pdz,
        x0=float(xf[0]),
        z0=float(zf[0]),
        labels=labels if keep_labels else None,
    )


def detect_bubbles_series(
    eps: np.ndarray,
    times: np.ndarray,
    x_c: np.ndarray,
    z_c: np.ndarray,
    threshold: float = 0.8,
    *,
    refine: int = 1,
    min_area: float = 0.0,
    keep_labels: bool = True,
):
    """:func:`detect_bubbles` on every frame of ``eps[t, i, k]``; a list of BubbleFrame."""
    return [
        detect_bubbles(
            eps[n], x_c, z_c, threshold, refine=refine, min_area=min_area,
            keep_labels=keep_labels, frame=n, time=float(times[n]),
        )
        for n in range(len(times))
    ]


BUBBLE_COLUMNS = (
    "frame", "time", "bubble", "x", "z", "area", "diameter",
    "width", "height", "aspect_ratio", "n_pixels",
)


def bubble_table(frames) -> np.ndarray:
    """One row per bubble per frame as a NumPy structured array (``BUBBLE_COLUMNS``)."""
    dtype = [(c, "i8" if c in ("frame", "bubble", "n_pixels") else "f8") for c in BUBBLE_COLUMNS]
    n = sum(len(f) for f in frames)
    out = np.zeros(n, dtype=dtype)
    j = 0
    for f in frames:
        m = len(f)
        sl = slice(j, j + m)
        out["frame"][sl] = f.frame
        out["time"][sl] = f.time
        out["bubble"][sl] = np.arange(m)
        for c in ("x", "z", "area", "diameter", "width", "height", "aspect_ratio", "n_pixels"):
            out[c][sl] = getattr(f, c)
        j += m
    return out
