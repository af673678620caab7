"""scikit-learn's K-Means with two clusters on one-dimensional data, without its fixed cost per call.

The K-Means detector (paper section VI-3) clusters the x coordinates of one band's white pixels, 10-256 values,
up to seven times a frame (the search band and the alternate bands). ``sklearn.cluster.KMeans.fit`` takes
0.5-1.2 ms on them, nearly all of it fixed cost (input and parameter checks, a new ``RandomState`` per call,
thread-pool control) where the arithmetic takes microseconds. :func:`two_means` runs the same algorithm, Lloyd's
from scikit-learn's k-means++ seeding or from given centres, with scikit-learn 1.9's arithmetic written out in
numpy, step by step in the same order (``KMeans.fit``, ``_kmeans_plusplus``, ``_kmeans_single_lloyd`` and
``lloyd_iter_chunked_dense`` on one thread), so it returns the same centroids and labels, to the bit.

One step cannot be repeated to the bit: scikit-learn assigns each point to a centre by ``c**2 - 2 x c`` computed
in BLAS (``dgemm``, which may fuse the multiply and the add); a point equidistant from the two centres within a
few units in the last place goes to one or the other by rounding. So does the tolerance test of the centre shift
at equality. :func:`two_means` then returns None (none in 400 frames of the bench sets), and the caller runs
scikit-learn itself (``test/unit/test_kmeans_fast.py`` checks both against ``KMeans``, bit for bit).
"""
from __future__ import annotations

import bisect
import math
from typing import Dict, Optional, Tuple

import numpy as np

MAX_ITER = 300  # KMeans(max_iter) default
TOL = 1e-4  # KMeans(tol) default: of the data's variance
# Margin of the assignment and tolerance tests, in units of the float64 epsilon: a few units of rounding in the
# distances (BLAS may or may not fuse the multiply-add) cannot turn a decision taken outside it.
_MARGIN_EPS = 16.0
_EPS = float(np.finfo(np.float64).eps)

_DRAWS: Dict[int, Tuple[float, np.ndarray]] = {}
_FIRST: Dict[Tuple[int, int], int] = {}


def _draws(seed: int) -> Tuple[float, np.ndarray]:
    """The random numbers k-means++ takes from ``RandomState(seed)`` for two clusters: the one ``choice`` draws
    for the first centre, then the two local trials' ``uniform`` draws for the second (``KMeans.fit`` makes a new
    ``RandomState`` from the int seed on every call, so these are the same every call)."""
    if seed not in _DRAWS:
        rs = np.random.RandomState(seed)
        first = float(rs.random_sample())
        _DRAWS[seed] = (first, rs.uniform(size=2))
    return _DRAWS[seed]


def _first_centre(n: int, seed: int) -> int:
    """Index of k-means++'s first centre among ``n`` points of unit weight: ``RandomState.choice(n, p=w / w.sum())``
    (the inverse of the weights' normalised cumulative sum at the first draw), which depends on ``n`` only."""
    if (n, seed) not in _FIRST:
        weight = np.ones(n, np.float64)
        cdf = (weight / weight.sum()).cumsum()
        cdf /= cdf[-1]
        _FIRST[(n, seed)] = int(cdf.searchsorted(_draws(seed)[0], side="right"))
    return _FIRST[(n, seed)]


def _kmeans_plusplus(x: np.ndarray, seed: int) -> Tuple[float, float]:
    """scikit-learn's ``_kmeans_plusplus`` for two clusters and unit weights: the two centres, taken from ``x``.

    Each point's distance is ``-2 x c + c**2 + x**2`` as ``_euclidean_distances`` sums it; the products of one
    coordinate by one coordinate (a matrix product over one feature in scikit-learn) are written elementwise,
    the sums over the points are the same matrix products as scikit-learn's (the same BLAS calls, the same order).

    Args:
        x: ``(N,) float64`` points, centred on their mean (as ``KMeans.fit`` passes them).
        seed: the ``random_state`` int.
    """
    n = len(x)
    weight = np.ones(n, np.float64)
    x_sq = x * x
    c0 = float(x[_first_centre(n, seed)])
    closest = (-2 * (c0 * x) + c0 * c0 + x_sq).reshape(1, n)
    np.maximum(closest, 0, out=closest)
    pot = closest @ weight
    ids = np.searchsorted(np.cumsum(closest), _draws(seed)[1] * pot)  # cumsum of weight * closest
    np.minimum(ids, n - 1, out=ids)  # np.clip(ids, None, n - 1): a candidate past the end by rounding
    cand = x[ids]
    dist = -2 * np.multiply.outer(cand, x)
    dist += (cand * cand)[:, np.newaxis]
    dist += x_sq[np.newaxis, :]
    np.maximum(dist, 0, out=dist)
    np.minimum(closest, dist, out=dist)
    return c0, float(cand[int(np.argmin(dist @ weight.reshape(-1, 1)))])


class _Sorted:
    """Lloyd's steps on ascending points, centred on their mean: a cluster of 1-D points is a run of them.

    Two centres split sorted points into a prefix, nearer the lower centre, and the rest; each cluster's sum in
    sample order is then a prefix sum (one ``cumsum``) or a suffix's sum (one ``cumsum`` per split, kept).
    """

    def __init__(self, x: np.ndarray) -> None:
        self.x = x  # (N, 1) centred, ascending
        self.values = x[:, 0].tolist()
        self.n = len(self.values)
        self.prefix = np.cumsum(x[:, 0])  # add.accumulate: in order, as the Cython loop (sum() adds pairwise)
        self.suffix: Dict[int, float] = {}
        # |-2 x| at most, for the rounding margin of the distances
        self.m2x_max = 2.0 * max(abs(self.values[0]), abs(self.values[-1]))

    def nearer_one(self, v: float, c0: float, c1: float) -> Optional[bool]:
        """Whether the point ``v`` goes to centre 1 (centre 0 on a tie, as scikit-learn), by scikit-learn's
        distances (squared norm of the centre + (-2 x) c, the product rounded first: dgemm with k = 1); None when
        they are too close for rounding to be ruled out."""
        diff = (c1 * c1 + (-2.0 * v) * c1) - (c0 * c0 + (-2.0 * v) * c0)
        if abs(diff) <= _MARGIN_EPS * _EPS * (c0 * c0 + c1 * c1 + self.m2x_max * (abs(c0) + abs(c1))):
            return None
        return diff < 0.0

    def split(self, c0: float, c1: float) -> Optional[Tuple[int, int]]:
        """``(k, lo)``: the first ``k`` points go to centre ``lo`` (the lower one), the rest to the other; None when a
        point lies on the midpoint within rounding (scikit-learn's choice there cannot be promised)."""
        if c0 == c1:
            return None
        lo = 0 if c0 < c1 else 1
        k = bisect.bisect_left(self.values, 0.5 * (c0 + c1))
        # The exact distances order the points by their side of the midpoint: checking the two points at the split
        # (beyond the rounding margin, which the farther points exceed too) checks them all.
        if k > 0 and self.nearer_one(self.values[k - 1], c0, c1) is not (lo == 1):
            return None
        if k < self.n and self.nearer_one(self.values[k], c0, c1) is not (lo == 0):
            return None
        return k, lo

    def labels(self, k: int, lo: int) -> np.ndarray:
        out = np.full(self.n, 1 - lo, np.int32)
        out[:k] = lo
        return out

    def update(self, k: int, lo: int, c0: float, c1: float) -> Optional[Tuple[float, float]]:
        """The new centres (``lloyd_iter_chunked_dense`` on one thread, then ``_average_centers``): each cluster's
        sum in sample order times the inverse of its count.

        An empty cluster gets the point farthest from its centre, taken out of that point's cluster
        (``_relocate_empty_clusters_dense``; labels are not changed). None: every point on its centre.
        """
        n = self.n
        if k not in self.suffix and k < n:
            self.suffix[k] = float(np.cumsum(self.x[k:, 0])[-1])
        sums = [0.0, 0.0]
        counts = [0, 0]
        if k > 0:
            sums[lo], counts[lo] = float(self.prefix[k - 1]), k
        if k < n:
            sums[1 - lo], counts[1 - lo] = self.suffix[k], n - k
        if 0 in counts:
            empty = counts.index(0)
            centers = np.array([[c0], [c1]])
            distances = ((self.x - centers[self.labels(k, lo)]) ** 2).sum(axis=1)
            if np.max(distances) == 0:
                return None
            far = float(self.x[int(np.argpartition(distances, -1)[-1]), 0])
            sums[1 - empty] -= far
            sums[empty] = far
            counts[empty] = 1
            counts[1 - empty] -= 1
        return sums[0] * (1.0 / counts[0]), sums[1] * (1.0 / counts[1])


def _labelling(cut: Tuple[int, int], n: int) -> Tuple[int, int]:
    """A split ``(k, lo)`` as a key equal for equal labels (a split with every point on one side has two names)."""
    k, lo = cut
    if k == 0:
        return n, 1 - lo
    return cut


def two_means(xs: np.ndarray, init: Optional[np.ndarray] = None, seed: int = 0
              ) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    """``KMeans(n_clusters=2, init=init or "k-means++", n_init=1, algorithm="lloyd", random_state=seed).fit``.

    Args:
        xs: ``(N,) float64`` values in ascending order (the detector's band points are), N >= 2, at least two
            distinct.
        init: ``(2,)`` initial centres, or None for k-means++.
        seed: the ``random_state`` int (k-means++ only).

    Returns:
        ``cluster_centers_`` as ``(2,) float64`` (in scikit-learn's cluster order, not sorted) and ``labels_``
        ``(N,) int32``; None where scikit-learn's result may differ by rounding (see the module docstring) or
        ``xs`` is not ascending: run scikit-learn.
    """
    x = np.array(xs, np.float64).reshape(-1, 1)
    n = len(x)
    if n < 2 or np.any(x[1:, 0] < x[:-1, 0]):
        return None
    x_mean = np.add.reduce(x, axis=0) / n  # x.mean(axis=0) without its wrapper
    x -= x_mean
    # _tolerance: np.var(X) is the mean of the squares of X - X.mean(), which is x here.
    tol = float((x[:, 0] * x[:, 0]).sum()) / n * TOL
    if init is None:
        c0, c1 = _kmeans_plusplus(x[:, 0], seed)
    else:
        c0, c1 = (float(c) for c in np.asarray(init, np.float64).reshape(2) - x_mean)
    pts = _Sorted(x)
    old = None  # type: Optional[Tuple[int, int]]
    strict = False
    for _ in range(MAX_ITER):
        cut = pts.split(c0, c1)
        if cut is None:
            return None
        new = pts.update(cut[0], cut[1], c0, c1)
        if new is None:
            return None
        # center_shift (the square root of the squared difference), then its squares summed
        s0, s1 = math.sqrt((new[0] - c0) * (new[0] - c0)), math.sqrt((new[1] - c1) * (new[1] - c1))
        c0, c1 = new
        if _labelling(cut, n) == old:
            strict = True
            break
        shift = s0 * s0 + s1 * s1
        # tol is summed in another order than scikit-learn's: a margin far above its rounding.
        if abs(shift - tol) <= 1e-9 * tol:
            return None
        if shift <= tol:
            break
        old = _labelling(cut, n)
    if not strict:
        # scikit-learn reassigns the points to the final centres.
        cut = pts.split(c0, c1)
        if cut is None:
            return None
    return np.array([c0, c1]) + x_mean, pts.labels(cut[0], cut[1])
