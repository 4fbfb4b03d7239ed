"""Interval helpers of Alg. 1 that are not k-means: how a cluster's members spread, quantile
edges and bins of the continuous variables, and how a value reads in metres or degrees.
Used by :mod:`causalnav.model.discretize` (which re-exports them) and the Λ search.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .features import UNITS

__all__ = [
    "ClusterSpread",
    "quantile_edges",
    "quantile_edges_many",
    "bin_index",
]


@dataclass(frozen=True, eq=False)
class ClusterSpread:
    """How the training members of each cluster spread around its centroid.

    Attributes
    ----------
    counts : ndarray of int, shape (Λ,)
        Training samples assigned to each cluster.
    std, p10, p90 : ndarray of shape (Λ, K + 1)
        Per time step: standard deviation and 10th / 90th percentile of the members, in the
        variable's stored unit (metres or radians). A cluster without members has std 0 and
        percentiles equal to its centroid.
    """

    counts: np.ndarray
    std: np.ndarray
    p10: np.ndarray
    p90: np.ndarray

    def to_dict(self) -> dict:
        return {
            "counts": self.counts.tolist(),
            "std": self.std.tolist(),
            "p10": self.p10.tolist(),
            "p90": self.p90.tolist(),
        }

    @classmethod
    def from_dict(cls, d: Mapping) -> ClusterSpread:
        return cls(
            np.asarray(d["counts"], dtype=np.int64),
            np.asarray(d["std"], float),
            np.asarray(d["p10"], float),
            np.asarray(d["p90"], float),
        )


def quantile_edges(x: np.ndarray, k: int, variable: str) -> tuple[np.ndarray, str]:
    """Equal-count edges ``np.quantile(x, i / k)``; duplicates merged, with a message."""
    return quantile_edges_many(x, (k,), variable)[k]


def quantile_edges_many(x: np.ndarray, ks, variable: str) -> dict[int, tuple[np.ndarray, str]]:
    """:func:`quantile_edges` for every k of ``ks`` from one ``np.quantile`` call (one
    partition of ``x`` instead of one per k; each quantile is computed on its own, so the
    edges are the same floats -- ``tests/test_search_shortcuts.py`` checks)."""
    ks = [int(k) for k in ks]
    qs = [np.arange(k + 1) / k for k in ks]
    raws = np.split(np.quantile(x, np.concatenate(qs)), np.cumsum([len(q) for q in qs])[:-1])
    out = {}
    for k, raw in zip(ks, raws):
        edges = np.unique(raw)
        if len(edges) == 1:
            edges = np.array([edges[0], edges[0]])
        msg = ""
        if len(edges) - 1 < k:
            u = UNITS[variable]
            shown = ", ".join(_fmt(v, u.display_unit, signed=False) for v in u.to_display(raw))
            msg = (
                f"{variable}: {k} quantile bins requested but edges repeat ({shown}) "
                f"because many training values are equal; merged into {len(edges) - 1} "
                f"bin{'s' if len(edges) - 1 != 1 else ''}"
            )
        out[k] = (edges, msg)
    return out


def bin_index(x: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Right-closed bins on the inner edges; outside the training range -> end bins."""
    return np.searchsorted(edges[1:-1], x, side="left").astype(np.int64)


def _num(v: float) -> str:
    return f"{v:g}"


def _fmt(v: float, unit: str, signed: bool) -> str:
    """A value in display units: whole degrees; metres with 2 decimals below 1 m, else 1."""
    digits = 0 if unit == "°" else (2 if abs(v) < 0.995 else 1)
    v = round(float(v), digits) + 0.0  # + 0.0 turns -0.0 into 0.0
    s = f"{v:+.{digits}f}" if signed else f"{v:.{digits}f}"
    return s.replace("-", "\u2212") + ("°" if unit == "°" else f" {unit}")
