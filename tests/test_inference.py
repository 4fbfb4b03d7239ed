"""Tests for causalnav.model.inference: exact marginals, posteriors and mutual information.

A two-parent network small enough to work out by hand, then the default model against
pgmpy's VariableElimination (the oracle)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pandas as pd
import pytest
from cf_support import default_assets

from causalnav import ConfigError
from causalnav.model.cbn import CBN
from causalnav.model.inference import marginal, mutual_information, posterior_marginals

POS = "robot_pos_change"


@pytest.fixture(scope="module")
def tiny():
    """P(pos = 0) = 3/4; P(competence = 1 | pos = 0) = 1/3, | pos = 1) = 1; intention:
    1/3 and 1."""
    codes = pd.DataFrame({POS: [0, 0, 0, 1], "competence": [1, 0, 0, 1], "intention": [0, 0, 1, 1]})
    return CBN(f"{POS} -> competence\n{POS} -> intention").fit(
        codes, {POS: 2, "competence": 2, "intention": 2}
    )


def test_marginal_by_hand(tiny):
    np.testing.assert_allclose(marginal(tiny, "competence"), [0.5, 0.5])
    np.testing.assert_allclose(marginal(tiny, [POS, "competence"]), [[0.5, 0.25], [0.0, 0.25]])
    # Bayes by hand: P(pos = 1 | competence = 1) = (1/4) / (1/2)
    np.testing.assert_allclose(marginal(tiny, POS, {"competence": 1}), [0.5, 0.5])


def test_mutual_information_by_hand(tiny):
    mi = mutual_information(tiny, "competence")
    expected = 0.5 * math.log2(4 / 3) + 0.25 * math.log2(2 / 3) + 0.25 * 1.0
    assert mi.bits[POS] == pytest.approx(expected, abs=1e-12)
    assert mi.target_entropy == pytest.approx(1.0)
    assert mi.ranked()[0][0] == POS


def test_posterior_marginals_one_hot_for_evidence(tiny):
    post = posterior_marginals(tiny, {POS: 0})
    np.testing.assert_allclose(post[POS], [1.0, 0.0])
    np.testing.assert_allclose(post["competence"], [2 / 3, 1 / 3])


def test_bad_queries_name_the_problem(tiny):
    with pytest.raises(ConfigError, match="not a node"):
        marginal(tiny, "competence", {"speed": 1})
    with pytest.raises(ConfigError, match="0..1"):
        marginal(tiny, "competence", {POS: 5})
    with pytest.raises(ConfigError, match="not observed"):
        marginal(tiny, POS, {POS: 0})


def test_default_model_equals_pgmpy_variable_elimination():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        from pgmpy.inference import VariableElimination
    bundle, model = default_assets()
    ve = VariableElimination(model.cbn_.to_pgmpy())
    codes = model.encode(bundle).iloc[:5]
    for _, row in codes.iterrows():
        ev = {
            v: int(row[v])
            for v in (
                "robot_pos_change",
                "robot_rotation_change",
                "total_robot_rotation",
                "initial_robot_rotation",
            )
        }
        for q in ("competence", "human_pos_change"):
            want = ve.query([q], evidence=ev, show_progress=False).values
            np.testing.assert_allclose(marginal(model, q, ev), want, atol=1e-12)
    joint = ve.query(["robot_pos_change", "competence"], show_progress=False)
    np.testing.assert_allclose(
        marginal(model, ["robot_pos_change", "competence"]), joint.values, atol=1e-12
    )
    mi = mutual_information(model, "intention")
    assert all(0 <= b <= mi.target_entropy + 1e-12 for b in mi.bits.values())
