"""The report's measures of one counterfactual: proximity, plausibility and the rater's verdict
(docs/counterfactual-quality.md "The metrics")."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from ...exceptions import ConfigError
from ...geometry import wrap_angle
from ...vocabulary import OUTCOMES

if TYPE_CHECKING:  # pragma: no cover
    pass


# --------------------------------------------------------------------------------------------
# Metrics (small, public, hand-checkable)
# --------------------------------------------------------------------------------------------


def trajectory_proximity(original: pd.DataFrame, counterfactual: pd.DataFrame) -> dict:
    """Frame-wise distance between two robot trajectories of the same sample.

    Parameters
    ----------
    original, counterfactual : DataFrame
        Bundle frame format with the same frame times (``t``, ``robot_x``, ``robot_y``,
        ``robot_theta``), as :class:`causalnav.search.trajectory.Counterfactual` holds them.

    Returns
    -------
    dict
        ``mean_displacement_m``, ``max_displacement_m`` (Euclidean robot position
        difference per frame, metres), ``mean_heading_deg``, ``max_heading_deg`` (absolute
        wrapped heading difference per frame, degrees).

    Examples
    --------
    >>> import pandas as pd
    >>> a = pd.DataFrame({"t": [0, 1], "robot_x": [0.0, 0.0], "robot_y": [0.0, 0.0],
    ...                   "robot_theta": [0.0, 0.0]})
    >>> b = a.assign(robot_x=[3.0, 0.0], robot_y=[4.0, 0.0], robot_theta=[0.0, 3.0])
    >>> trajectory_proximity(a, b)["mean_displacement_m"]
    2.5
    """
    if len(original) != len(counterfactual) or not np.allclose(
        original["t"].to_numpy(float), counterfactual["t"].to_numpy(float)
    ):
        raise ConfigError(
            f"trajectory_proximity: the trajectories have {len(original)} and "
            f"{len(counterfactual)} frames or different times; expected the "
            "same frame times (a sample and its counterfactual)."
        )
    dx = counterfactual["robot_x"].to_numpy(float) - original["robot_x"].to_numpy(float)
    dy = counterfactual["robot_y"].to_numpy(float) - original["robot_y"].to_numpy(float)
    disp = np.hypot(dx, dy)
    dth = np.degrees(
        np.abs(
            wrap_angle(
                counterfactual["robot_theta"].to_numpy(float)
                - original["robot_theta"].to_numpy(float)
            )
        )
    )
    return {
        "mean_displacement_m": float(disp.mean()),
        "max_displacement_m": float(disp.max()),
        "mean_heading_deg": float(dth.mean()),
        "max_heading_deg": float(dth.max()),
    }


def parent_log_likelihood(model, variables: Sequence[str]) -> np.ndarray:
    """``log P(variables = x)`` under the fitted network, for every configuration ``x``.

    The marginal of the network's joint distribution over ``variables``: the product of the
    CPDs of the ancestral closure of ``variables`` (every ancestor), summed over the
    ancestors that are not in ``variables``. Descendants sum to one and drop out, so this
    is exact. For the default structure the target's parents are their own ancestral set
    and ``P(x) = P(init) P(rot | init) P(total | init, rot) P(pos | rot, total)``.

    Parameters
    ----------
    model : CausalModel or CBN
        Fitted.
    variables : sequence of str
        Nodes of the network (e.g. ``SearchSpace.variables``).

    Returns
    -------
    ndarray of float, shape ``(card(v) for v in variables)``
        Natural log; ``-inf`` where the model gives probability 0 (an MLE model on a
        configuration whose family counts are zero).
    """
    cbn = getattr(model, "cbn_", model)
    s = cbn.structure_
    variables = tuple(variables)
    unknown = [v for v in variables if v not in s.nodes]
    if unknown:
        raise ConfigError(
            f"parent_log_likelihood: {unknown} are not nodes of the network ({', '.join(s.nodes)})."
        )
    closure, stack = set(), list(variables)
    while stack:
        v = stack.pop()
        if v not in closure:
            closure.add(v)
            stack.extend(s.parents(v))
    order = [v for v in s.nodes if v in closure]
    letters = {v: chr(ord("a") + i) for i, v in enumerate(order)}
    operands, subs = [], []
    for v in order:
        operands.append(np.asarray(cbn.cpds_[v], dtype=float))
        subs.append("".join(letters[x] for x in (v, *s.parents(v))))
    out = "".join(letters[v] for v in variables)
    joint = np.einsum(",".join(subs) + "->" + out, *operands)
    with np.errstate(divide="ignore"):
        return np.log(joint)


def _normal_sf(z: float) -> float:
    return 0.5 * math.erfc(z / math.sqrt(2.0))


def expected_rating(
    rater, frames: pd.DataFrame, outcome: str, occupancy_map=None
) -> tuple[float, float]:
    """The hidden rater's expected 1-5 rating of a trajectory and its P(rated high).

    For the population-average rater (bias 0, sensitivity 1) the latent perception of
    ``outcome`` is ``z + sigma * e`` with ``e`` standard normal (the shared and own noise
    parts together have variance 1), and ``rating = 1 + #{k : latent > thresholds[k]}``.
    So, exactly and without random draws, ``E[rating] = 1 + sum_k Phi((z - t_k) / sigma)``
    and ``P(rating >= 4) = Phi((z - t_3) / sigma)`` (``t_3`` the third cut point).

    Parameters
    ----------
    rater : HiddenRater
    frames : DataFrame
        One trajectory in the bundle frame format.
    outcome : {"competence", "intention"}
    occupancy_map : OccupancyMap, optional
        For the wall cue (the simulator always uses the sample's map).

    Returns
    -------
    (float, float)
        Expected rating in [1, 5] and the probability of a rating >= 4.
    """
    if outcome not in OUTCOMES:
        raise ConfigError(f"outcome={outcome!r}: expected one of {', '.join(OUTCOMES)}.")
    z = getattr(rater.latent(frames, None, occupancy_map), outcome)
    sd = float(rater.noise_sd)
    th = rater.thresholds
    if sd == 0:
        above = [float(z > t) for t in th]
    else:
        above = [_normal_sf((t - z) / sd) for t in th]
    return 1.0 + sum(above), above[2]
