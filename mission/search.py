"""Search patterns: the paper's random-waypoint patrol, independent lanes and a rake sweep.

``random`` (the paper's "UAVs move randomly"): each searcher flies to a waypoint drawn uniformly
in the search box and draws the next one when within ``arrive_m``.

``coverage`` (default): the free searchers fly a line abreast (a rake) ``rake_spacing`` apart
across the lanes of the sweep path below. A target that senses pursuers flees the sum of their
directions, so one between two neighbours of the rake is pushed to their mid-line and passes
within half the spacing of both: with the spacing under twice the detection radius the rake
detects everything between its ends, whereas one searcher alone spooks a target out of its
3 m tube (its effective half-width is about 1.9 m with the default target behaviour). The lane
spacing is the rake's width plus that effective half-width on each side; the layers are twice
the vertical effective half-width apart. When the set of free searchers changes, the path is
rebuilt for the new width and the rake restarts at the path point nearest to its centroid. The
rake advances only while every one of its searchers is within ``catch_m`` of its point.

``lanes``: one closed sweep path through the search box, shared by all searchers.
The box is cut into horizontal altitude layers ``lane_spacing_m`` apart; each layer is swept by
lanes along X (East), ``lane_spacing_m`` apart in Y, boustrophedon, and consecutive layers run
in opposite Y order so that layer changes are short. With the lane spacing at twice the
detection radius, the detection tubes cover pi/4 of the box's cross-section per sweep. The
searchers start equally spaced along the cycle (assigned to the offsets with the smallest total
distance) and all advance in the same sense, so each sweeps 1/n of the cycle per lap and the
sweep has no gaps. A searcher advances along the path only while it is within ``catch_m`` of its
path point (it first flies there); one taken off the search leaves its share unswept.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from mission.fleet import FloatArray, check_shape


def coverage_path(
    box_min_enu_m: FloatArray,
    box_max_enu_m: FloatArray,
    lane_spacing_m: float,
    layer_spacing_m: float | None = None,
) -> FloatArray:
    """Waypoints of the closed sweep cycle, shape (w, 3); the last equals the first.

    Parameters
    ----------
    box_min_enu_m, box_max_enu_m : ndarray, shape (3,)
        Search box corners (ENU) [m].
    lane_spacing_m : float
        Distance between lanes (in Y) [m]; lanes and layers are evenly spread, at most this far
        apart, the outermost half a spacing inside the box.
    layer_spacing_m : float, optional
        Distance between altitude layers [m] (default ``lane_spacing_m``).
    """
    lo = check_shape("box_min_enu_m", box_min_enu_m, (3,))
    hi = check_shape("box_max_enu_m", box_max_enu_m, (3,))

    def levels(a: float, b: float, s: float) -> FloatArray:
        count = max(1, int(np.ceil((b - a) / s)))
        return np.asarray(a + (np.arange(count) + 0.5) * (b - a) / count, dtype=np.float64)

    ys = levels(lo[1], hi[1], float(lane_spacing_m))
    zs = levels(lo[2], hi[2], float(layer_spacing_m or lane_spacing_m))
    pts: list[FloatArray] = []
    flip_x = False
    for layer, z in enumerate(zs):
        order = ys if layer % 2 == 0 else ys[::-1]
        for y in order:
            xa, xb = (hi[0], lo[0]) if flip_x else (lo[0], hi[0])
            pts.append(np.array([xa, y, z]))
            pts.append(np.array([xb, y, z]))
            flip_x = not flip_x
    pts.append(pts[0])
    return np.asarray(np.stack(pts), dtype=np.float64)


def path_arclength(waypoints_enu: FloatArray) -> FloatArray:
    """Cumulative arc length at each waypoint, shape (w,) [m], starting at 0."""
    wp = check_shape("waypoints_enu", waypoints_enu, (None, 3))
    seg = np.linalg.norm(np.diff(wp, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


def path_point(
    waypoints_enu: FloatArray, arclength_m: FloatArray, s_m: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Points and unit tangents on the closed path at arc lengths ``s_m`` (wrapped).

    Parameters
    ----------
    waypoints_enu : ndarray, shape (w, 3)
    arclength_m : ndarray, shape (w,)
        From :func:`path_arclength`.
    s_m : ndarray, shape (m,)
        Arc lengths [m], any real value (taken modulo the cycle length).

    Returns
    -------
    pos : ndarray, shape (m, 3)
    tangent : ndarray, shape (m, 3)
    """
    wp = check_shape("waypoints_enu", waypoints_enu, (None, 3))
    cum = np.asarray(arclength_m, dtype=np.float64)
    s = np.mod(np.asarray(s_m, dtype=np.float64), cum[-1])
    i = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(cum) - 2)
    seg = wp[i + 1] - wp[i]
    length = np.maximum(cum[i + 1] - cum[i], 1e-12)
    frac = (s - cum[i]) / length
    return wp[i] + frac[:, None] * seg, seg / length[:, None]


def spread_along_path(
    positions_enu: FloatArray, waypoints_enu: FloatArray, arclength_m: FloatArray
) -> FloatArray:
    """Equally spaced start arc lengths, one per searcher, matched for least total distance.

    Parameters
    ----------
    positions_enu : ndarray, shape (m, 3)
        Searcher positions [m].
    waypoints_enu, arclength_m
        The path (see :func:`coverage_path`, :func:`path_arclength`).

    Returns
    -------
    ndarray, shape (m,)
        Start arc length of each searcher [m].
    """
    p = check_shape("positions_enu", positions_enu, (None, 3))
    m = p.shape[0]
    if m == 0:
        return np.zeros(0)
    length = float(np.asarray(arclength_m)[-1])
    # Try a few phases of the equal spacing and keep the one with the least total distance.
    best_cost, best = np.inf, np.zeros(m)
    for phase in np.linspace(0.0, 1.0, 16, endpoint=False):
        offsets = (np.arange(m) + phase) * length / m
        pts, _ = path_point(waypoints_enu, arclength_m, offsets)
        cost = np.linalg.norm(p[:, None, :] - pts[None, :, :], axis=2)
        rows, cols = linear_sum_assignment(cost)
        total = float(cost[rows, cols].sum())
        if total < best_cost:
            best_cost = total
            best = np.empty(m)
            best[rows] = offsets[cols]
    return best


def rake_offsets(count: int, spacing_m: float) -> FloatArray:
    """Cross-track (Y) offsets of a line abreast of ``count`` searchers, centred, shape (count,)."""
    return np.asarray((np.arange(count) - 0.5 * (count - 1)) * spacing_m, dtype=np.float64)


def nearest_arclength(
    point_enu: FloatArray, waypoints_enu: FloatArray, arclength_m: FloatArray, step_m: float = 1.0
) -> float:
    """Arc length of the path point nearest to ``point_enu`` (sampled every ``step_m``) [m]."""
    cum = np.asarray(arclength_m, dtype=np.float64)
    s = np.arange(0.0, cum[-1], step_m)
    pts, _ = path_point(waypoints_enu, cum, s)
    p = check_shape("point_enu", point_enu, (3,))
    return float(s[int(np.argmin(np.linalg.norm(pts - p, axis=1)))])


def random_waypoints(
    count: int, box_min_enu_m: FloatArray, box_max_enu_m: FloatArray, rng: np.random.Generator
) -> FloatArray:
    """``count`` waypoints uniform in the search box, shape (count, 3) [m]."""
    lo = check_shape("box_min_enu_m", box_min_enu_m, (3,))
    hi = check_shape("box_max_enu_m", box_max_enu_m, (3,))
    return np.asarray(rng.uniform(lo, hi, size=(count, 3)), dtype=np.float64)
