"""The Random-Forest baseline: navigation features and settings (docs/evaluation.md)."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from .metrics import TARGETS

if TYPE_CHECKING:  # pragma: no cover
    from ..data.format import Bundle
    from ..model.features import Features


__all__ = [
    "navigation_features",
]


def _agent_ids(columns: Iterable[str]) -> list[str]:
    ids = []
    for c in columns:
        if c.startswith("agent_") and c.endswith("_x"):
            k = c[len("agent_") : -len("_x")]
            if f"agent_{k}_y" in columns:
                ids.append(k)
    return ids


def navigation_features(
    bundle: Bundle,
    features: Features | None = None,
    *,
    n_steps: int = 8,
    n_pedestrians: int = 3,
    radius: float = 7.2,
) -> pd.DataFrame:
    """Navigation features of the Random-Forest baseline, one row per sample.

    The flattened Tbl. 1 variables (``Features.to_frame``: 3 series x (K + 1) steps and the
    2 scalars), plus raw poses relative to the robot (robot frame: +x ahead, +y left,
    metres; headings relative to the robot's, radians in [-pi, pi)) at each of the K + 1
    grid steps: goal (x, y), follower (x, y, theta) and the ``n_pedestrians`` nearest
    pedestrians within ``radius`` metres (the paper's 7.2 m public space), nearest first
    (x, y, theta, NaN when fewer are present; scikit-learn's forests handle NaN).

    Parameters
    ----------
    bundle : Bundle
    features : Features, optional
        ``compute_features(bundle, n_steps)`` if not given.
    n_steps : int
        K (used when ``features`` is not given).
    n_pedestrians : int
    radius : float, metres

    Returns
    -------
    DataFrame
        Indexed by ``sample_id`` in the bundle's sample order; float columns only.
    """
    from ..geometry import wrap_angle
    from ..model.features import compute_features, resample_segments, unwrap_segments

    if features is None:
        features = compute_features(bundle, n_steps=n_steps)
    base = features.to_frame().drop(columns=["participant_id", *TARGETS], errors="ignore")
    ep = bundle.episodes
    codes, _ = pd.factorize(ep["sample_id"], sort=False)
    if len(codes) and np.any(np.diff(codes) < 0):
        order = np.argsort(codes, kind="stable")
        ep, codes = ep.iloc[order], codes[order]
    starts = np.flatnonzero(np.r_[True, codes[1:] != codes[:-1]])
    agents = _agent_ids(ep.columns)
    cols: list[str | None] = [
        "robot_x",
        "robot_y",
        "robot_theta",
        "goal_x",
        "goal_y",
        "human_x",
        "human_y",
        "human_theta",
    ]
    for k in agents:
        cols += [f"agent_{k}_x", f"agent_{k}_y"]
        cols.append(f"agent_{k}_theta" if f"agent_{k}_theta" in ep.columns else None)
    values = np.column_stack(
        [ep[c].to_numpy(dtype=float) if c is not None else np.full(len(ep), np.nan) for c in cols]
    )
    angular = [i for i, c in enumerate(cols) if c is not None and c.endswith("theta")]
    for i in angular:
        values[:, i] = unwrap_segments(values[:, i], starts)
    grid = np.asarray(features.times, dtype=float)
    g = resample_segments(ep["t"].to_numpy(dtype=float), values, starts, grid)  # (n, G, C)
    rx, ry, rth = g[..., 0], g[..., 1], g[..., 2]
    cos, sin = np.cos(rth), np.sin(rth)

    def to_robot(x, y):
        dx, dy = x - rx, y - ry
        return cos * dx + sin * dy, -sin * dx + cos * dy

    out: dict[str, np.ndarray] = {}
    G = len(grid)

    def put(name, arr):
        for k in range(G):
            out[f"{name}_{k}"] = arr[:, k]

    gx, gy = to_robot(g[..., 3], g[..., 4])
    put("goal_x", gx)
    put("goal_y", gy)
    hx, hy = to_robot(g[..., 5], g[..., 6])
    put("follower_x", hx)
    put("follower_y", hy)
    put("follower_theta", wrap_angle(g[..., 7] - rth))
    n = len(starts)
    if agents:
        ax = g[..., 8::3]
        ay = g[..., 9::3]
        ath = g[..., 10::3]
        dx, dy = ax - rx[..., None], ay - ry[..., None]
        px = cos[..., None] * dx + sin[..., None] * dy
        py = -sin[..., None] * dx + cos[..., None] * dy
        pth = wrap_angle(ath - rth[..., None])
        dist = np.hypot(px, py)
        dist = np.where(np.isfinite(dist) & (dist <= radius), dist, np.inf)
        order = np.argsort(dist, axis=-1, kind="stable")
    for j in range(n_pedestrians):
        if agents and j < len(agents):
            sel = order[..., j : j + 1]
            present = np.isfinite(np.take_along_axis(dist, sel, -1))[..., 0]
            vals = [
                np.where(present, np.take_along_axis(a, sel, -1)[..., 0], np.nan)
                for a in (px, py, pth)
            ]
        else:
            vals = [np.full((n, G), np.nan)] * 3
        put(f"ped{j + 1}_x", vals[0])
        put(f"ped{j + 1}_y", vals[1])
        put(f"ped{j + 1}_theta", vals[2])
    poses = pd.DataFrame(
        out, index=pd.Index(ep["sample_id"].iloc[starts].astype(str).to_numpy(), name="sample_id")
    )
    poses = poses.reindex(base.index)
    return pd.concat([base, poses], axis=1).astype(float)


# --------------------------------------------------------------------------------------------
# Shared preparation
# --------------------------------------------------------------------------------------------

#: Random-Forest settings (docs/evaluation.md "Random-Forest baseline" says why).
RF_PARAMS: Mapping[str, Any] = MappingProxyType(
    {
        "n_estimators": 50,
        "max_features": "sqrt",
        "min_samples_leaf": 3,
        "max_samples": 0.3,
        "random_state": 0,
        "n_jobs": 1,
    }
)
