"""Search patterns: random-waypoint patrols, a rake sweep and an independent lane sweep.

The mission offers four (``MissionConfig.search``); the measured detection times are in
``mission/README.md``.

``coverage`` (default): each searcher flies to a waypoint drawn uniformly in the box the targets
fly in (the arena at the targets' altitude band, 4-40 m by default) and draws the next one on
arrival. The targets wander the same way, so searchers and targets share one spatial density
(random-waypoint motion concentrates towards the middle of the box), and the searchers stay
dispersed; both make encounters more frequent than any uniform sweep of the same box.

``random`` (the paper's "UAVs move randomly"): the same patrol over the whole arena height.

``rake``: the free searchers fly a line abreast ``rake_spacing`` apart along the lanes of a sweep
path (below). A target that senses pursuers flees the sum of their directions, so one between
two neighbours of the rake is pushed to their mid-line and passes within half the spacing of
both: the rake detects what a lone searcher would spook out of its 3 m tube. The lane spacing is
the rake's width plus an effective half-width on each side, the layers twice that half-width
apart; when the set of free searchers changes, the path is rebuilt and the rake restarts at the
path point nearest to its centroid, advancing only while all its searchers are on their points.

``lanes``: one closed sweep path through the search box, shared by all searchers.
The box is cut into horizontal altitude layers; each layer is swept by lanes along X (East),
boustrophedon, and consecutive layers run in opposite Y order so that layer changes are short.
The searchers start equally spaced along the cycle (assigned to the offsets with the smallest
total distance) and all advance in the same sense, so each sweeps 1/n of the cycle per lap. A
searcher advances along the path only while it is within ``catch_m`` of its path point.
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


def turn_towards(current: FloatArray, desired: FloatArray, max_angle_rad: float) -> FloatArray:
    """Horizontal unit vector turned from ``current`` towards ``desired`` by at most the angle.

    Parameters
    ----------
    current, desired : ndarray, shape (3,)
        Horizontal unit vectors (z = 0).
    max_angle_rad : float
        Largest turn [rad].

    Returns
    -------
    ndarray, shape (3,)
    """
    a = float(np.arctan2(current[1], current[0]))
    b = float(np.arctan2(desired[1], desired[0]))
    d = (b - a + np.pi) % (2.0 * np.pi) - np.pi
    a += float(np.clip(d, -max_angle_rad, max_angle_rad))
    return np.array([np.cos(a), np.sin(a), 0.0])


def random_waypoints(
    count: int, box_min_enu_m: FloatArray, box_max_enu_m: FloatArray, rng: np.random.Generator
) -> FloatArray:
    """``count`` waypoints uniform in the search box, shape (count, 3) [m]."""
    lo = check_shape("box_min_enu_m", box_min_enu_m, (3,))
    hi = check_shape("box_max_enu_m", box_max_enu_m, (3,))
    return np.asarray(rng.uniform(lo, hi, size=(count, 3)), dtype=np.float64)
