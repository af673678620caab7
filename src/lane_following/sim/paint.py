"""Procedural drawing of top-down ground textures (asphalt, wear, road paint).

Used by :func:`lane_following.sim.course.lot_h_replica` to draw a replica of the paper's Lot H course
(section III-A: "potholes, sharp curves, faded and narrow lane markings, cracks, and extraneous lines") and by
:mod:`lane_following.sim.conditions` for effects baked into a ground texture.  Everything is drawn with cv2
(anti-aliased, sub-pixel ``shift``) into ``(H, W, 3) uint8`` BGR images in the map image frame; geometry is
handed over in map pixels ``(u, v)`` (float, ``u`` right, ``v`` down).

All randomness comes from a caller-supplied ``numpy.random.Generator`` so a seed reproduces a texture.
"""
from __future__ import annotations

from typing import Sequence, Tuple

import cv2
import numpy as np

SHIFT = 3  # fractional bits of cv2 drawing coordinates (1/8 px)
_SCALE = float(1 << SHIFT)

Colour = Tuple[float, float, float]


def value_noise(shape: Tuple[int, int], cell_px: float, rng: np.random.Generator) -> np.ndarray:
    """Smooth random field: uniform noise on a coarse grid, bicubically upsampled.

    Args:
        shape: ``(H, W)`` of the output.
        cell_px: grid spacing (px), the feature size of the noise.
        rng: random generator.

    Returns:
        ``(H, W) float32`` roughly zero-mean, unit-range values (about ``[-1, 1]``).
    """
    h, w = int(shape[0]), int(shape[1])
    gh = max(2, int(np.ceil(h / max(cell_px, 1.0))) + 2)
    gw = max(2, int(np.ceil(w / max(cell_px, 1.0))) + 2)
    grid = rng.uniform(-1.0, 1.0, size=(gh, gw)).astype(np.float32)
    return cv2.resize(grid, (w, h), interpolation=cv2.INTER_CUBIC)


def fractal_noise(shape: Tuple[int, int], cell_px: float, octaves: int, rng: np.random.Generator,
                  persistence: float = 0.5) -> np.ndarray:
    """Sum of :func:`value_noise` octaves (cell size halving, amplitude ``persistence**k``), ``(H, W) float32``.

    The octaves are summed at a reduced resolution where the finest cell still spans 6 px, then upsampled
    once: a smooth field loses nothing and a map-sized field costs one full-resolution pass, not one per octave.
    """
    h, w = int(shape[0]), int(shape[1])
    finest = cell_px / (2 ** max(int(octaves) - 1, 0))
    f = min(1.0, 6.0 / max(finest, 1e-6))
    sh, sw = max(2, int(round(h * f))), max(2, int(round(w * f)))
    out = np.zeros((sh, sw), np.float32)
    amp, total = 1.0, 0.0
    for k in range(int(octaves)):
        out += np.float32(amp) * value_noise((sh, sw), f * cell_px / (2 ** k), rng)
        total += amp
        amp *= persistence
    out /= np.float32(max(total, 1e-6))
    if (sh, sw) != (h, w):
        out = cv2.resize(out, (w, h), interpolation=cv2.INTER_CUBIC)
    return out


def to_cv_points(pts_px: np.ndarray) -> np.ndarray:
    """Float pixel coordinates ``(N, 2)`` -> ``(N, 1, 2) int32`` fixed-point points for cv2 (``SHIFT`` bits)."""
    return np.round(np.asarray(pts_px, dtype=np.float64) * _SCALE).astype(np.int32).reshape(-1, 1, 2)


def draw_polyline(mask: np.ndarray, pts_px: np.ndarray, width_px: float, value: int = 255,
                  closed: bool = False) -> None:
    """Draw an anti-aliased polyline of a given width into a mono mask (in place).

    Args:
        mask: ``(H, W) uint8`` layer.
        pts_px: ``(N, 2)`` float map pixels.
        width_px: stroke width (px); below 1 px the stroke is drawn 1 px wide with a reduced value so its
            integrated intensity stays proportional to the width.
        value: stroke intensity 0-255.
        closed: close the polyline.
    """
    if len(pts_px) < 2:
        return
    thickness = int(round(width_px))
    if thickness < 1:
        value = int(round(value * max(width_px, 0.0)))
        thickness = 1
    cv2.polylines(mask, [to_cv_points(pts_px)], closed, int(value), thickness, cv2.LINE_AA, SHIFT)


def _check_contiguous(img: np.ndarray) -> None:
    # Blending writes through a flat view: on a non-contiguous array reshape() would copy and drop the writes.
    if not img.flags.c_contiguous:
        raise ValueError("image must be C-contiguous for in-place blending (use a copy of the view)")


def blend_colour(img: np.ndarray, alpha: np.ndarray, colour: Colour) -> None:
    """Composite a flat colour over ``img`` through an alpha layer (in place).

    Only the pixels with non-zero coverage are touched (paint covers a few per cent of a map).

    Args:
        img: ``(H, W, 3) uint8`` BGR, C-contiguous.
        alpha: ``(H, W)`` uint8 (0-255) or float32 (0-1) coverage.
        colour: BGR colour (0-255 floats).
    """
    _check_contiguous(img)
    flat_a = alpha.reshape(-1)
    idx = np.flatnonzero(flat_a)
    if len(idx) == 0:
        return
    a = flat_a[idx].astype(np.float32)
    if alpha.dtype == np.uint8:
        a *= np.float32(1.0 / 255.0)
    flat = img.reshape(-1, 3)
    sub = flat[idx].astype(np.float32)
    sub += a[:, None] * (np.asarray(colour, np.float32)[None, :] - sub)
    flat[idx] = np.clip(sub + 0.5, 0, 255).astype(np.uint8)


def darken(lum: np.ndarray, layer: np.ndarray, strength: float) -> None:
    """Multiply a luminance field by ``1 - strength * layer / 255`` (in place).

    Args:
        lum: ``(H, W) float32`` grey level.
        layer: ``(H, W) uint8`` coverage of a dark feature (crack, sealant, seam, tyre mark).
        strength: fraction of the brightness the feature removes at full coverage (0-1).
    """
    lum *= 1.0 - np.float32(strength / 255.0) * layer.astype(np.float32)


def asphalt_luminance(shape: Tuple[int, int], ppm: float, rng: np.random.Generator, mean: float = 120.0) -> np.ndarray:
    """Worn asphalt grey level: metre-scale mottling, decimetre blotches and per-pixel aggregate grain.

    Args:
        shape: ``(H, W)`` map size (px).
        ppm: map scale (px/m).
        rng: random generator.
        mean: mean grey level (0-255).

    Returns:
        ``(H, W) float32`` grey level (not clipped).
    """
    h, w = shape
    lum = np.float32(14.0) * fractal_noise((h, w), 6.0 * ppm, 3, rng)
    lum += np.float32(6.0) * value_noise((h, w), 0.4 * ppm, rng)
    lum += rng.standard_normal((h, w), dtype=np.float32) * np.float32(7.0)
    lum += np.float32(mean)
    return lum


def colourize(lum: np.ndarray, ppm: float, rng: np.random.Generator,
              tint: Colour = (-3.0, 0.0, 3.0)) -> np.ndarray:
    """Grey level ``(H, W) float32`` -> ``(H, W, 3) uint8`` BGR with a slowly varying warm/cool tint
    (aged asphalt is not neutral grey)."""
    h, w = lum.shape
    var = np.float32(1.0) + value_noise((h, w), 3.0 * ppm, rng)
    chans = []
    for c in range(3):
        ch = lum + np.float32(tint[c]) * var if tint[c] else lum
        chans.append(np.clip(ch, 0, 255).astype(np.uint8))
    return cv2.merge(chans)


def random_walk(start: np.ndarray, n: int, step_px: float, heading: float, wiggle: float,
                rng: np.random.Generator) -> np.ndarray:
    """A crack-like random walk: ``n`` steps of ``step_px`` with heading noise ``wiggle`` (rad); ``(n+1, 2)``."""
    turns = np.cumsum(rng.normal(0.0, wiggle, size=n)) + heading
    steps = np.column_stack([np.cos(turns), np.sin(turns)]) * step_px * rng.uniform(0.6, 1.4, size=(n, 1))
    return np.vstack([start[None, :], start[None, :] + np.cumsum(steps, axis=0)])


def draw_cracks(layer: np.ndarray, ppm: float, count: int, rng: np.random.Generator) -> None:
    """Thin cracks (random walks, some branching into alligator clusters) into a ``(H, W) uint8`` layer."""
    h, w = layer.shape[:2]
    for _ in range(int(count)):
        start = np.array([rng.uniform(0, w), rng.uniform(0, h)])
        n = int(rng.integers(6, 30))
        main = random_walk(start, n, 0.15 * ppm, rng.uniform(0, 2 * np.pi), 0.5, rng)
        draw_polyline(layer, main, rng.uniform(0.012, 0.03) * ppm, int(rng.integers(110, 230)))
        for _b in range(int(rng.integers(0, 5))):
            j = int(rng.integers(0, len(main)))
            br = random_walk(main[j], int(rng.integers(2, 10)), 0.1 * ppm, rng.uniform(0, 2 * np.pi), 0.7, rng)
            draw_polyline(layer, br, 0.012 * ppm, int(rng.integers(80, 180)))


def draw_alligator(layer: np.ndarray, ppm: float, count: int, rng: np.random.Generator) -> None:
    """Alligator (fatigue) cracking: patches of a polygonal crack network, the cell edges of a Voronoi
    diagram of random points with 0.15-0.35 m cells, drawn with jitter into a ``(H, W) uint8`` layer."""
    h, w = layer.shape[:2]
    for _ in range(int(count)):
        c = np.array([rng.uniform(0, w), rng.uniform(0, h)])
        radius = rng.uniform(0.8, 2.5) * ppm
        cell = rng.uniform(0.15, 0.35) * ppm
        n = max(4, int((radius / cell) ** 2 * 3.0))
        r = radius * np.sqrt(rng.uniform(0, 1, n))
        t = rng.uniform(0, 2 * np.pi, n)
        pts = c + np.column_stack([r * np.cos(t), r * np.sin(t)])
        x0, y0 = c - 1.5 * radius
        size = int(3 * radius) + 2
        sub = cv2.Subdiv2D((int(x0), int(y0), size, size))
        inside = (pts[:, 0] > x0 + 1) & (pts[:, 0] < x0 + size - 1) & (pts[:, 1] > y0 + 1) & (pts[:, 1] < y0 + size - 1)
        sub.insert([(float(p[0]), float(p[1])) for p in pts[inside]])
        facets, _ = sub.getVoronoiFacetList([])
        value = int(rng.integers(90, 170))
        for f in facets:
            f = np.asarray(f, np.float64)
            if len(f) < 3 or np.any(np.hypot(*(f - c).T) > radius):
                continue  # keep whole cells inside the patch: its edge frays out
            f = f + rng.normal(0, 0.08 * cell, size=f.shape)
            draw_polyline(layer, f, 0.02 * ppm, value, closed=True)


def draw_patches(tone: np.ndarray, seams: np.ndarray, ppm: float, count: int, rng: np.random.Generator,
                 angles_rad: Sequence[float] = (np.pi / 4, -np.pi / 4)) -> None:
    """Repaired asphalt patches: rotated rectangles of another tone (grey-level offsets set in ``tone``
    ``(H, W) float32``) outlined by sealed seams (drawn into ``seams`` ``(H, W) uint8``)."""
    h, w = tone.shape[:2]
    for _ in range(int(count)):
        c = (float(rng.uniform(0, w)), float(rng.uniform(0, h)))
        size = (float(rng.uniform(2.0, 9.0) * ppm), float(rng.uniform(1.5, 6.0) * ppm))
        ang = float(np.degrees(angles_rad[int(rng.integers(len(angles_rad)))] + rng.normal(0, 0.03)))
        poly = to_cv_points(cv2.boxPoints((c, size, ang)))
        # A later patch overwrites an earlier one (set, not add), as repaving does.
        delta = float(rng.choice([-1.0, 1.0]) * rng.uniform(6.0, 18.0))
        cv2.fillPoly(tone, [poly], delta, cv2.LINE_8, SHIFT)
        cv2.polylines(seams, [poly], True, int(rng.integers(150, 230)),
                      max(1, int(round(rng.uniform(0.04, 0.1) * ppm))), cv2.LINE_AA, SHIFT)


def draw_sealant_lines(layer: np.ndarray, ppm: float, count: int, rng: np.random.Generator,
                       angles_rad: Sequence[float] = (np.pi / 4, -np.pi / 4)) -> None:
    """Long black crack-sealant bands in parallel families (the dark diagonal lines of Lot H) into a layer."""
    h, w = layer.shape[:2]
    for _ in range(int(count)):
        ang = angles_rad[int(rng.integers(len(angles_rad)))] + rng.normal(0, 0.02)
        d = np.array([np.cos(ang), np.sin(ang)])
        nrm = np.array([-d[1], d[0]])
        c = np.array([rng.uniform(0, w), rng.uniform(0, h)])
        length = rng.uniform(4.0, 18.0) * ppm
        for k in range(int(rng.integers(1, 6))):
            o = c + nrm * k * rng.uniform(0.8, 1.6) * ppm + d * rng.normal(0, 1.0) * ppm
            n_pts = 12
            t = np.linspace(-0.5, 0.5, n_pts)[:, None] * length
            jitter = rng.normal(0, 0.02 * ppm, size=(n_pts, 1))
            pts = o[None, :] + t * d[None, :] + jitter * nrm[None, :]
            draw_polyline(layer, pts, rng.uniform(0.05, 0.12) * ppm, int(rng.integers(150, 240)))


def draw_tyre_marks(layer: np.ndarray, curves_px: Sequence[np.ndarray], ppm: float, rng: np.random.Generator) -> None:
    """Smudged marks along random stretches of the given curves (``(N, 2)`` float map px) into a layer."""
    for pts in curves_px:
        n = len(pts)
        if n < 4:
            continue
        a = int(rng.integers(0, n))
        span = int(rng.integers(n // 8, max(n // 8 + 1, n // 2)))
        idx = (a + np.arange(span)) % n
        draw_polyline(layer, pts[idx], rng.uniform(0.15, 0.3) * ppm, int(rng.integers(60, 160)))


def grass(shape: Tuple[int, int], ppm: float, rng: np.random.Generator) -> np.ndarray:
    """A grass texture ``(H, W, 3) uint8`` BGR."""
    h, w = shape
    n = np.float32(0.6) * fractal_noise((h, w), 2.0 * ppm, 3, rng)
    n += np.float32(0.25) * rng.standard_normal((h, w), dtype=np.float32)
    n *= np.float32(0.35)
    n += np.float32(1.0)
    base = (55.0, 120.0, 95.0)
    return cv2.merge([np.clip(np.float32(b) * n, 0, 255).astype(np.uint8) for b in base])


def blend_image(img: np.ndarray, alpha: np.ndarray, other: np.ndarray) -> None:
    """``img = img * (1 - a) + other * a`` where ``alpha`` ``(H, W) uint8`` is non-zero (in place)."""
    _check_contiguous(img)
    flat_a = alpha.reshape(-1)
    idx = np.flatnonzero(flat_a)
    if len(idx) == 0:
        return
    a = flat_a[idx].astype(np.float32)[:, None] * np.float32(1.0 / 255.0)
    flat = img.reshape(-1, 3)
    sub = flat[idx].astype(np.float32)
    sub += a * (other.reshape(-1, 3)[idx].astype(np.float32) - sub)
    flat[idx] = np.clip(sub + 0.5, 0, 255).astype(np.uint8)


def dash_intervals(length_m: float, dash_m: float, gap_lo_m: float, gap_hi_m: float,
                   rng: np.random.Generator, phase_m: float = 0.0) -> np.ndarray:
    """Arc-length intervals ``(K, 2)`` of the dashes of a dashed line along a closed curve of ``length_m``.

    Gaps are drawn uniformly from ``[gap_lo_m, gap_hi_m]``; the last gap is kept at least ``gap_lo_m`` so
    the pattern closes without a merged dash.
    """
    if dash_m <= 0 or gap_lo_m <= 0 or gap_hi_m < gap_lo_m:
        raise ValueError("dash_intervals: need dash > 0 and 0 < gap_lo <= gap_hi")
    out = []
    s = float(phase_m)
    end = float(phase_m) + float(length_m) - gap_lo_m
    while s + dash_m <= end:
        out.append((s, s + dash_m))
        s += dash_m + float(rng.uniform(gap_lo_m, gap_hi_m))
    return np.array(out, dtype=np.float64).reshape(-1, 2)


def sub_curve(points: np.ndarray, cum_s: np.ndarray, length: float, s0: float, s1: float,
              step: float) -> np.ndarray:
    """Points of a closed polyline between arc lengths ``s0`` and ``s1`` (may wrap), sampled every ``step``.

    Args:
        points: ``(N, 2)`` closed polyline (closing edge implied).
        cum_s: ``(N + 1,)`` cumulative arc length of the ring ``points + points[0]``.
        length: total length (``cum_s[-1]``).
        s0, s1: interval (same units as ``cum_s``), ``s1 > s0``.
        step: sampling step.

    Returns:
        ``(M, 2)`` float64 points.
    """
    ring = np.vstack([points, points[:1]])
    n = max(2, int(np.ceil((s1 - s0) / step)) + 1)
    s = np.mod(np.linspace(s0, s1, n), length)
    return np.column_stack([np.interp(s, cum_s, ring[:, 0]), np.interp(s, cum_s, ring[:, 1])])


def paint_wear(alpha: np.ndarray, ppm: float, rng: np.random.Generator, strength: float = 0.25) -> np.ndarray:
    """Worn road paint: modulate a paint coverage layer with patchy fading and small chipped holes.

    Args:
        alpha: ``(H, W) uint8`` paint coverage.
        ppm: map scale (px/m).
        rng: random generator.
        strength: how much of the paint may wear off (0 = pristine, 1 = fully worn in places).

    Returns:
        ``(H, W) float32`` coverage in ``[0, 1]``.
    """
    h, w = alpha.shape
    fade = np.float32(1.0 - 0.5 * strength) - np.float32(0.5 * strength) * fractal_noise((h, w), 1.5 * ppm, 2, rng)
    chips = value_noise((h, w), 0.05 * ppm + 1.0, rng)
    fade[chips > 0.75] *= np.float32(0.55)
    out = alpha.astype(np.float32)
    out *= fade
    out *= np.float32(1.0 / 255.0)
    return out
