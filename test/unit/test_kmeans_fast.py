"""The fast K-Means detector against straightforward references: the same results, to the bit.

The K-Means detector's speed-ups (issue 13: not slower than before its alternate bands and filters) restructure
three steps, each checked here against a plain implementation of what it replaced:

* ``kmeans1d.two_means`` against scikit-learn's ``KMeans`` itself (centroids and labels, bit for bit), from
  k-means++ and from given centres, on band-like point sets (two lines, one line, speckle, repeated columns) and
  on warm starts far from the points (scikit-learn's empty-cluster relocation);
* ``keep_runs`` (a 1-D opening) against the run-length version it replaced;
* ``KMeansDetector._points`` on several bands at once (the slope filter's windows labelled in one stacked image,
  blob sums run by run) against one band at a time, pixel by pixel, with ``np.nonzero`` and the diff-based run
  filter;

and the whole detector against itself with the references swapped in, frame after frame with its state.
"""
from __future__ import annotations

import dataclasses
import math
import warnings
from typing import List, Sequence, Tuple

import cv2
import numpy as np
import pytest
from sklearn.cluster import KMeans

import detector_frames as F
from lane_following.detectors import common, create, kmeans1d
from lane_following.detectors.kmeans import BandPoints, KMeansConfig, KMeansDetector, keep_runs

# -- references ---------------------------------------------------------------


def sklearn_two_means(xs: np.ndarray, init) -> Tuple[np.ndarray, np.ndarray]:
    km = KMeans(n_clusters=2, init="k-means++" if init is None else np.asarray(init, float).reshape(2, 1),
                n_init=1, algorithm="lloyd", random_state=0)
    with common.sklearn_single_thread(), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        km.fit(xs.reshape(-1, 1))
    return km.cluster_centers_[:, 0], km.labels_


def keep_runs_reference(band: np.ndarray, min_len: int, max_len: float) -> np.ndarray:
    """Run starts and ends from a diff along each row; the kept runs painted back with a cumulative sum."""
    r, w = band.shape
    padded = np.zeros((r, w + 2), np.int8)
    padded[:, 1:-1] = band
    d = np.diff(padded, axis=1)
    sr, sc = np.nonzero(d == 1)
    _, ec = np.nonzero(d == -1)
    lengths = ec - sc
    keep = (lengths >= min_len) & (lengths <= max_len)
    delta = np.zeros((r, w + 1), np.int32)
    np.add.at(delta, (sr[keep], sc[keep]), 1)
    np.add.at(delta, (sr[keep], ec[keep]), -1)
    return np.cumsum(delta, axis=1)[:, :w] > 0


def steep_reference(cfg: KMeansConfig, image: np.ndarray, r0: int, r1: int, band: np.ndarray) -> np.ndarray:
    """The slope filter of one band: its own window labelled alone, every blob's sums pixel by pixel."""
    h = image.shape[0]
    m = int(round(cfg.slope_window_frac * h))
    w0, w1 = max(0, r0 - m), min(h, r1 + m)
    window = (image[w0:w1] > 0).astype(np.uint8)
    n, labels = cv2.connectedComponents(window, connectivity=8)
    if n <= 1:
        return band
    yi, xi = np.nonzero(window)
    lab, xf, yf = labels[yi, xi], xi.astype(np.float64), yi.astype(np.float64)
    cnt = np.bincount(lab, minlength=n).astype(np.float64)
    cnt[0] = 1.0
    mx, my = np.bincount(lab, xf, n) / cnt, np.bincount(lab, yf, n) / cnt
    syy = np.bincount(lab, yf * yf, n) / cnt - my * my
    sxy = np.bincount(lab, xf * yf, n) / cnt - mx * my
    steep = (syy < 0.5) | (np.abs(sxy) * cfg.min_abs_slope <= syy)
    steep[0] = False
    return band & steep[labels[r0 - w0: r1 - w0]]


def points_reference(cfg: KMeansConfig, image: np.ndarray, r0: int, r1: int) -> BandPoints:
    """One band's points, the filters written out plainly."""
    w = image.shape[1]
    band = image[r0:r1] > 0
    if cfg.min_abs_slope > 0.0:
        band = steep_reference(cfg, image, r0, r1, band)
    white_per_row = np.count_nonzero(band, axis=1)
    rows_ok = white_per_row <= cfg.max_white_frac * w
    none = np.zeros(0)
    if not np.any(rows_ok):
        return BandPoints(none, none, band, bool(np.any(white_per_row)))
    kept = keep_runs_reference(band[rows_ok], cfg.min_run_px, cfg.max_run_frac * w)
    counts = np.count_nonzero(kept, axis=0)
    need = max(1, int(math.ceil(cfg.column_min_frac * kept.shape[0] - 1e-9)))
    cols = np.flatnonzero(counts >= need)
    if cfg.row_fit:
        ci, ri = np.nonzero(kept[:, cols].T)
        xs = cols[ci].astype(np.float64)
        ys = (np.flatnonzero(rows_ok)[ri] + r0).astype(np.float64)
    else:
        xs, ys = np.repeat(cols, counts[cols]).astype(np.float64), none
    if len(xs) > cfg.max_points:
        pick = np.linspace(0, len(xs) - 1, cfg.max_points).round().astype(np.int64)
        xs, ys = xs[pick], (ys[pick] if len(ys) else ys)
    return BandPoints(xs, ys, band, False)


# -- drawn masks --------------------------------------------------------------


def drawn_mask(rng: np.random.Generator, h: int = 264, w: int = 640) -> np.ndarray:
    """Lane-like lines (slanted, dashed, of several widths), flat strips across the road, blobs and speckle."""
    mask = np.zeros((h, w), np.uint8)
    for _ in range(int(rng.integers(0, 4))):
        x0, x1 = rng.uniform(-100, w + 100, 2)
        t = int(rng.integers(1, 25))
        if rng.random() < 0.5:
            for y in range(0, h, int(rng.integers(20, 60))):
                cv2.line(mask, (int(x0 + (x1 - x0) * y / h), y), (int(x0 + (x1 - x0) * (y + 15) / h), y + 15), 255, t)
        else:
            cv2.line(mask, (int(x0), 0), (int(x1), h - 1), 255, t)
    for _ in range(int(rng.integers(0, 3))):  # strips lying across the road, flatter than |dy/dx| 0.5
        y, x = int(rng.integers(0, h)), int(rng.integers(0, w))
        cv2.line(mask, (x, y), (x + int(rng.integers(30, 300)), y + int(rng.integers(-20, 20))), 255,
                 int(rng.integers(2, 12)))
    for _ in range(int(rng.integers(0, 3))):
        cv2.circle(mask, (int(rng.integers(0, w)), int(rng.integers(0, h))), int(rng.integers(3, 60)), 255, -1)
    mask[rng.random((h, w)) < rng.choice([0.0, 0.002, 0.02])] = 255
    if rng.random() < 0.1:
        mask[int(rng.integers(0, h)):][:int(rng.integers(1, 20))] = 255  # rows mostly white (glare)
    return mask


CONFIGS = {
    "defaults": KMeansConfig(),
    "reu": KMeansConfig(band_half_frac=0.0, min_lane_gap_frac=0.15625, min_run_px=1, max_run_frac=1.0,
                        max_white_frac=1.0, alt_bands=0, min_abs_slope=0.0, width_min_ratio=0.0,
                        width_max_ratio=10.0),
    "highway": KMeansConfig(band_half_frac=0.3, row_fit=True, column_min_frac=0.0, min_run_px=4,
                            lane_width_frac=0.38, horizon_row_frac=-0.14),
    "few_points": KMeansConfig(max_points=40, band_half_frac=0.03, slope_window_frac=0.2),
}


# -- two_means ----------------------------------------------------------------


def band_like_points(rng: np.random.Generator) -> np.ndarray:
    """Sorted integer x of a band's pixels: one or two lines (columns repeated by the band's rows), speckle."""
    kind = int(rng.integers(0, 4))
    if kind == 0:
        xs = rng.integers(0, 640, int(rng.integers(2, 300)))
    elif kind == 1:
        lines = rng.integers(0, 620, int(rng.integers(1, 4)))
        xs = np.concatenate([np.repeat(np.arange(a, a + rng.integers(1, 20)), rng.integers(1, 6)) for a in lines])
    elif kind == 2:
        xs = np.repeat(rng.integers(0, 640, 5), rng.integers(1, 60, 5))
    else:
        xs = np.concatenate([rng.integers(100, 130, 50), rng.integers(0, 640, int(rng.integers(0, 10)))])
    return np.sort(xs).astype(np.float64)


def test_two_means_equals_scikit_learn_bit_for_bit() -> None:
    rng = np.random.default_rng(0)
    compared = refused = 0
    for trial in range(1500):
        xs = band_like_points(rng)
        if len(xs) < 2 or xs.min() == xs.max():
            continue
        init = None
        if trial % 3 == 1:
            init = np.sort(rng.uniform(0, 640, 2))
        elif trial % 3 == 2:  # a warm start far from the points: scikit-learn relocates an empty cluster
            init = np.sort(rng.uniform(-2000, 2640, 2))
        fast = kmeans1d.two_means(xs, init, 0)
        if fast is None:
            refused += 1
            continue
        centres, labels = sklearn_two_means(xs, init)
        np.testing.assert_array_equal(fast[0], centres, err_msg="trial %d" % trial)
        np.testing.assert_array_equal(fast[1], labels, err_msg="trial %d" % trial)
        compared += 1
    # The refusals are points on the midpoint within rounding: rare, else the fast path would not pay.
    assert compared > 1300 and refused < 0.1 * compared


def test_two_means_refuses_what_it_cannot_promise() -> None:
    # Unsorted points: the sums' order would differ from the sorted runs it uses.
    assert kmeans1d.two_means(np.array([5.0, 1.0, 9.0, 2.0]), None, 0) is None
    # A point exactly between the two centres: scikit-learn's side for it depends on rounding in BLAS.
    assert kmeans1d.two_means(np.array([0.0, 0.0, 5.0, 10.0, 10.0]), np.array([0.0, 10.0]), 0) is None


def test_detector_falls_back_to_scikit_learn_on_a_tie() -> None:
    det = KMeansDetector()
    det._left, det._right = 0.0, 10.0
    xs = np.array([0.0, 0.0, 5.0, 10.0, 10.0])
    np.testing.assert_array_equal(det._centroids(xs, np.zeros(0), 0),
                                  np.sort(sklearn_two_means(xs, np.array([0.0, 10.0]))[0]))


# -- filters ------------------------------------------------------------------


def test_keep_runs_equals_the_run_length_version() -> None:
    rng = np.random.default_rng(1)
    for _ in range(2000):
        r, w = int(rng.integers(1, 8)), int(rng.integers(1, 120))
        band = rng.random((r, w)) < rng.choice([0.2, 0.5, 0.8, 0.97])
        min_len = int(rng.integers(1, 15))
        max_len = float(rng.choice([rng.uniform(0, 40), 1000.0, float(w), w - 0.5]))
        np.testing.assert_array_equal(keep_runs(band, min_len, max_len),
                                      keep_runs_reference(band, min_len, max_len))


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_points_of_many_bands_equal_one_band_at_a_time(name: str) -> None:
    cfg = CONFIGS[name]
    det = KMeansDetector(cfg)
    rng = np.random.default_rng(2)
    h = 264
    half = int(round(cfg.band_half_frac * h))
    for _ in range(60):
        image = drawn_mask(rng)
        rows = sorted(set(int(y) for y in rng.integers(0, h, int(rng.integers(1, 8)))) | {0, h - 1})
        bands = [(max(0, y - half), min(h, y + half + 1)) for y in rows]  # windows overlap, some at the edges
        for got, (r0, r1) in zip(det._points(image, bands), bands):
            want = points_reference(cfg, image, r0, r1)
            np.testing.assert_array_equal(got.xs, want.xs)
            np.testing.assert_array_equal(got.ys, want.ys)
            np.testing.assert_array_equal(got.white, want.white)
            assert got.saturated == want.saturated


# -- the whole detector -------------------------------------------------------


def reference_detector(cfg: KMeansConfig, monkeypatch: pytest.MonkeyPatch) -> KMeansDetector:
    """The detector with every band's points from :func:`points_reference` and scikit-learn's K-Means."""
    det = KMeansDetector(cfg)

    def points(image: np.ndarray, bands: Sequence[Tuple[int, int]]) -> List[BandPoints]:
        return [points_reference(cfg, image, r0, r1) for r0, r1 in bands]

    det._points = points  # type: ignore[method-assign]
    monkeypatch.setattr(kmeans1d, "two_means", lambda xs, init=None, seed=0: None)
    return det


def masks() -> List[np.ndarray]:
    rng = np.random.default_rng(3)
    scenes = [F.LaneScene(), F.LaneScene(lateral_m=0.8), F.LaneScene(curvature=0.08),
              F.LaneScene(left="none"), F.LaneScene(right="none"), F.LaneScene(heading_rad=0.2, left="dashed")]
    out = [F.lane_mask(s) for s in scenes] + [drawn_mask(rng) for _ in range(30)]
    return out + [np.zeros_like(out[0])] * 3 + out[::-1]


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_detector_equals_its_reference_frame_by_frame(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    frames = masks()
    fast = create("kmeans", CONFIGS[name])
    got = [fast.detect(m, debug=True) for m in frames]
    # Without the debug image a fit that cannot give two lines is skipped: the estimates must not change.
    plain = create("kmeans", CONFIGS[name])
    got_plain = [plain.detect(m).estimate for m in frames]
    with monkeypatch.context() as patch:
        ref = reference_detector(CONFIGS[name], patch)
        want = [ref.detect(m, debug=True) for m in frames]
    statuses = set()
    for i, (a, b, c) in enumerate(zip(got, want, got_plain)):
        ea, eb = a.estimate, b.estimate
        for e in (ea, c):
            assert e.status == eb.status and e.lines == eb.lines, "frame %d" % i
            np.testing.assert_array_equal([e.cx, e.cy], [eb.cx, eb.cy], err_msg="frame %d" % i)
        np.testing.assert_array_equal(a.debug, b.debug, err_msg="frame %d" % i)
        statuses.add(ea.status)
    assert len(statuses) >= 2  # the frames exercise more than one path


def test_reset_forgets_the_alternate_band_hint() -> None:
    det = create("kmeans")
    det.detect(F.lane_mask(F.LaneScene(right="none")))
    det.reset()
    assert det._alt_needed is False


def test_configs_here_are_valid() -> None:
    for cfg in CONFIGS.values():
        assert dataclasses.asdict(cfg)
