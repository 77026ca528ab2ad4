"""Collision avoidance: desired setpoints in, safe position + velocity setpoints out.

The decision logic (search, allocation, formation, herding) says where each vehicle should be and
how fast it should move there (``desired_pos``, ``desired_vel``, ENU). :class:`Avoidance` returns
the setpoints to send (position with velocity feed-forward). A vehicle that no obstacle influences
gets its desired setpoints unchanged, so formation tracking is not disturbed away from obstacles. An
influenced vehicle gets a velocity command and a position setpoint one lead time along it:

    v_cmd = clip(desired_vel + F_att + F_rep, max_speed)  (then, in "safe" mode, the braking
            constraints below),   pos_sp = pos + v_cmd * lead_time,   vel_sp = v_cmd

F_att = k_att (desired_pos - pos) (eq. 29) and F_rep the improved APF (eq. 30-34) from buildings
(nearest surface point of every building in range, through FCL) and from the other vehicles
(UAVs and targets alike, eq. 34), with the goal in the distance factor = ``desired_pos``. A member
sitting on its slot has D = 0 and feels no repulsion from its target or team mates.

Modes
-----
``"paper"``: the paper's APF only: rho is the centre distance (to a building surface or another
vehicle's centre), rho0 = 1.2 m fixed, k_rep = 30, n = 2, unsaturated distance factor.

``"safe"`` (default): what zero collisions at 18 m/s need. rho0 = 1.2 m cannot stop a UAV at
18 m/s: its braking distance at a = g tan 30 deg = 5.66 m/s^2 is 28.6 m (57 m closing head-on).

- rho is the clearance: centre distance minus body radii minus ``margin_m``.
- The influence radius grows with the closing speed w:  rho0_eff = rho0 + w tau + w^2 / (2 a),
  tau = ``response_time_s`` + dt (autopilot lag plus one mission period),
  a = ``brake_fraction`` x ``max_accel_mps2`` (x 2 for two vehicles that both brake).
- A braking constraint on the commanded closing speed (a speed limit near obstacles): the
  relative closing speed may not exceed W(rho), the speed from which the pair stops within the
  clearance rho: W tau + W^2/(2 a) = rho. Against a building or a non-cooperating vehicle (a
  target) the vehicle takes the whole constraint, n_hat . (v_i - v_o) <= W. Two cooperating
  vehicles split it reciprocally, n_hat . v_i <= n_hat . (v_i + v_j)/2 + W/2, which holds the pair
  to W when both obey and leaves a formation flying in parallel unconstrained. Inside the
  clearance (rho < 0) W = rho / tau: a separating speed. The constraints are enforced by a few
  Jacobi projection passes, which remove only the closing component: the vehicle slides around.
- The distance factor is capped at ``distance_factor_cap_m`` so that a goal 100 m away does not
  make the repulsion 10^4 times stronger than next to the goal.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from mission.apf import repulsive_force
from mission.collision import CollisionWorld
from mission.fleet import FloatArray, check_shape

__all__ = ["Avoidance", "AvoidanceParams", "allowed_closing_speed", "stopping_distance"]

G_MPS2 = 9.81
MAX_TILT_RAD = np.deg2rad(30.0)


@dataclass(frozen=True)
class AvoidanceParams:
    """Parameters of :class:`Avoidance`.

    Attributes
    ----------
    k_att : float
        Attractive gain [1/s] (Table III: 1).
    k_rep : float
        Repulsive gain (Table III: 30).
    rho0_m : float
        Influence radius at zero closing speed [m] (Table III: 1.2).
    n : float
        Distance-factor exponent (Table III: 2).
    mode : {"safe", "paper"}
        See the module docstring.
    dims : {2, 3}
        Axes of the distance factor (3: x, y, z; 2: the paper's x, y).
    margin_m : float
        Safety margin added to the body radii ("safe") [m].
    max_accel_mps2 : float
        Horizontal acceleration the vehicle can produce, g tan(30 deg) [m/s^2].
    brake_fraction : float
        Share of ``max_accel_mps2`` that the braking constraint plans with ("safe").
    response_time_s : float
        Autopilot lag the braking constraint allows for, on top of one mission period [s].
    distance_factor_cap_m : float or None
        Saturation of the distance factor ("safe") [m].
    projection_passes : int
        Jacobi passes over the braking constraints.
    lead_time_s : float or None
        Position setpoint lead along the command [s]; None: the mission period.
    """

    k_att: float = 1.0
    k_rep: float = 30.0
    rho0_m: float = 1.2
    n: float = 2.0
    mode: Literal["paper", "safe"] = "safe"
    dims: int = 3
    margin_m: float = 0.3
    max_accel_mps2: float = G_MPS2 * float(np.tan(MAX_TILT_RAD))
    brake_fraction: float = 0.7
    response_time_s: float = 0.5
    distance_factor_cap_m: float | None = 5.0
    projection_passes: int = 6
    lead_time_s: float | None = None

    def __post_init__(self) -> None:
        if self.mode not in ("paper", "safe"):
            raise ValueError(f"mode: expected 'paper' or 'safe', got {self.mode!r}")
        if self.dims not in (2, 3):
            raise ValueError(f"dims: expected 2 or 3, got {self.dims}")
        if self.rho0_m <= 0 or self.n <= 0 or self.k_rep < 0 or self.k_att < 0:
            raise ValueError("rho0_m and n must be positive, k_att and k_rep non-negative")
        if not 0.0 < self.brake_fraction <= 1.0:
            raise ValueError("brake_fraction: expected a value in (0, 1]")


def stopping_distance(
    speed_mps: FloatArray | float, decel_mps2: FloatArray | float, tau_s: float
) -> FloatArray:
    """Distance covered while reacting for ``tau_s`` then braking: ``w tau + w^2 / (2 a)`` [m]."""
    w = np.maximum(np.asarray(speed_mps, dtype=np.float64), 0.0)
    return w * tau_s + w**2 / (2.0 * np.asarray(decel_mps2, dtype=np.float64))


def allowed_closing_speed(
    clearance_m: FloatArray | float, decel_mps2: FloatArray | float, tau_s: float
) -> FloatArray:
    """The closing speed W that stops within ``clearance_m``: ``W tau + W^2/(2a) = clearance``.

    Negative clearance (overlap) gives a separating speed ``clearance / tau`` [m/s].
    """
    c = np.asarray(clearance_m, dtype=np.float64)
    a = np.asarray(decel_mps2, dtype=np.float64)
    w = a * (-tau_s + np.sqrt(tau_s**2 + 2.0 * np.maximum(c, 0.0) / a))
    return np.where(c >= 0.0, w, c / tau_s)


class Avoidance:
    """The callable the decision logic sends its desired setpoints through.

    Parameters
    ----------
    world : CollisionWorld
        Buildings and the vehicles' body spheres (all n vehicles, UAVs and targets).
    params : AvoidanceParams
    max_speed_mps : ndarray, shape (n,)
        Speed limit per vehicle [m/s] (Table III: 18 UAV, 16 target).
    body_radius_m : ndarray, shape (n,)
        Body radius per vehicle [m].
    dt_s : float
        Mission period (time between calls) [s].
    cooperative : ndarray of bool, shape (n,), optional
        Vehicles that brake for each other (the UAVs). Others (targets) are treated as moving
        obstacles that do not yield. Default: all cooperative.
    """

    def __init__(
        self,
        world: CollisionWorld,
        params: AvoidanceParams,
        max_speed_mps: FloatArray,
        body_radius_m: FloatArray,
        dt_s: float,
        cooperative: NDArray[np.bool_] | None = None,
    ) -> None:
        self.world = world
        self.params = params
        self.max_speed_mps = check_shape("max_speed_mps", max_speed_mps, (world.n,)).copy()
        self.body_radius_m = check_shape("body_radius_m", body_radius_m, (world.n,)).copy()
        if dt_s <= 0:
            raise ValueError("dt_s: expected a positive period")
        self.dt_s = float(dt_s)
        self.n = world.n
        coop = (
            np.ones(self.n, dtype=bool)
            if cooperative is None
            else np.asarray(cooperative, dtype=bool)
        )
        if coop.shape != (self.n,):
            raise ValueError(f"cooperative: expected shape ({self.n},), got {coop.shape}")
        self.cooperative = coop
        self.safe = params.mode == "safe"
        self.tau_s = params.response_time_s + self.dt_s
        self.decel_mps2 = params.brake_fraction * params.max_accel_mps2
        self.lead_time_s = self.dt_s if params.lead_time_s is None else params.lead_time_s
        self.margin_m = params.margin_m if self.safe else 0.0
        self.offset_building = self.body_radius_m + self.margin_m if self.safe else np.zeros(self.n)
        # Query reach: the influence radius at the largest possible closing speed.
        self.building_reach_m: FloatArray = np.full(self.n, params.rho0_m)
        self.pair_reach_m = params.rho0_m
        self._worst_pair_m = 0.0
        if self.safe:
            a = self.decel_mps2
            self.building_reach_m = (
                self.offset_building
                + params.rho0_m
                + stopping_distance(self.max_speed_mps, a, self.tau_s)
            )
            v_coop = float(self.max_speed_mps[coop].max(initial=0.0))
            v_other = float(self.max_speed_mps[~coop].max(initial=0.0))
            worst = max(
                float(stopping_distance(2.0 * v_coop, 2.0 * a, self.tau_s)),
                float(stopping_distance(v_coop + v_other, a, self.tau_s)) if v_other else 0.0,
                float(stopping_distance(2.0 * v_other, a, self.tau_s)),
            )
            rmax = float(self.body_radius_m.max(initial=0.0))
            self.pair_reach_m = 2.0 * rmax + self.margin_m + params.rho0_m + worst
            self._worst_pair_m = worst
        self.last_active = np.zeros(self.n, dtype=bool)

    def __call__(
        self,
        pos: FloatArray,
        vel: FloatArray,
        desired_pos: FloatArray,
        desired_vel: FloatArray,
    ) -> tuple[FloatArray, FloatArray]:
        """Setpoints for one mission tick.

        Parameters
        ----------
        pos, vel : ndarray, shape (n, 3)
            Measured positions [m] and velocities [m/s] (ENU).
        desired_pos, desired_vel : ndarray, shape (n, 3)
            What the decision logic wants (ENU).

        Returns
        -------
        pos_sp : ndarray, shape (n, 3)
            Position setpoints (ENU) [m].
        vel_sp : ndarray, shape (n, 3)
            Velocity feed-forward (ENU) [m/s].
        """
        n = self.n
        p = check_shape("pos", pos, (n, 3))
        v = check_shape("vel", vel, (n, 3))
        goal = check_shape("desired_pos", desired_pos, (n, 3))
        v_des = check_shape("desired_vel", desired_vel, (n, 3))
        prm = self.params
        self.world.update(p)
        rows = self._obstacle_rows(p, v)
        veh, q, vq, signed, offset, decel, shared = rows

        # Clearance, direction away from the obstacle, relative closing speed.
        r = p[veh] - q
        dist = np.linalg.norm(r, axis=1)
        away = np.zeros_like(r)
        nz = dist > 0.0
        away[nz] = r[nz] / dist[nz, None] * np.sign(signed[nz, None])
        away[~nz, 2] = 1.0
        clearance = signed * dist - offset
        closing = -np.einsum("ij,ij->i", away, v[veh] - vq)
        if self.safe:
            rho0 = prm.rho0_m + stopping_distance(closing, decel, self.tau_s)
            cap = prm.distance_factor_cap_m
        else:
            rho0 = np.full(veh.shape, prm.rho0_m)
            cap = None
        influenced = clearance <= rho0

        q_apf = (
            p[veh] - away * dist[:, None]
        )  # q itself, or mirrored for a centre inside a building
        f_rep = repulsive_force(
            p[veh], q_apf, goal[veh], prm.k_rep, rho0, prm.n, offset, prm.dims, cap
        )
        force = np.zeros((n, 3))
        np.add.at(force, veh, f_rep)
        v_cmd = v_des + prm.k_att * (goal - p) + force
        v_cmd = _clip_speed(v_cmd, self.max_speed_mps)

        binding = np.zeros(veh.shape, dtype=bool)
        if self.safe and veh.size:
            w_allow = allowed_closing_speed(clearance, decel, self.tau_s)
            toward = -away
            base = np.einsum("ij,ij->i", toward, vq)
            own = np.einsum("ij,ij->i", toward, v[veh])
            bound = np.where(shared, 0.5 * (own + base) + 0.5 * w_allow, base + w_allow)
            for _ in range(prm.projection_passes):
                excess = np.einsum("ij,ij->i", toward, v_cmd[veh]) - bound
                over = excess > 1e-9
                if not over.any():
                    break
                binding |= over
                corr = np.zeros((n, 3))
                np.add.at(corr, veh[over], away[over] * excess[over, None])
                v_cmd = v_cmd + corr
            v_cmd = _clip_speed(v_cmd, self.max_speed_mps)

        active = np.zeros(n, dtype=bool)
        active[veh[influenced | binding]] = True
        self.last_active = active
        pos_sp = np.where(active[:, None], p + v_cmd * self.lead_time_s, goal)
        vel_sp = np.where(active[:, None], v_cmd, v_des)
        return pos_sp, vel_sp

    def _obstacle_rows(
        self, p: FloatArray, v: FloatArray
    ) -> tuple[
        np.ndarray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, NDArray[np.bool_]
    ]:
        """One row per (vehicle, obstacle) in reach: vehicle index, obstacle point and velocity,
        sign of the centre distance (-1 inside a building), offset (radii + margin), planning
        deceleration, reciprocal flag."""
        # A vehicle faster than its rated top speed widens the reach (quantised to 10 m so that
        # the broad phase keeps a few cached managers).
        speed = np.linalg.norm(v, axis=1)
        reach_b = self.building_reach_m
        reach_p = self.pair_reach_m
        if self.safe and np.any(speed > self.max_speed_mps):
            reach_b = np.maximum(
                reach_b,
                self.offset_building
                + self.params.rho0_m
                + stopping_distance(speed, self.decel_mps2, self.tau_s),
            )
            extra = float(stopping_distance(2.0 * speed.max(), self.decel_mps2, self.tau_s))
            reach_p = max(
                reach_p, 10.0 * np.ceil((self.pair_reach_m - self._worst_pair_m + extra) / 10.0)
            )
        vb, _, db, qb = self.world.buildings_within(p, reach_b)
        i, j, _ = self.world.vehicle_pairs_within(reach_p)
        src = np.concatenate([i, j])
        dst = np.concatenate([j, i])
        veh = np.concatenate([vb, src]).astype(np.intp)
        q = np.concatenate([qb, p[dst]])
        vq = np.concatenate([np.zeros_like(qb), v[dst]])
        pair_offset = self.body_radius_m[src] + self.body_radius_m[dst] + self.margin_m
        if not self.safe:
            pair_offset = np.zeros(src.shape)
        offset = np.concatenate([self.offset_building[vb], pair_offset])
        shared_pair = self.cooperative[src] & self.cooperative[dst]
        shared = np.concatenate([np.zeros(vb.shape, dtype=bool), shared_pair])
        decel = np.where(shared, 2.0 * self.decel_mps2, self.decel_mps2)
        signed = np.concatenate([np.where(db < 0.0, -1.0, 1.0), np.ones(src.shape)])
        return veh, q, vq, signed, offset, decel, shared


def _clip_speed(v: FloatArray, vmax: FloatArray) -> FloatArray:
    speed = np.linalg.norm(v, axis=1)
    scale = np.where(speed > vmax, vmax / np.maximum(speed, 1e-12), 1.0)
    return v * scale[:, None]
