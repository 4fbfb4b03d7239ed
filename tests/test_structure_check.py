"""Does the data agree with the DAG? causalnav.model.learn and causalnav.evaluation.structure.

Known answers come from data sampled (pgmpy's BayesianModelSampling) from a sparse 7-node BN
with 3 states per node whose CPDs put 0.6 on one state chosen by the parents (so every edge
carries a dependency) and 0.2 on each other state.
"""

from __future__ import annotations

import itertools
import warnings

import networkx as nx
import numpy as np
import pandas as pd
import pytest

from causalnav.evaluation.structure import (
    IndependenceTest,
    StructureReport,
    bootstrap_strength,
    check_structure,
    compare_edges,
    g_test,
)
from causalnav.evaluation.structure import (
    test_independencies as run_independence_tests,  # not collected by pytest
)
from causalnav.model.learn import implied_independencies, learn_edges, tiers_of
from causalnav.model.structure import DEFAULT_STRUCTURE, Structure

EDGES = [("a", "b"), ("a", "c"), ("b", "d"), ("c", "d"), ("d", "e"), ("f", "e"), ("e", "g")]
NODES = tuple("abcdefg")
CARD = {n: 3 for n in NODES}
KNOWN = Structure(tuple(EDGES), outcomes=("g",), variables=NODES)


def _known_bn():
    from pgmpy.factors.discrete import TabularCPD
    from pgmpy.models import DiscreteBayesianNetwork

    model = DiscreteBayesianNetwork(EDGES)
    for node in NODES:
        parents = [u for u, v in EDGES if v == node]
        columns = []
        for conf in itertools.product(range(3), repeat=len(parents)):
            if not conf:
                columns.append([0.3, 0.3, 0.4])
                continue
            column = np.full(3, 0.2)
            column[(sum(conf) + len(conf) // 2) // len(conf)] = 0.6  # rounded mean of parents
            columns.append(column)
        model.add_cpds(
            TabularCPD(
                node,
                3,
                np.array(columns).T,
                evidence=parents or None,
                evidence_card=[3] * len(parents) or None,
            )
        )
    model.check_model()
    return model


@pytest.fixture(scope="module")
def samples():
    """20 data sets of 3,000 samples, seeds 0..19."""
    from pgmpy.sampling import BayesianModelSampling

    sampler = BayesianModelSampling(_known_bn())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return [
            sampler.forward_sample(size=3000, seed=seed, show_progress=False)[list(NODES)].astype(
                np.int64
            )
            for seed in range(20)
        ]


# --- known answers ---------------------------------------------------------------------------


@pytest.mark.parametrize("method", ["hc_bic", "hc_bdeu"])
def test_hill_climbing_recovers_the_sparse_skeleton(samples, method):
    for data in samples[:5]:
        comparison = compare_edges(EDGES, learn_edges(data, method), method)
        assert comparison.skeleton_shd <= 2, comparison


def test_ci_tests_reject_no_implied_independence_in_17_of_20_seeds(samples):
    statements = implied_independencies(KNOWN)
    assert len(statements) > 10
    clean = [
        not any(t.rejected for t in run_independence_tests(d, statements, CARD, alpha=0.05))
        for d in samples
    ]
    assert sum(clean) >= 17, clean
    # small tables: no test here is flagged as under-sampled
    assert all(t.warning is None for t in run_independence_tests(samples[0], statements, CARD))


def test_a_deleted_generating_edge_is_flagged(samples):
    """Without b -> d the DAG claims d ⊥ b | c; the data rejects exactly that dependency."""
    deleted = Structure(
        tuple(e for e in EDGES if e != ("b", "d")), outcomes=("g",), variables=NODES
    )
    statements = implied_independencies(deleted)
    assert ("d", "b", ("c",)) in statements
    for data in samples[:5]:
        tests = run_independence_tests(data, statements, CARD, alpha=0.05)
        flagged = [t for t in tests if t.rejected]
        assert any({t.x, t.y} == {"b", "d"} for t in flagged), flagged


# --- the pieces ------------------------------------------------------------------------------


def test_implied_independencies_are_d_separations_and_local_markov():
    for structure in (KNOWN, DEFAULT_STRUCTURE):
        g = nx.DiGraph(list(structure.edges))
        statements = implied_independencies(structure)
        for x, y, z in statements:
            assert set(z) == set(structure.parents(x))
            assert y not in nx.descendants(g, x) and y not in z
            assert nx.is_d_separator(g, {x}, {y}, set(z))
        # every non-adjacent non-descendant of every node is covered once (either way round)
        pairs = {frozenset((x, y)) for x, y, _ in statements}
        for x in structure.nodes:
            for y in set(structure.nodes) - nx.descendants(g, x) - {x} - set(structure.parents(x)):
                assert frozenset((x, y)) in pairs


def test_default_dag_implies_the_five_missing_edges_once_each():
    statements = implied_independencies(DEFAULT_STRUCTURE)
    assert {frozenset((x, y)) for x, y, _ in statements} == {
        frozenset(p)
        for p in [
            ("robot_pos_change", "initial_robot_rotation"),
            ("competence", "intention"),
            ("human_pos_change", "initial_robot_rotation"),
            ("human_pos_change", "robot_rotation_change"),
            ("human_pos_change", "total_robot_rotation"),
        ]
    }
    assert len(statements) == 5


def test_g_test_equals_scipy_per_stratum_sum():
    from scipy.stats import chi2, chi2_contingency

    rng = np.random.default_rng(3)
    n = 600
    z = rng.integers(0, 3, size=(n, 1))
    x = (z[:, 0] + rng.integers(0, 2, n)) % 3
    y = rng.integers(0, 4, n)
    g, dof, p = g_test(x, y, z, (3, 4, 3))
    expected_g, expected_dof = 0.0, 0
    for s in range(3):
        table = pd.crosstab(x[z[:, 0] == s], y[z[:, 0] == s]).to_numpy()
        stat, _, d, _ = chi2_contingency(table, correction=False, lambda_="log-likelihood")
        expected_g, expected_dof = expected_g + stat, expected_dof + d
    assert g == pytest.approx(expected_g, rel=1e-10)
    assert dof == expected_dof
    assert p == pytest.approx(chi2.sf(expected_g, expected_dof), rel=1e-10)


def test_g_test_matches_pgmpy_gsq_on_full_strata():
    from pgmpy.ci_tests import GSq

    rng = np.random.default_rng(5)
    df = pd.DataFrame(
        {"x": rng.integers(0, 3, 900), "y": rng.integers(0, 3, 900), "z": rng.integers(0, 3, 900)}
    )
    df["y"] = (df["y"] + (rng.random(900) < 0.3) * df["x"]) % 3
    ours = g_test(df["x"].to_numpy(), df["y"].to_numpy(), df[["z"]].to_numpy(), (3, 3, 3))
    ref = GSq(df)
    stat, p = ref.run_test("x", "y", ["z"])
    assert ours[0] == pytest.approx(stat, rel=1e-9) and ours[1] == ref.dof_
    assert ours[2] == pytest.approx(p, rel=1e-9)


def test_too_few_samples_gets_a_warning_not_a_silent_p_value():
    rng = np.random.default_rng(0)
    df = pd.DataFrame(
        {"x": rng.integers(0, 4, 40), "y": rng.integers(0, 10, 40), "z": rng.integers(0, 11, 40)}
    )
    (t,) = run_independence_tests(df, [("x", "y", ("z",))], {"x": 4, "y": 10, "z": 11})
    assert t.warning.startswith("n = 40 for a 4 × 10 × 11 table")
    # a stratum-by-stratum table with no 2 x 2 part has no test at all
    one = pd.DataFrame({"x": [0, 1, 0, 1], "y": [0, 0, 1, 1], "z": [0, 1, 2, 3]})
    (t,) = run_independence_tests(one, [("x", "y", ("z",))], {"x": 2, "y": 2, "z": 4})
    assert t.dof == 0 and np.isnan(t.p_value) and not t.rejected
    assert "no test" in t.warning


def test_benjamini_hochberg_adjusts_across_statements():
    rng = np.random.default_rng(1)
    n = 500
    a = rng.integers(0, 2, n)
    df = pd.DataFrame(
        {
            "a": a,
            "b": (a + (rng.random(n) < 0.1)) % 2,
            "c": rng.integers(0, 2, n),
            "d": rng.integers(0, 2, n),
        }
    )
    tests = run_independence_tests(
        df, [("a", "b", ()), ("c", "d", ()), ("a", "c", ())], {k: 2 for k in "abcd"}
    )
    from scipy.stats import false_discovery_control

    ps = np.array([t.p_value for t in tests])
    assert [t.p_adjusted for t in tests] == pytest.approx(false_discovery_control(ps, method="bh"))
    assert [t.rejected for t in tests] == [True, False, False]


def test_compare_edges_counts_each_kind():
    c = compare_edges([("a", "b"), ("b", "c"), ("c", "d")], [("a", "b"), ("c", "b"), ("a", "d")])
    assert c.agreed == (("a", "b"),) and c.reversed == (("c", "b"),)
    assert c.missing == (("c", "d"),) and c.extra == (("a", "d"),)
    assert (c.shd, c.skeleton_shd) == (3, 2)


def test_tiers_of_the_default_dag_and_no_learned_edge_points_back(samples):
    tiers = tiers_of(DEFAULT_STRUCTURE)
    assert tiers == (
        (
            "robot_rotation_change",
            "total_robot_rotation",
            "initial_robot_rotation",
            "robot_pos_change",
        ),
        ("competence", "intention"),
        ("human_pos_change",),
    )
    # on the known data, put g (a descendant of everything) first: nothing may enter g's tier
    order = [("g",), ("a", "b", "c", "d", "e", "f")]
    rank = {n: i for i, t in enumerate(order) for n in t}
    for method in ("hc_bic", "hc_bdeu", "pc"):
        edges = learn_edges(samples[0], method, tiers=order)
        assert edges and all(rank[u] <= rank[v] for u, v in edges), (method, edges)


def test_bootstrap_same_seed_same_strength_whatever_the_jobs(samples):
    data = samples[0].iloc[:800]
    # 20 resamples = 2 batches of 10: with --jobs 2 they run in two worker processes
    one = bootstrap_strength(data, expert=EDGES, n_bootstrap=20, n_jobs=1, random_state=7)
    two = bootstrap_strength(data, expert=EDGES, n_bootstrap=20, n_jobs=2, random_state=7)
    assert one == two
    assert {frozenset((s.a, s.b)) for s in one if s.expert} == {frozenset(e) for e in EDGES}
    assert all(0.0 <= s.strength <= 1.0 and s.strength * 20 == round(s.strength * 20) for s in one)
    assert any(0.0 < s.forward < 1.0 for s in one)  # directions vary: the tie-break matters


# --- the whole report ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def sim_bundle():
    from causalnav.data.simulate import simulate_bundle

    return simulate_bundle(6, 40, random_state=0)


@pytest.fixture(scope="module")
def report(sim_bundle):
    return check_structure(sim_bundle, n_bootstrap=3, test_size=20, n_init=1, progress=False)


def test_report_has_every_part_and_round_trips(report):
    assert report.n_train == 240 - 20
    assert len(report.tests) == 5
    assert [c.method for c in report.learned] == ["hc_bic", "hc_bdeu", "pc"]
    assert list(report.f1)[0] == "expert"
    assert set(report.f1) - {"expert"} == {c.method for c in report.learned if c.usable}
    for d in report.f1.values():
        assert set(d) == {"competence", "intention"}
        assert all(0.0 <= v["mean"] <= 1.0 for v in d.values())
    again = StructureReport.from_dict(report.to_dict())
    assert again.to_dict() == report.to_dict()
    assert again.to_markdown() == report.to_markdown()
    text = report.to_markdown()
    for heading in (
        "## Implied independencies",
        "## Learned structures",
        "## Edge strength",
        "## Prediction",
    ):
        assert heading in text
    # the statement's "|" is escaped, so every table row has the header's column count
    rows = [line for line in text.splitlines() if line.startswith("| ") and "⊥" in line]
    assert rows and all(line.replace("\\|", "").count("|") == 8 for line in rows)


def test_independence_test_dict_keeps_nan():
    t = IndependenceTest(
        "x",
        "y",
        ("z",),
        float("nan"),
        0,
        float("nan"),
        float("nan"),
        False,
        4,
        (2, 2, 4),
        "n = 4 ...",
    )
    again = IndependenceTest.from_dict(t.to_dict())
    assert np.isnan(again.p_value) and again.warning == t.warning and again.table == t.table


def test_cli_structure_writes_json_and_markdown(sim_bundle, tmp_path, capsys):
    from causalnav.cli import main
    from causalnav.data.bundle import write_bundle

    folder = write_bundle(sim_bundle, tmp_path / "sim")
    out, md = tmp_path / "s.json", tmp_path / "s.md"
    # --bootstrap 0 skips the strength; the held-out 120 of the default leave 120 to learn on
    assert (
        main(
            [
                "evaluate",
                str(folder),
                "--protocol",
                "structure",
                "--bootstrap",
                "0",
                "--out",
                str(out),
                "--markdown",
                str(md),
            ]
        )
        == 0
    )
    report = StructureReport.from_json(out)
    assert report.n_bootstrap == 0 and report.strength == ()
    assert md.read_text(encoding="utf-8").startswith("# Does the data agree with the DAG?")


@pytest.mark.parametrize(
    "extra, words",
    [
        (["--bootstrap", "-1"], "--bootstrap -1"),
        (["--csv", "x.csv"], "--csv"),
        (["--jobs", "0"], "--jobs 0"),
    ],
)
def test_cli_structure_bad_input_exits_2_naming_it(sim_bundle, tmp_path, capsys, extra, words):
    from causalnav.cli import main

    code = main(
        [
            "evaluate",
            str(tmp_path / "none"),
            "--protocol",
            "structure",
            "--out",
            str(tmp_path / "s.json"),
            *extra,
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and words in err and "Traceback" not in err


def test_cli_bootstrap_outside_structure_exits_2(tmp_path, capsys):
    from causalnav.cli import main

    code = main(
        ["evaluate", str(tmp_path / "none"), "--bootstrap", "5", "--out", str(tmp_path / "s.json")]
    )
    assert code == 2 and "--protocol structure" in capsys.readouterr().err


def test_lopo_structures_first_equals_evaluate_lopo(sim_bundle):
    """The shared-folds path scores the first structure exactly as evaluate_lopo does."""
    from causalnav.evaluation.cv import evaluate_lopo, lopo_structures

    sparse = Structure.from_text("robot_pos_change -> competence, intention, human_pos_change")
    scores = lopo_structures(
        sim_bundle, {"expert": DEFAULT_STRUCTURE, "sparse": sparse}, n_init=1, progress=False
    )
    for structure, name in ((DEFAULT_STRUCTURE, "expert"), (sparse, "sparse")):
        ref = evaluate_lopo(
            sim_bundle, baseline=None, structure=structure, n_init=1, progress=False
        )
        for target in ("competence", "intention"):
            ours, theirs = scores[name][target], ref.scores[(target, "cbn")]
            assert np.array_equal(ours.proba, theirs.proba)
            assert ours.summary["f1"].mean == theirs.summary["f1"].mean


def test_lopo_structures_refuses_reserved_names(sim_bundle):
    from causalnav.evaluation.cv import lopo_structures
    from causalnav.exceptions import ConfigError

    with pytest.raises(ConfigError, match="reserved"):
        lopo_structures(sim_bundle, {"expert": DEFAULT_STRUCTURE, "rf": DEFAULT_STRUCTURE})


def test_the_stored_default_report_matches_its_markdown_and_reads_back(root):
    """assets/robot_following_sim.structure.{json,md} come from one run of the command."""
    path = root / "assets" / "robot_following_sim.structure.json"
    report = StructureReport.from_json(path)
    assert report.to_dict() == StructureReport.from_dict(report.to_dict()).to_dict()
    md = path.with_suffix(".md").read_text(encoding="utf-8")
    assert md == report.to_markdown() + "\n"
    assert report.n_bootstrap == 200 and report.structure == DEFAULT_STRUCTURE.edges


@pytest.mark.slow
def test_the_stored_default_report_is_what_the_code_computes(root):
    """Recomputed here (serially: --jobs does not change the result), timing aside."""
    from causalnav import load_bundle

    stored = StructureReport.from_json(root / "assets" / "robot_following_sim.structure.json")
    fresh = check_structure(
        load_bundle(root / "assets" / "robot_following_sim"),
        n_bootstrap=stored.n_bootstrap,
        n_jobs=1,
        progress=False,
    )
    a, b = stored.to_dict(), fresh.to_dict()
    for d in (a, b):
        d.pop("timing")
        d["config"].pop("n_jobs")
        d["config"].pop("machine")
    assert a == b


def test_cli_structure_checks_the_dag_of_a_structure_file(sim_bundle, tmp_path):
    from causalnav.cli import main
    from causalnav.data.bundle import write_bundle

    folder = write_bundle(sim_bundle, tmp_path / "sim")
    dag = tmp_path / "dag.txt"
    dag.write_text(
        "robot_pos_change, total_robot_rotation -> competence, intention\n"
        "robot_pos_change -> human_pos_change\n",
        encoding="utf-8",
    )
    out = tmp_path / "s.json"
    assert (
        main(
            [
                "evaluate",
                str(folder),
                "--protocol",
                "structure",
                "--structure",
                str(dag),
                "--bootstrap",
                "2",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    report = StructureReport.from_json(out)
    expected = Structure.from_text(dag.read_text(encoding="utf-8"))
    assert report.structure == expected.edges
    assert [t.statement for t in report.tests] == [
        IndependenceTest(x, y, z, 0, 0, 0, 0, False, 0, ()).statement
        for x, y, z in implied_independencies(expected)
    ]


@pytest.mark.parametrize(
    "text, words",
    [
        ("surprise -> competence\n", "unknown variable(s) 'surprise'"),
        ("robot_pos_change -> competence\n", "outcome 'intention' has no parents"),
        ("robot_pos_change competence\n", "is not an edge line"),
    ],
)
def test_cli_structure_file_errors_exit_2_naming_them(tmp_path, capsys, text, words):
    from causalnav.cli import main

    dag = tmp_path / "dag.txt"
    dag.write_text(text, encoding="utf-8")
    code = main(
        [
            "evaluate",
            str(tmp_path / "none"),
            "--protocol",
            "structure",
            "--structure",
            str(dag),
            "--out",
            str(tmp_path / "s.json"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and words in err and "Traceback" not in err


def test_cli_structure_file_with_another_protocol_exits_2(tmp_path, capsys):
    from causalnav.cli import main

    code = main(
        [
            "evaluate",
            str(tmp_path / "none"),
            "--structure",
            str(tmp_path / "d.txt"),
            "--out",
            str(tmp_path / "s.json"),
        ]
    )
    assert code == 2 and "--structure: used by --protocol structure only" in capsys.readouterr().err
