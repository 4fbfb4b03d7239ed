"""causalnav.model.protocol.FittedModel: the shipped model satisfies it, at run time
(``isinstance``, members present) and for mypy (signatures); an object missing a member
does not."""

from __future__ import annotations

import textwrap
from pathlib import Path
from types import MappingProxyType

import numpy as np
import pytest

from causalnav.model.causal_model import CausalModel, load_model
from causalnav.model.protocol import FittedModel

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "assets" / "robot_following_sim.model.json"


class _Complete:
    """Every member FittedModel names (untyped: isinstance looks at presence only)."""

    n_steps = 8
    discretizer_ = None
    cardinality_ = MappingProxyType({"competence": 2})
    outcomes_ = ("competence", "intention")

    def parents(self, target):
        return ()

    def probability_table(self, target):
        return np.zeros(())

    def support_table(self, variables):
        return np.zeros(())

    def encode(self, data):
        raise NotImplementedError

    def predict_proba(self, data, target):
        return np.zeros(1)

    def split_of(self, sample_ids):
        return np.array(["unseen"])


MEMBERS = (
    "n_steps",
    "discretizer_",
    "cardinality_",
    "outcomes_",
    "parents",
    "probability_table",
    "support_table",
    "encode",
    "predict_proba",
    "split_of",
)


@pytest.fixture(scope="module")
def model():
    return load_model(MODEL)


def test_members_are_what_the_callers_use():
    assert {k for k in vars(FittedModel) if not k.startswith("_")} == set(MEMBERS)


def test_loaded_model_is_a_fitted_model(model):
    assert isinstance(model, FittedModel)


def test_unfitted_model_is_not():
    # its learned attributes (discretizer_, cardinality_, ...) do not exist before fit
    assert not isinstance(CausalModel(), FittedModel)


def test_object_with_every_member_is_one():
    assert isinstance(_Complete(), FittedModel)


@pytest.mark.parametrize("name", MEMBERS)
def test_object_missing_a_member_is_not(name):
    members = {k: v for k, v in vars(_Complete).items() if not k.startswith("__") and k != name}
    assert not isinstance(type(f"No_{name}", (), members)(), FittedModel)


@pytest.mark.slow
def test_mypy_checks_the_signatures(tmp_path):
    """mypy accepts a CausalModel where a FittedModel is expected; it refuses a CBN (no
    discretizer, no encode, ...) and an object whose every member is there but encode
    takes no data (which isinstance cannot tell)."""
    api = pytest.importorskip("mypy.api")
    snippet = tmp_path / "use_protocol.py"
    snippet.write_text(
        textwrap.dedent("""\
        from typing import Any, Iterable, Mapping, NoReturn, Sequence

        from causalnav.model.causal_model import CausalModel
        from causalnav.model.cbn import CBN
        from causalnav.model.discretize import Discretizer
        from causalnav.model.features import Features
        from causalnav.model.protocol import FittedModel


        class WrongEncode:
            n_steps: int = 8
            discretizer_: Discretizer = Discretizer()
            cardinality_: Mapping[str, int] = {}
            outcomes_: tuple[str, ...] = ()

            def parents(self, target: str) -> NoReturn: raise NotImplementedError
            def probability_table(self, target: str) -> NoReturn: raise NotImplementedError
            def support_table(self, variables: Sequence[str]) -> NoReturn: raise ValueError
            def encode(self) -> Any: raise NotImplementedError
            def predict_proba(self, data: Features, target: str) -> NoReturn: raise ValueError
            def split_of(self, sample_ids: Iterable[str]) -> NoReturn: raise ValueError


        def shipped(model: CausalModel) -> FittedModel:
            return model


        def estimator(cbn: CBN) -> FittedModel:
            return cbn  # line 29


        def wrong(obj: WrongEncode) -> FittedModel:
            return obj  # line 33
        """)
    )
    out, err, _ = api.run(
        [
            "--config-file",
            str(ROOT / "pyproject.toml"),
            "--follow-imports",
            "silent",
            "--cache-dir",
            str(tmp_path / "cache"),
            "--no-error-summary",
            str(snippet),
        ]
    )
    errors = [line for line in out.splitlines() if ": error:" in line]
    assert [line.split(":")[1] for line in errors] == ["29", "33"], out + err
    assert all('expected "FittedModel"' in line for line in errors), out
    assert "def encode(self, data: Features)" in out, out  # the one conflicting member
