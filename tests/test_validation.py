"""The parameter checks of causalnav/_validation.py, the shared vocabulary, and how the CLI
turns a library message (parameter names) into one that names its options."""

from __future__ import annotations

import argparse
import pickle
import re
from pathlib import Path

import numpy as np
import pytest

from causalnav import vocabulary
from causalnav._validation import (
    Problems,
    check_choice,
    check_epsilon,
    check_int,
    check_interval,
    check_min_support,
)
from causalnav.exceptions import ConfigError

ROOT = Path(__file__).resolve().parents[1]


# --- the validators ------------------------------------------------------------------------


@pytest.mark.parametrize("value", [0.5, 1e-9, np.float32(0.25), 0.999])
def test_check_interval_accepts_inside(value):
    assert check_interval("epsilon", value, 0, 1) == pytest.approx(float(value))


@pytest.mark.parametrize("value", [0, 1, -0.1, 1.5, float("nan"), float("inf"), True, "0.5", None])
def test_check_interval_refuses_outside_and_non_numbers(value):
    with pytest.raises(
        ConfigError,
        match=r"epsilon=.*: expected a number strictly between "
        r"0 and 1\.",
    ) as err:
        check_interval("epsilon", value, 0, 1)
    assert err.value.params == ("epsilon",)


@pytest.mark.parametrize(
    "closed, low_ok, high_ok, text",
    [
        ("neither", False, False, "strictly between 0 and 1"),
        ("left", True, False, "in [0, 1)"),
        ("right", False, True, "in (0, 1]"),
        ("both", True, True, "in [0, 1]"),
    ],
)
def test_check_interval_bounds(closed, low_ok, high_ok, text):
    for value, ok in ((0, low_ok), (1, high_ok)):
        if ok:
            assert check_interval("x", value, 0, 1, closed=closed) == value
        else:
            with pytest.raises(ConfigError, match=re.escape(text)):
                check_interval("x", value, 0, 1, closed=closed)
    with pytest.raises(ConfigError, match=re.escape("a number > 0")):
        check_interval("x", 0, low=0)
    with pytest.raises(ConfigError, match="a positive number"):
        check_interval("x", -1, low=0, expected="a positive number")


def test_check_int():
    assert check_int("n", np.int64(3), low=1) == 3 and type(check_int("n", 3)) is int
    for bad in (0, 2.0, True, "3", None):
        with pytest.raises(ConfigError, match=r"n=.*: expected an int >= 1\."):
            check_int("n", bad, low=1)
    with pytest.raises(ConfigError, match=r"expected an int in 2\.\.5"):
        check_int("k", 6, low=2, high=5)
    with pytest.raises(ConfigError, match=r"\(e\.g\. 10\)"):
        check_int("n_init", 0, low=1, hint="e.g. 10")


def test_check_choice_needs_the_same_type():
    assert check_choice("mode", "paper", vocabulary.MODES) == "paper"
    for bad in ("Paper", "", None, 1, ("paper",)):
        with pytest.raises(ConfigError, match=r"mode=.*: expected one of realisable, paper"):
            check_choice("mode", bad, vocabulary.MODES)
    assert check_choice("baseline", None, (None, "rf")) is None


def test_thresholds_say_what_they_mean():
    assert check_epsilon(0.9) == 0.9 and check_min_support(5) == 5
    with pytest.raises(ConfigError, match="success is P > epsilon"):
        check_epsilon(1)
    with pytest.raises(ConfigError, match=r"min_support=-1: expected an int >= 0"):
        check_min_support(-1)


def test_problems_collects_every_failure_and_their_parameters():
    p = Problems("cannot explain")
    assert p.check(check_epsilon, 0.5) == 0.5 and not p
    p.check(check_epsilon, 2)
    p.check(check_min_support, -1)
    with pytest.raises(ConfigError) as err:
        p.raise_if_any()
    text = str(err.value)
    assert text.startswith("cannot explain:\n  - epsilon=2") and "\n  - min_support=-1" in text
    assert err.value.params == ("epsilon", "min_support")
    Problems("nothing wrong").raise_if_any()  # no problem, no error


def test_config_error_params_survive_pickling():
    """joblib workers send errors back pickled: the parameter names travel with them."""
    err = pickle.loads(pickle.dumps(ConfigError("n_jobs=0: ...", params=("n_jobs",))))
    assert str(err) == "n_jobs=0: ..." and err.params == ("n_jobs",)
    assert ConfigError("plain").params == ()


# --- messages fit where they are read --------------------------------------------------------


def _cli_options() -> set[str]:
    from causalnav.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return {
        o
        for p in sub.choices.values()
        for a in p._actions
        for o in a.option_strings
        if o.startswith("--") and o != "--help"
    }


def test_library_messages_name_no_command_line_option():
    """Library error text speaks of parameters; only causalnav/cli/ names its options."""
    options = _cli_options()
    assert {"--epsilon", "--test-size", "--jobs"} <= options
    found = []
    for path in sorted((ROOT / "causalnav").rglob("*.py")):
        if "cli" in path.relative_to(ROOT).parts:
            continue
        text = path.read_text(encoding="utf-8")
        for m in re.finditer(
            r"raise \w+(?:Error|Problem)\((?:[^()]|\([^()]*\))*\)", text, flags=re.S
        ):
            named = {o for o in re.findall(r"--[a-z][a-z-]*", m.group(0)) if o in options}
            if named:
                found.append(f"{path.relative_to(ROOT)}: {sorted(named)} in {m.group(0)[:100]!r}")
    assert not found, "\n".join(found)


def test_cli_hint_names_the_option_of_a_library_parameter():
    from causalnav.cli._common import option_hint

    p = argparse.ArgumentParser()
    p.add_argument("--epsilon")
    p.add_argument("--seed")
    p.add_argument("--jobs")
    assert option_hint(("epsilon", "random_state", "n_jobs", "epsilon"), p) == (
        "hint: epsilon is --epsilon, random_state is --seed, n_jobs is --jobs on the command line"
    )
    assert option_hint(("bins_of_nothing",), p) is None
    assert option_hint((), p) is None


# --- one vocabulary --------------------------------------------------------------------------


def _choices(verb: str) -> dict[str, tuple]:
    from causalnav.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return {
        a.option_strings[-1]: tuple(a.choices)
        for a in sub.choices[verb]._actions
        if a.choices and a.option_strings
    }


def test_cli_choices_are_the_vocabulary():
    v = vocabulary
    assert _choices("train") == {"--estimator": v.ESTIMATORS}
    # explain and render: --target is any outcome of the model (checked against it)
    assert _choices("explain") == {
        "--mode": v.MODES,
        "--view": v.VIEWS,
        "--follower": v.FOLLOWER_MODES,
        "--formats": (*v.FIGURE_FORMATS, "none"),
        "--feasibility": v.FEASIBILITY_CHECKS,
    }
    assert _choices("evaluate") == {
        "--protocol": (*v.PROTOCOLS, v.COUNTERFACTUAL_PROTOCOL, v.STRUCTURE_PROTOCOL),
        "--baseline": (*v.BASELINES, "none"),
        "--grid": v.GRID_NAMES,
        "--estimator": v.ESTIMATORS,
        "--backend": v.BACKENDS,
        "--zero-division": v.ZERO_DIVISION,
        "--target": v.EXPLAIN_TARGETS,
        "--anchors": (*v.ANCHORS, "none"),
        "--feasibility": v.FEASIBILITY_CHECKS,
    }
    assert _choices("study") == {
        "--follower": v.FOLLOWER_MODES,
        "--mode": v.MODES,
        "--random-effects": v.RANDOM_EFFECTS,
        "--feasibility": v.FEASIBILITY_CHECKS,
    }
    assert _choices("export") == {"--format": v.MODEL_FORMATS}
    assert _choices("render") == {
        "--mode": v.MODES,
        "--view": v.VIEWS,
        "--layout": v.LAYOUTS,
        "--follower": v.FOLLOWER_MODES,
        "--feasibility": v.FEASIBILITY_CHECKS,
    }


def test_the_library_uses_the_vocabulary():
    """Where a module keeps its own name for a vocabulary tuple, it is the same tuple."""
    from causalnav.cli.model import _EXPORT_DEFAULT_EXT, _EXPORT_EXTENSIONS
    from causalnav.cli.search import _RENDER_FORMATS
    from causalnav.evaluation import cf_quality, cv, grid, metrics, study
    from causalnav.export import animation, render
    from causalnav.figures import topdown
    from causalnav.search import bfs, synthesis

    v = vocabulary
    assert tuple(grid.GRIDS) == v.GRID_NAMES
    assert metrics.ZERO_DIVISION is v.ZERO_DIVISION and metrics.TARGETS is v.OUTCOMES
    assert cv.BACKENDS is v.BACKENDS and study.RANDOM_EFFECTS is v.RANDOM_EFFECTS
    assert topdown.TOPDOWN_VIEWS is v.VIEWS and topdown.TOPDOWN_LAYOUTS is v.LAYOUTS
    assert synthesis.ROTATION_RULES is v.ROTATION_RULES and bfs.TARGETS is v.OUTCOMES
    assert v.BUNDLE_VIEWS == v.VIEWS
    # export/ keeps its own tuples for now: the same words
    assert render.FIGURE_FORMATS == v.FIGURE_FORMATS
    assert animation.ANIMATION_FORMATS == v.ANIMATION_FORMATS
    assert animation.FRAME_RENDERERS is v.FRAME_RENDERERS
    assert cf_quality.ANCHORS is v.ANCHORS and cf_quality.CF_TARGETS is v.EXPLAIN_TARGETS
    assert set(_EXPORT_EXTENSIONS.values()) == set(v.MODEL_FORMATS)
    assert set(_EXPORT_DEFAULT_EXT) | {"json"} == set(v.MODEL_FORMATS)
    assert set(_RENDER_FORMATS) == set(v.ANIMATION_FORMATS) | set(v.FIGURE_FORMATS)
