"""The anchors beside the two search modes: DiCE (optional, random and genetic) and the
What-If Tool's nearest counterfactual."""

from __future__ import annotations

import contextlib
import io
import math
import random
import warnings
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from ...geometry import wrap_angle
from ...search.realisable import BEHAVIOUR_VARIABLES

if TYPE_CHECKING:  # pragma: no cover
    from ...search.bfs import SearchSpace

from .outcomes import _POS, _ROT

# --------------------------------------------------------------------------------------------
# DiCE (optional)
# --------------------------------------------------------------------------------------------


def dice_available() -> bool:
    """True when ``dice-ml`` can be imported (a development dependency)."""
    try:
        import dice_ml  # noqa: F401
    except ImportError:
        return False
    return True


class _ParentModel:
    """``predict_proba`` over parent-interval rows: ``P(target = 1 | parents)`` of the CBN."""

    def __init__(self, space: SearchSpace, targets: tuple[str, ...]):
        self.variables = list(space.variables)
        self.card = np.asarray(space.cardinality)
        self.table = np.min([space.probability[t] for t in targets], axis=0)

    def predict_proba(self, X) -> np.ndarray:
        if hasattr(X, "columns"):  # DiCE calls this ~10^3 times per sample with one row:
            # positional access when the columns are already in order (pandas' label
            # indexing costs ~4 ms a call)
            X = X.to_numpy() if list(X.columns) == self.variables else X[self.variables]
        a = np.asarray(X, dtype=float)
        idx = np.clip(np.rint(a).astype(int), 0, self.card - 1)
        p = self.table[tuple(idx.T)]
        return np.stack([1.0 - p, p], axis=1)

    def predict(self, X) -> np.ndarray:
        return (self.predict_proba(X)[:, 1] >= 0.5).astype(int)


@contextlib.contextmanager
def _seeded_globals(seed: int):
    """DiCE's genetic method draws from the global ``random``/``numpy`` RNGs: seed them for
    the call and put their states back afterwards (the caller's RNG is left as it was)."""
    np_state, py_state = np.random.get_state(), random.getstate()
    np.random.seed(seed)
    random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(np_state)
        random.setstate(py_state)


class _Dice:
    def __init__(
        self, space, targets, train_codes: pd.DataFrame, total_cfs: int, random_state: int
    ):
        import dice_ml

        self.space, self.total_cfs, self.seed = space, int(total_cfs), int(random_state)
        self.model = _ParentModel(space, targets)
        self.vary = [v for v in BEHAVIOUR_VARIABLES if v in space.variables]
        df = train_codes[list(space.variables)].astype(int).copy()
        df["_high"] = (train_codes[list(targets)] == 1).all(axis=1).astype(int).to_numpy()
        with _quiet():
            data = dice_ml.Data(
                dataframe=df, continuous_features=list(space.variables), outcome_name="_high"
            )
            m = dice_ml.Model(model=self.model, backend="sklearn")
            self.explainers = {
                meth: dice_ml.Dice(data, m, method=meth) for meth in ("random", "genetic")
            }

    def best_in_reach(self, state: tuple[int, ...]) -> float:
        """The highest P(target) over the states DiCE may reach from ``state``."""
        idx = tuple(
            slice(None) if v in self.vary else int(x) for v, x in zip(self.space.variables, state)
        )
        return float(np.max(self.model.table[idx]))

    def propose(
        self, method: str, state: tuple[int, ...], epsilon: float
    ) -> tuple[list[tuple[int, ...]], str]:
        """DiCE's proposed parent states (DiCE order), only those with P > epsilon."""
        # DiCE's genetic initialisation draws random points of the varied subspace until it
        # has a population that reaches the threshold, and never stops when none does: check
        # the (small) subspace first, exactly, and answer for DiCE.
        if self.best_in_reach(state) < epsilon:
            return [], (
                f"no state DiCE may reach (behaviour variables varied, the rest held) "
                f"has P >= {epsilon:g}"
            )
        query = pd.DataFrame([dict(zip(self.space.variables, map(int, state)))])
        kwargs = dict(
            total_CFs=self.total_cfs,
            desired_class=1,
            features_to_vary=self.vary,
            stopping_threshold=float(epsilon),
            verbose=False,
        )
        if method == "random":
            kwargs["random_seed"] = self.seed
        try:
            with _quiet(), _seeded_globals(self.seed):
                r = self.explainers[method].generate_counterfactuals(query, **kwargs)
        except Exception as err:  # DiCE raises its own exception class when it finds none
            if "No counterfactuals found" in str(err):
                return [], "DiCE found no counterfactual"
            raise
        cfs = r.cf_examples_list[0].final_cfs_df
        if cfs is None or not len(cfs):
            return [], "DiCE found no counterfactual"
        a = np.rint(cfs[list(self.space.variables)].to_numpy(float)).astype(int)
        a = np.clip(a, 0, np.asarray(self.space.cardinality) - 1)
        p = self.model.predict_proba(a)[:, 1]
        keep = [tuple(int(x) for x in row) for row, q in zip(a, p) if q > epsilon]
        return keep, "" if keep else f"no DiCE proposal has P > {epsilon:g}"


@contextlib.contextmanager
def _quiet():
    """Silence DiCE's progress bar (stderr) and warnings for one call."""
    with (
        warnings.catch_warnings(),
        contextlib.redirect_stderr(io.StringIO()),
        contextlib.redirect_stdout(io.StringIO()),
    ):
        warnings.simplefilter("ignore")
        yield


# --------------------------------------------------------------------------------------------
# What-If Tool's nearest counterfactual
# --------------------------------------------------------------------------------------------


def _canonical(frames: pd.DataFrame, grid: np.ndarray) -> np.ndarray:
    """Robot (x, y, heading) on ``grid`` (s from the first frame) in the start's goal frame.

    Origin at the robot's start, x toward the goal at t = 0, mirrored so the start
    misalignment lies on the positive side: trajectories from different scenes become
    comparable, and a mirror image (same Tbl. 1 features) is no different.
    """
    t = frames["t"].to_numpy(float)
    t = t - t[0]
    x, y = frames["robot_x"].to_numpy(float), frames["robot_y"].to_numpy(float)
    th = np.unwrap(frames["robot_theta"].to_numpy(float))
    gx, gy = float(frames["goal_x"].iloc[0]), float(frames["goal_y"].iloc[0])
    b0 = math.atan2(gy - y[0], gx - x[0])
    side = 1.0 if wrap_angle(np.array([b0 - th[0]]))[0] >= 0 else -1.0
    c, s = math.cos(b0), math.sin(b0)
    dx, dy = x - x[0], y - y[0]
    u, v = c * dx + s * dy, -s * dx + c * dy
    h = side * (th - b0)
    return np.stack(
        [np.interp(grid, t, u), np.interp(grid, t, -side * v), np.interp(grid, t, h)], axis=-1
    )


class _Nearest:
    """The What-If Tool's nearest counterfactual over the model's training samples."""

    def __init__(self, model, bundle, codes: pd.DataFrame, targets: tuple[str, ...]):
        train = codes.index[np.asarray(model.split_of(list(codes.index))) == "train"]
        rated = codes.loc[train]
        high = rated[(rated[list(targets)] == 1).all(axis=1)]
        rate = bundle.frame_rate
        step = 1.0 / rate if math.isfinite(rate) and rate > 0 else 0.2
        self.grid = np.arange(0.0, bundle.meta.window_s + 1e-9, step)
        self.ids = list(high.index)
        self.behaviours = [(int(high.at[s, _POS]), int(high.at[s, _ROT])) for s in self.ids]
        self.poses = (
            np.stack([_canonical(bundle.sample(s), self.grid) for s in self.ids])
            if self.ids
            else np.zeros((0, len(self.grid), 3))
        )

    def nearest(self, frames: pd.DataFrame) -> tuple[tuple[int, int] | None, int, str]:
        """(behaviour, number of distinct behaviours tied at the minimum, training id)."""
        if not self.ids:
            return None, 0, ""
        q = _canonical(frames, self.grid)
        disp = np.hypot(*(self.poses[..., :2] - q[None, :, :2]).transpose(2, 0, 1)).mean(1)
        head = np.abs(wrap_angle(self.poses[..., 2] - q[None, :, 2])).mean(1)
        order = np.lexsort((np.arange(len(disp)), head, disp))
        best = order[0]
        tied = np.flatnonzero(np.isclose(disp, disp[best], rtol=0, atol=1e-9))
        return (self.behaviours[best], len({self.behaviours[i] for i in tied}), self.ids[best])
