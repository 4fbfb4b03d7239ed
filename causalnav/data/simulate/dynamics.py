"""Robot, follower and agent motion: the episodes integrated in time."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import fields
from typing import Any

import numpy as np

from ..._random import RandomState, check_random_state
from ...exceptions import ConfigError
from ...geometry import wrap_angle as _wrap
from ..maps import OccupancyMap
from .config import BEHAVIOURS, N_AGENT_SLOTS, FollowerStyle, SimulatorConfig
from .warehouse import _Field, _field, _free_point, _free_ray_length, _gate, _segments_clear

__all__ = [
    "simulate_follower",
]


def _draw_episode(
    rng: np.random.Generator, fields_: Sequence[_Field], cfg: SimulatorConfig, style: FollowerStyle
) -> dict[str, Any]:
    """Everything random about one episode, as scalars and small arrays."""
    n_sub = (cfg.n_frames - 1) * cfg.substeps
    dt = 1.0 / (cfg.frame_rate_hz * cfg.substeps)
    # Behaviour first: sample_behaviours() re-derives it from this very first draw.
    behaviour = int(rng.choice(len(BEHAVIOURS), p=cfg.behaviour_probabilities))
    scene = int(rng.integers(len(fields_)))
    fld = fields_[scene]
    gx, gy = _free_point(rng, fld, cfg.goal_clearance_m)
    # Start: a free point at the drawn distance, preferably with a clear straight line to
    # the goal (the robot's scripted driving is straight-line; a planner is out of scope).
    # Candidates are drawn in one batch so the map is consulted twice, not 60 times.
    los = cfg.robot_radius_m + 0.1
    d = rng.uniform(*cfg.start_goal_distance_m, size=60)
    a = rng.uniform(-math.pi, math.pi, size=60)
    cx, cy = gx + d * np.cos(a), gy + d * np.sin(a)
    free = np.flatnonzero(fld.clearance_at(cx, cy) >= cfg.start_clearance_m)
    visible = free[_segments_clear(fld, cx[free], cy[free], gx, gy, los)]
    if visible.size:
        start = (float(cx[visible[0]]), float(cy[visible[0]]))
    elif free.size:
        start = (float(cx[free[0]]), float(cy[free[0]]))
    else:
        start = _free_point(rng, fld, cfg.start_clearance_m)
    sx, sy = start
    bearing = math.atan2(gy - sy, gx - sx)
    if rng.random() < cfg.start_aligned_prob:
        offset = rng.normal(0.0, cfg.start_misalignment_sd_rad)
    else:
        offset = rng.uniform(-math.pi, math.pi)
    th0 = float(_wrap(bearing + offset))
    v_des = rng.uniform(*cfg.cruise_speed_mps)
    v0 = float(rng.uniform(0.0, v_des) * max(0.0, math.cos(offset)) ** 2)
    sign = 1.0 if rng.random() < 0.5 else -1.0

    spec: dict[str, Any] = dict(
        behaviour=behaviour,
        scene=scene,
        x0=sx,
        y0=sy,
        th0=th0,
        v0=v0,
        gx=gx,
        gy=gy,
        v_des=v_des,
        sign=sign,
        t_switch=0.0,
        aux_speed=0.0,
        aux_rate=0.0,
        osc_amp=0.0,
        osc_freq=0.0,
        osc_phase=0.0,
        wpx=gx,
        wpy=gy,
        then_goto=0.0,
        gate=np.ones(n_sub),
    )
    name = BEHAVIOURS[behaviour]
    if name == "hesitate":
        spec["gate"] = _gate(rng, n_sub, dt)
    elif name == "stop":
        spec["t_switch"] = rng.uniform(0.0, 2.5)
    elif name == "rotate_away":
        spec["t_switch"] = rng.uniform(0.0, 2.0)
        spec["aux_rate"] = rng.uniform(0.6, 1.0) * math.pi  # how far past the goal bearing
        spec["aux_speed"] = rng.uniform(0.0, 0.3)  # creeping away after turning
    elif name == "spin":
        spec["t_switch"] = rng.uniform(0.0, 1.5)
        spec["aux_rate"] = rng.uniform(0.8, cfg.robot_max_omega_rps)
        spec["aux_speed"] = rng.uniform(0.0, 0.05)
    elif name == "back_up":
        spec["t_switch"] = rng.uniform(2.0, 6.0)
        spec["aux_speed"] = rng.uniform(0.15, 0.4)
        spec["aux_rate"] = rng.uniform(0.0, 0.2)
        spec["then_goto"] = float(rng.random() < 0.5)
    elif name == "detour":
        # A waypoint beside the straight line, 2-4.5 m off it, on whichever side is free.
        mx, my = (sx + gx) / 2, (sy + gy) / 2
        px, py = -math.sin(bearing), math.cos(bearing)
        off = rng.uniform(2.0, 4.5)
        sides = np.array([sign, -sign])
        wx, wy = mx + sides * off * px, my + sides * off * py
        ok = np.flatnonzero(
            (fld.clearance_at(wx, wy) >= cfg.start_clearance_m)
            & _segments_clear(fld, sx, sy, wx, wy, los)
        )
        if ok.size:
            spec["wpx"], spec["wpy"] = float(wx[ok[0]]), float(wy[ok[0]])
    elif name == "oscillate":
        spec["osc_amp"] = rng.uniform(0.5, 1.2)
        spec["osc_freq"] = rng.uniform(0.2, 0.5)
        spec["osc_phase"] = rng.uniform(0.0, 2 * math.pi)

    # Follower starts behind the robot near its preferred gap, in free space; later
    # candidates are closer and spread wider, so one is free even beside a wall.
    rank = np.arange(40)
    gap0 = np.maximum(0.6, style.gap_m * rng.uniform(0.8, 1.4, size=40) * (1.0 - rank / 60))
    a = th0 + math.pi + rng.normal(0.0, 1.0, size=40) * (0.35 + 0.05 * rank)
    cx, cy = sx + gap0 * np.cos(a), sy + gap0 * np.sin(a)
    ok = np.flatnonzero(fld.clearance_at(cx, cy) >= style.radius_m + 0.05)
    if ok.size:
        hx, hy = float(cx[ok[0]]), float(cy[ok[0]])
    else:  # start clearance guarantees a free point 0.5 m away in any direction
        hx, hy = sx - 0.5 * math.cos(th0), sy - 0.5 * math.sin(th0)
    hth = math.atan2(sy - hy, sx - hx) + rng.normal(0.0, 0.2)
    spec.update(hx=hx, hy=hy, hth=hth, follower_noise=rng.standard_normal((n_sub, 2)))

    # Pedestrians: spawned around the robot, walking along a free ray to a far goal.
    n_agents = int(
        rng.choice(
            N_AGENT_SLOTS + 1, p=np.asarray(cfg.agent_count_weights) / sum(cfg.agent_count_weights)
        )
    )
    a_pos = np.full((N_AGENT_SLOTS, 2), np.nan)
    a_goal = np.full((N_AGENT_SLOTS, 2), np.nan)
    a_speed = np.zeros(N_AGENT_SLOTS)
    n_cand = 40
    r = rng.uniform(*cfg.agent_spawn_radius_m, size=n_cand)
    a = rng.uniform(-math.pi, math.pi, size=n_cand)
    cx, cy = sx + r * np.cos(a), sy + r * np.sin(a)
    clear = fld.clearance_at(cx, cy) >= cfg.agent_radius_m + 0.2
    taken = [(sx, sy, 1.5), (hx, hy, 1.0)]
    k = 0
    for c in range(n_cand if n_agents else 0):
        if k >= n_agents:
            break
        ax, ay = float(cx[c]), float(cy[c])
        if not clear[c] or any(math.hypot(ax - ox, ay - oy) < m for ox, oy, m in taken):
            continue
        angles = rng.uniform(0, 2 * math.pi) + np.arange(16) * (2 * math.pi / 16)
        lengths = _free_ray_length(fld, ax, ay, angles, 15.0, cfg.agent_radius_m + 0.1)
        ok = lengths >= 4.0
        standing = rng.random() < cfg.agent_standing_prob
        if ok.any() and not standing:
            p = np.where(ok, lengths, 0.0)
            i = int(rng.choice(16, p=p / p.sum()))
            a_goal[k] = (
                ax + (lengths[i] - 0.5) * math.cos(angles[i]),
                ay + (lengths[i] - 0.5) * math.sin(angles[i]),
            )
            a_speed[k] = float(
                np.clip(rng.normal(cfg.agent_desired_speed_mps, cfg.agent_speed_sd_mps), 0.8, 1.8)
            )
        else:
            a_goal[k] = (ax, ay)
        a_pos[k] = (ax, ay)
        taken.append((ax, ay, 1.0))
        k += 1
    spec.update(agent_pos=a_pos, agent_goal=a_goal, agent_speed=a_speed)
    return spec


def _stack(specs: Sequence[dict[str, Any]]) -> dict[str, np.ndarray]:
    return {k: np.stack([np.asarray(s[k], dtype=float) for s in specs]) for k in specs[0]}


# =========================================================================================
# Dynamics (batched over samples of one scene; every operation is elementwise per sample)
# =========================================================================================


def _goto(x, y, th, tx, ty, v_des, cfg: SimulatorConfig):
    """Unicycle pursuit of a point: turn toward it, drive when roughly facing it."""
    dx, dy = tx - x, ty - y
    dist = np.hypot(dx, dy)
    err = _wrap(np.arctan2(dy, dx) - th)
    w = cfg.heading_gain_per_s * err
    v = v_des * np.maximum(np.cos(err), 0.0) ** 3 * np.minimum(dist / cfg.slow_radius_m, 1.0)
    arrived = dist < cfg.arrive_radius_m
    return np.where(arrived, 0.0, v), np.where(arrived, 0.0, w), dist


def _integrate_robot(s: dict[str, np.ndarray], fld: _Field, cfg: SimulatorConfig) -> np.ndarray:
    """Robot poses on the integration grid, shape (B, n_sub + 1, 3)."""
    n_sub = s["gate"].shape[1]
    dt = 1.0 / (cfg.frame_rate_hz * cfg.substeps)
    b = s["behaviour"].astype(int)
    is_ = {name: b == i for i, name in enumerate(BEHAVIOURS)}
    x, y, th, v = s["x0"].copy(), s["y0"].copy(), s["th0"].copy(), s["v0"].copy()
    w = np.zeros_like(x)
    gx, gy, v_des, sign = s["gx"], s["gy"], s["v_des"], s["sign"]
    # rotate_away: a heading fixed at the start, past the goal bearing by aux_rate
    away = np.arctan2(gy - s["y0"], gx - s["x0"]) + sign * s["aux_rate"]
    reached_wp = np.zeros(x.shape, dtype=bool)
    out = np.empty((x.size, n_sub + 1, 3))
    out[:, 0] = np.stack([x, y, th], axis=1)
    for k in range(n_sub):
        t = k * dt
        before = t < s["t_switch"]
        # detour: head for the waypoint until within 0.6 m of it, then for the goal
        reached_wp |= np.hypot(s["wpx"] - x, s["wpy"] - y) < 0.6
        use_wp = is_["detour"] & ~reached_wp
        tx, ty = np.where(use_wp, s["wpx"], gx), np.where(use_wp, s["wpy"], gy)
        vg, wg, _ = _goto(x, y, th, tx, ty, v_des, cfg)

        err_away = _wrap(away - th)
        v_away = s["aux_speed"] * np.maximum(np.cos(err_away), 0.0) ** 3
        w_away = cfg.heading_gain_per_s * err_away

        osc_target = np.arctan2(gy - y, gx - x) + s["osc_amp"] * np.sin(
            2 * np.pi * s["osc_freq"] * t + s["osc_phase"]
        )
        w_osc = cfg.heading_gain_per_s * _wrap(osc_target - th)
        near_goal = np.hypot(gx - x, gy - y) < cfg.arrive_radius_m
        v_osc = np.where(near_goal, 0.0, 0.7 * v_des)

        goto_after = s["then_goto"] > 0
        # behaviour -> commanded (v, omega) this step; "before" = still in the first phase
        commands = {
            "direct": (vg, wg),
            "hesitate": (vg * s["gate"][:, k], wg),
            "stop": (np.where(before, vg, 0.0), np.where(before, wg, 0.0)),
            "rotate_away": (np.where(before, vg, v_away), np.where(before, wg, w_away)),
            "spin": (
                np.where(before, vg, s["aux_speed"]),
                np.where(before, wg, sign * s["aux_rate"]),
            ),
            "back_up": (
                np.where(before, -s["aux_speed"], np.where(goto_after, vg, 0.0)),
                np.where(before, sign * s["aux_rate"], np.where(goto_after, wg, 0.0)),
            ),
            "detour": (vg, wg),
            "oscillate": (v_osc, w_osc),
        }
        masks = [is_[name] for name in BEHAVIOURS]
        vc = np.select(masks, [commands[name][0] for name in BEHAVIOURS])
        wc = np.select(masks, [commands[name][1] for name in BEHAVIOURS])
        # acceleration limits, then velocity limits
        v = v + np.clip(vc - v, -cfg.robot_max_accel_mps2 * dt, cfg.robot_max_accel_mps2 * dt)
        v = np.clip(v, -cfg.robot_max_speed_mps, cfg.robot_max_speed_mps)
        w = w + np.clip(wc - w, -cfg.robot_max_alpha_rps2 * dt, cfg.robot_max_alpha_rps2 * dt)
        w = np.clip(w, -cfg.robot_max_omega_rps, cfg.robot_max_omega_rps)
        x, y, moved = _move(fld, x, y, v * np.cos(th) * dt, v * np.sin(th) * dt, cfg.robot_radius_m)
        v = np.where(moved, v, 0.0)  # blocked: the robot stops and must accelerate again
        th = th + w * dt
        out[:, k + 1] = np.stack([x, y, th], axis=1)
    return out


def _move(fld: _Field | None, x, y, dx, dy, radius: float):
    """Step by (dx, dy) unless that enters an obstacle; then slide along x or y, or stay.

    Returns new x, y and whether any motion happened.
    """
    if fld is None:
        return x + dx, y + dy, np.ones(x.shape, dtype=bool)
    nx, ny = x + dx, y + dy
    ok = fld.clearance_at(nx, ny) >= radius
    ok_x = fld.clearance_at(nx, y) >= radius
    ok_y = fld.clearance_at(x, ny) >= radius
    new_x = np.where(ok | (~ok & ok_x), nx, x)
    new_y = np.where(ok | (~ok & ~ok_x & ok_y), ny, y)
    return new_x, new_y, ok | ok_x | ok_y


def _integrate_follower(
    t: np.ndarray,
    robot: np.ndarray,
    human0: np.ndarray,
    noise: np.ndarray,
    style: Mapping[str, np.ndarray],
    fld: _Field | None,
) -> np.ndarray:
    """Follower poses, shape (B, n, 3), for robot poses (B, n, 3) on times t (n,).

    The follower walks toward the robot's trail point ``lag`` seconds back, at a speed set
    by how far it is beyond its preferred gap; its velocity relaxes toward that with noise.
    """
    n = t.size
    B = robot.shape[0]
    out = np.empty((B, n, 3))
    hx, hy, hth = human0[:, 0].copy(), human0[:, 1].copy(), human0[:, 2].copy()
    vx, vy = np.zeros(B), np.zeros(B)
    out[:, 0] = np.stack([hx, hy, hth], axis=1)
    rows = np.arange(B)
    for k in range(n - 1):
        dt = t[k + 1] - t[k]
        # trail point at time t_k - lag (the robot's pose at t_0 before the window starts)
        tau = np.maximum(t[k] - style["lag_s"], t[0])
        j = np.clip(np.searchsorted(t, tau, side="right"), 1, n - 1)
        f = np.clip((tau - t[j - 1]) / (t[j] - t[j - 1]), 0.0, 1.0)
        tx = robot[rows, j - 1, 0] + f * (robot[rows, j, 0] - robot[rows, j - 1, 0])
        ty = robot[rows, j - 1, 1] + f * (robot[rows, j, 1] - robot[rows, j - 1, 1])
        rx, ry = robot[:, k, 0], robot[:, k, 1]
        to_robot = np.hypot(rx - hx, ry - hy)
        dxt, dyt = tx - hx, ty - hy
        dist_t = np.hypot(dxt, dyt)
        speed = np.clip(
            style["gain_per_s"] * (to_robot - style["gap_m"]), 0.0, style["max_speed_mps"]
        )
        speed = np.where(dist_t < 0.1, 0.0, speed)
        ux, uy = dxt / np.maximum(dist_t, 1e-9), dyt / np.maximum(dist_t, 1e-9)
        # A robot backing into the follower makes them step back rather than collide.
        too_close = to_robot < style["min_distance_m"]
        back = np.clip(
            2.0 * style["gain_per_s"] * (style["min_distance_m"] - to_robot),
            0.0,
            style["max_speed_mps"],
        )
        ax_, ay_ = (hx - rx) / np.maximum(to_robot, 1e-9), (hy - ry) / np.maximum(to_robot, 1e-9)
        want_x = np.where(too_close, back * ax_, speed * ux)
        want_y = np.where(too_close, back * ay_, speed * uy)
        relax = np.minimum(dt / style["relaxation_s"], 1.0)
        sd = style["noise_mps"] * math.sqrt(dt)
        vx = vx + relax * (want_x - vx) + sd * noise[:, k, 0]
        vy = vy + relax * (want_y - vy) + sd * noise[:, k, 1]
        sp = np.hypot(vx, vy)
        cap = np.minimum(1.0, style["max_speed_mps"] / np.maximum(sp, 1e-9))
        vx, vy = vx * cap, vy * cap
        hx, hy, moved = _move(fld, hx, hy, vx * dt, vy * dt, float(style["radius_m"][0]))
        vx, vy = np.where(moved, vx, 0.0), np.where(moved, vy, 0.0)
        # Face the walking direction; when (nearly) standing, turn to watch the robot.
        walking = np.hypot(vx, vy) > 0.15
        target = np.where(walking, np.arctan2(vy, vx), np.arctan2(ry - hy, rx - hx))
        hth = hth + np.clip(_wrap(target - hth), -3.0 * dt, 3.0 * dt)
        out[:, k + 1] = np.stack([hx, hy, hth], axis=1)
    return out


def _integrate_agents(
    s: dict[str, np.ndarray],
    robot: np.ndarray,
    human: np.ndarray,
    fld: _Field,
    cfg: SimulatorConfig,
) -> np.ndarray:
    """Pedestrian poses (B, n, A, 3) by the social-force model; NaN for absent slots."""
    B, n = robot.shape[0], robot.shape[1]
    dt = 1.0 / (cfg.frame_rate_hz * cfg.substeps)
    present = np.isfinite(s["agent_pos"][..., 0])  # (B, A)
    far = 1e6  # absent agents are parked far away, where every force is exactly 0
    p = np.where(present[..., None], s["agent_pos"], far)  # (B, A, 2)
    goal = np.where(present[..., None], s["agent_goal"], far)
    v0 = s["agent_speed"]  # (B, A)
    d = goal - p
    dist = np.hypot(d[..., 0], d[..., 1])
    vel = v0[..., None] * d / np.maximum(dist, 1e-9)[..., None]
    heading = np.arctan2(d[..., 1], d[..., 0])
    A, r = s["agent_pos"].shape[1], cfg.agent_radius_m
    out = np.full((B, n, A, 3), np.nan)
    out[:, 0, :, :2], out[:, 0, :, 2] = p, heading
    eye = np.eye(A, dtype=bool)
    for k in range(n - 1):
        d = goal - p
        dist = np.hypot(d[..., 0], d[..., 1])
        desired = np.where(
            (dist > 0.5)[..., None], v0[..., None] * d / np.maximum(dist, 1e-9)[..., None], 0.0
        )
        force = (desired - vel) / cfg.agent_relaxation_s
        # others: every other agent, the robot and the follower (all with radius r)
        others = np.concatenate([p, robot[:, k, None, :2], human[:, k, None, :2]], axis=1)
        diff = p[:, :, None, :] - others[:, None, :, :]  # (B, A, A + 2, 2)
        dd = np.hypot(diff[..., 0], diff[..., 1])
        self_pair = np.zeros(dd.shape, dtype=bool)
        self_pair[:, :, :A] = eye
        dd = np.where(self_pair, np.inf, dd)
        nij = diff / np.maximum(dd, 1e-9)[..., None]
        sp = np.hypot(vel[..., 0], vel[..., 1])
        ex = np.where(sp > 1e-6, vel[..., 0] / np.maximum(sp, 1e-9), np.cos(heading))
        ey = np.where(sp > 1e-6, vel[..., 1] / np.maximum(sp, 1e-9), np.sin(heading))
        cos_phi = -(nij[..., 0] * ex[..., None] + nij[..., 1] * ey[..., None])
        lam = cfg.agent_anisotropy
        mag = (
            cfg.agent_repulsion_mps2
            * np.exp((2 * r - dd) / cfg.agent_repulsion_range_m)
            * (lam + (1 - lam) * (1 + cos_phi) / 2)
        )
        force = force + (mag[..., None] * nij).sum(axis=2)
        clr = fld.clearance_at(p[..., 0], p[..., 1], outside=np.inf)
        wx, wy = fld.normal_at(p[..., 0], p[..., 1])
        wmag = cfg.wall_repulsion_mps2 * np.exp(
            np.minimum((r - clr) / cfg.wall_repulsion_range_m, 50.0)
        )
        force = force + np.stack([wmag * wx, wmag * wy], axis=-1)
        vel = vel + force * dt
        sp = np.hypot(vel[..., 0], vel[..., 1])
        cap = np.minimum(
            1.0, cfg.agent_max_speed_factor * np.maximum(v0, 0.3) / np.maximum(sp, 1e-9)
        )
        vel = vel * cap[..., None]
        nx, ny, moved = _move(fld, p[..., 0], p[..., 1], vel[..., 0] * dt, vel[..., 1] * dt, r / 2)
        vel = np.where(moved[..., None], vel, 0.0)
        p = np.where(present[..., None], np.stack([nx, ny], axis=-1), far)
        sp = np.hypot(vel[..., 0], vel[..., 1])
        heading = np.where(sp > 0.05, np.arctan2(vel[..., 1], vel[..., 0]), heading)
        out[:, k + 1, :, :2], out[:, k + 1, :, 2] = p, heading
    out[~np.broadcast_to(present[:, None, :], (B, n, A))] = np.nan
    return out


def simulate_follower(
    t,
    robot_xytheta,
    human0,
    random_state: RandomState = None,
    params: FollowerStyle | None = None,
    occupancy_map: OccupancyMap | None = None,
) -> np.ndarray:
    """Simulate the human follower behind a given robot trajectory.

    Used by counterfactual behaviour synthesis to re-simulate the follower for a changed
    robot path (only meaningful for simulated bundles, whose follower model this is).

    Parameters
    ----------
    t : array_like of shape (n,), seconds
        Strictly increasing frame times.
    robot_xytheta : array_like of shape (n, 3)
        Robot pose per frame: x, y (metres), theta (radians CCW from +x).
    human0 : array_like of shape (3,)
        Follower pose at ``t[0]``.
    random_state : int, Generator or None
        Velocity noise.
    params : FollowerStyle, optional
        The participant's following style (defaults to ``FollowerStyle()``).
    occupancy_map : OccupancyMap, optional
        When given, the follower does not walk into occupied cells.

    Returns
    -------
    ndarray of shape (n, 3)
        Follower x, y (metres), theta (radians) per frame.

    Notes
    -----
    Integration runs with steps of at most 0.1 s (each frame interval is split evenly,
    robot poses interpolated linearly), so the same style gives the same follower whether
    the robot path comes at 5 Hz or at the simulator's internal 10 Hz.
    """
    t = np.asarray(t, dtype=float)
    robot = np.asarray(robot_xytheta, dtype=float)
    human0 = np.asarray(human0, dtype=float)
    if t.ndim != 1 or t.size < 2 or robot.shape != (t.size, 3) or human0.shape != (3,):
        raise ConfigError(
            f"simulate_follower needs t of shape (n,), n >= 2, robot_xytheta of "
            f"shape (n, 3) and human0 of shape (3,); got {t.shape}, "
            f"{robot.shape} and {human0.shape}."
        )
    if not (
        np.all(np.isfinite(t))
        and np.all(np.diff(t) > 0)
        and np.all(np.isfinite(robot))
        and np.all(np.isfinite(human0))
    ):
        raise ConfigError("simulate_follower needs finite values and strictly increasing t.")
    rng = check_random_state(random_state)
    style = params or FollowerStyle()
    # Refine to steps <= 0.1 s; 1e-9 keeps an exact 0.1 s interval from splitting in two.
    splits = np.maximum(np.ceil(np.diff(t) / 0.1 - 1e-9).astype(int), 1)
    fine_t = np.concatenate(
        [t[k] + (t[k + 1] - t[k]) * np.arange(m) / m for k, m in enumerate(splits)] + [t[-1:]]
    )
    idx = np.concatenate([[0], np.cumsum(splits)])
    theta = np.unwrap(robot[:, 2])
    fine = np.stack(
        [
            np.interp(fine_t, t, robot[:, 0]),
            np.interp(fine_t, t, robot[:, 1]),
            np.interp(fine_t, t, theta),
        ],
        axis=1,
    )
    noise = rng.standard_normal((fine_t.size - 1, 2))
    fld = _field(occupancy_map) if occupancy_map is not None else None
    out = _integrate_follower(
        fine_t, fine[None], human0[None], noise[None], _style_arrays([style]), fld
    )
    return out[0, idx]


def _style_arrays(styles: Sequence[FollowerStyle]) -> dict[str, np.ndarray]:
    return {
        f.name: np.array([getattr(s, f.name) for s in styles], dtype=float)
        for f in fields(FollowerStyle)
    }
