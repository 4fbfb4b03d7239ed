"""``python -m causalnav import``: bags and tables in, exit 2 with every problem for bad
input and nothing written (causalnav.cli.recordings)."""

from __future__ import annotations

import copy
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from recordings_support import MAPPING, messages_for, ratings_frame, window_messages, write_bag

from causalnav.cli import VERB_ORDER, main
from causalnav.data.bundle import load_bundle

ROOT = Path(__file__).resolve().parents[1]
RECORDED = ROOT.parent / "shared" / "real" / "rosbag2_recorded"


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cli")
    e = load_bundle("assets/robot_following_sim").episodes
    sub = e[e.sample_id.isin(e.sample_id.unique()[:4])].reset_index(drop=True)
    items = window_messages(sub, messages_for("ros1"), np.random.default_rng(2))
    bag = write_bag(folder / "run.bag", "ros1", items)
    ratings_frame(sub, "run.bag").to_csv(folder / "r.csv", index=False)
    mapping = copy.deepcopy(MAPPING)
    mapping.pop("map")
    (folder / "m.yaml").write_text(yaml.safe_dump(mapping))
    return folder, bag, sub


def test_import_is_a_verb_after_validate():
    assert VERB_ORDER.index("import") == VERB_ORDER.index("validate") + 1


def test_import_choices_are_the_vocabulary():
    from causalnav import vocabulary as v
    from causalnav.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "verb").choices["import"]
    choices = {
        (a.option_strings[0] if a.option_strings else a.dest): tuple(a.choices)
        for a in sub._actions
        if a.choices
    }
    assert choices == {
        "source": v.RECORDING_SOURCES,
        "--table-format": v.TABLE_FORMATS,
        "--backend": v.BACKENDS,
    }


def test_import_bag_writes_a_valid_bundle(made, tmp_path, capsys):
    folder, bag, sub = made
    out = tmp_path / "b"
    code = main(
        [
            "import",
            "bag",
            str(bag),
            "--ratings",
            str(folder / "r.csv"),
            "--mapping",
            str(folder / "m.yaml"),
            "--out",
            str(out),
        ]
    )
    assert code == 0, capsys.readouterr().err
    assert load_bundle(out).sample_ids == tuple(sub.sample_id.unique()) or list(
        load_bundle(out).sample_ids
    ) == list(sub.sample_id.unique())
    assert "wrote" in capsys.readouterr().out


def test_bad_input_exits_2_with_every_problem_and_writes_nothing(made, tmp_path, capsys):
    folder, bag, _ = made
    doc = yaml.safe_load((folder / "m.yaml").read_text())
    doc["goal"] = {"topic": "/goal_pose"}
    doc["humna"] = doc.pop("human")
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(doc))
    out = tmp_path / "b"
    code = main(
        [
            "import",
            "bag",
            str(bag),
            "--ratings",
            str(folder / "r.csv"),
            "--mapping",
            str(tmp_path / "bad.yaml"),
            "--out",
            str(out),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2
    assert "Did you mean 'human'?" in err and "missing section 'human'" in err
    assert "Traceback" not in err and not out.exists()
    r = pd.read_csv(folder / "r.csv")
    r.loc[0, "competence"] = 6
    r.to_csv(tmp_path / "r.csv", index=False)
    doc["human"] = doc.pop("humna")
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(doc))
    code = main(
        [
            "import",
            "bag",
            str(bag),
            "--ratings",
            str(tmp_path / "r.csv"),
            "--mapping",
            str(tmp_path / "bad.yaml"),
            "--out",
            str(out),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and "rating 6 is outside the scale" in err
    assert "Traceback" not in err and not out.exists()
    r.loc[0, "competence"] = 3
    r.to_csv(tmp_path / "r.csv", index=False)
    code = main(
        [
            "import",
            "bag",
            str(bag),
            "--ratings",
            str(tmp_path / "r.csv"),
            "--mapping",
            str(tmp_path / "bad.yaml"),
            "--out",
            str(out),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and "topic /goal_pose is not in the recording" in err
    assert not out.exists()


def test_missing_options_exit_2(made, capsys):
    _, bag, _ = made
    assert main(["import", "bag", str(bag)]) == 2
    assert "--ratings and --mapping and --out are required" in capsys.readouterr().err


@pytest.mark.skipif(not RECORDED.is_dir(), reason=f"{RECORDED} is absent")
def test_list_reads_recorder_bags_and_refuses_service_events(capsys):
    assert main(["import", "bag", str(RECORDED / "mcap_cdr_test"), "--list"]) == 0
    out = capsys.readouterr().out
    assert "/test_topic" in out and "test_msgs/msg/BasicTypes" in out
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "causalnav",
            "import",
            "bag",
            str(RECORDED / "mcap_bag_with_topics_and_service_events"),
            "--list",
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert proc.returncode == 2
    assert "rosbags cannot parse" in proc.stderr and "Traceback" not in proc.stderr


def test_import_table(made, tmp_path, capsys):
    _, _, sub = made
    s = sub[sub.sample_id == sub.sample_id.iloc[0]]
    rows = [(r.t, "7", r.robot_x, r.robot_y) for r in s.itertuples()] + [
        (r.t, "9", r.human_x, r.human_y) for r in s.itertuples()
    ]
    pd.DataFrame(rows, columns=["t", "id", "x", "y"]).to_csv(tmp_path / "t.csv", index=False)
    pd.DataFrame(
        [
            {
                "participant_id": "P",
                "sample_id": "S",
                "start": 0.0,
                "competence": 4,
                "intention": 2,
                "gx": 1.0,
                "gy": 2.0,
            }
        ]
    ).to_csv(tmp_path / "r.csv", index=False)
    (tmp_path / "m.yaml").write_text(
        yaml.safe_dump({"robot": {"id": 7}, "human": {"id": 9}, "goal": {"columns": ["gx", "gy"]}})
    )
    code = main(
        [
            "import",
            "table",
            str(tmp_path / "t.csv"),
            "--ratings",
            str(tmp_path / "r.csv"),
            "--mapping",
            str(tmp_path / "m.yaml"),
            "--out",
            str(tmp_path / "b"),
        ]
    )
    assert code == 0, capsys.readouterr().err
    ep = load_bundle(tmp_path / "b").episodes
    np.testing.assert_allclose(ep.robot_x, s.robot_x, atol=1e-9)
    # no theta column: the heading of the motion from the previous frame (docs rule 2),
    # the first frame taking the first step's (rule 3) and a frame without motion the last
    dx, dy = np.diff(s.human_x.to_numpy()), np.diff(s.human_y.to_numpy())
    moved = np.hypot(dx, dy) >= 1e-6
    expected = np.arctan2(dy, dx)
    got = ep.human_theta.to_numpy()
    diff = np.abs((got[1:][moved] - expected[moved] + np.pi) % (2 * np.pi) - np.pi)
    assert moved.sum() > 20 and diff.max() < 1e-9
