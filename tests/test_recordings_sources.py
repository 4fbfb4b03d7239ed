"""The other pose sources of a mapping: Odometry, a ROS4HRI body frame, pedsim AgentStates,
receive times, a map folder, goals from the ratings sheet, several bags with --jobs
(causalnav.data.recordings)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from recordings_support import messages_for, write_bag

from causalnav.cli import main
from causalnav.data.bundle import load_bundle
from causalnav.data.maps import OccupancyMap, write_map
from causalnav.data.recordings import import_bags

S = 1_000_000_000
FRAMES = np.arange(0, 8.01, 0.2)


def _odometry(m, ns, x, y, th):
    T = m.T
    pose = T["geometry_msgs/msg/PoseWithCovariance"](
        pose=T["geometry_msgs/msg/Pose"](position=m.point(x, y), orientation=m.quat(th)),
        covariance=np.zeros(36),
    )
    v3 = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
    twist = T["geometry_msgs/msg/TwistWithCovariance"](
        twist=T["geometry_msgs/msg/Twist"](linear=v3, angular=v3), covariance=np.zeros(36)
    )
    return T["nav_msgs/msg/Odometry"](
        header=m.header(ns, "map"), child_frame_id="base_link", pose=pose, twist=twist
    )


def _agents(m, ns, agents):
    """agents: (id, type, x, y, vx, vy); orientation left unset (a zero quaternion)."""
    T = m.T
    zero = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
    forces = T["pedsim_msgs/msg/AgentForce"](
        **{
            f: zero
            for f in (
                "desired_force",
                "obstacle_force",
                "social_force",
                "group_coherence_force",
                "group_gaze_force",
                "group_repulsion_force",
                "random_force",
            )
        }
    )
    states = [
        T["pedsim_msgs/msg/AgentState"](
            header=m.header(ns),
            id=i,
            type=typ,
            social_state="walking",
            pose=T["geometry_msgs/msg/Pose"](
                position=m.point(x, y),
                orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=0.0),
            ),
            twist=T["geometry_msgs/msg/Twist"](
                linear=T["geometry_msgs/msg/Vector3"](x=vx, y=vy, z=0.0), angular=zero
            ),
            forces=forces,
        )
        for i, typ, x, y, vx, vy in agents
    ]
    return T["pedsim_msgs/msg/AgentStates"](header=m.header(ns), agent_states=states)


def _run(fmt="sqlite3", offset_s=50.0):
    """Robot on /odom moving +x, human as TF map -> body_7 moving +y, pedsim agents 3
    (moving -x) and 4 (a robot, type 2). Stamps are 0 (a node that never sets them):
    only receive times carry time."""
    m = messages_for(fmt)
    items = []
    for t in FRAMES:
        ns = round((offset_s + t) * S)
        items.append(("/odom", "nav_msgs/msg/Odometry", ns, _odometry(m, 0, t, 0.0, 0.1)))
        items.append(
            ("/tf", "tf2_msgs/msg/TFMessage", ns, m.tf([(0, "map", "body_7", 2.0, t * 0.5, 1.0)]))
        )
        items.append(
            (
                "/pedsim/agents",
                "pedsim_msgs/msg/AgentStates",
                ns,
                _agents(m, 0, [(3, 0, 5.0 - t, 1.0, -1.0, 0.0), (4, 2, 9.0, 9.0, 0.0, 0.0)]),
            )
        )
    return items


MAPPING = {
    "robot": {"topic": "/odom"},
    "human": {"tf": {"parent": "map", "child": "body_7"}},
    "pedestrians": {"topic": "/pedsim/agents"},
    "goal": {"columns": ["goal_x", "goal_y"]},
    "time": {"source": "receive", "ratings": "relative"},
}


@pytest.fixture
def bag(tmp_path):
    return write_bag(tmp_path / "odom_run", "sqlite3", _run())


def _ratings(path, bag="odom_run", n=1):
    pd.DataFrame(
        [
            {
                "participant_id": "P1",
                "sample_id": f"S{i}",
                "bag": bag,
                "start": 0.0,
                "competence": 5,
                "intention": 1,
                "goal_x": 10.0,
                "goal_y": -1.0,
            }
            for i in range(n)
        ]
    ).to_csv(path, index=False)
    return path


def test_odometry_body_frame_and_agent_states(bag, tmp_path):
    b = import_bags([bag], _ratings(tmp_path / "r.csv"), MAPPING)
    ep = b.episodes
    np.testing.assert_allclose(ep.robot_x, FRAMES, atol=1e-9)
    np.testing.assert_allclose(ep.robot_theta, 0.1, atol=1e-12)
    np.testing.assert_allclose(ep.human_y, FRAMES * 0.5, atol=1e-9)
    np.testing.assert_allclose(ep.human_theta, 1.0, atol=1e-12)
    np.testing.assert_allclose(ep.agent_3_x, 5.0 - FRAMES, atol=1e-9)
    np.testing.assert_allclose(ep.agent_3_theta, math.pi, atol=1e-12)  # from the twist
    assert "agent_4_x" not in ep.columns  # pedsim type 2 is a robot, not a pedestrian
    assert (ep.goal_x == 10.0).all() and (ep.goal_y == -1.0).all()


def test_map_folder(bag, tmp_path):
    grid = np.zeros((20, 30), dtype=int)
    grid[0] = 100
    write_map(OccupancyMap.from_occupancy(grid, 0.5, (-5.0, -5.0)), tmp_path / "lab")
    mapping = {**MAPPING, "map": {"folder": str(tmp_path / "lab")}}
    b = import_bags([bag], _ratings(tmp_path / "r.csv"), mapping, tmp_path / "out")
    assert set(b.episodes.scene_id) == {"lab"}
    assert np.array_equal(
        load_bundle(tmp_path / "out").maps["lab"].occupancy, b.maps["lab"].occupancy
    )


def test_several_bags_in_parallel_equal_one_by_one(tmp_path):
    bags = [write_bag(tmp_path / f"run{i}", "mcap", _run("mcap", 10.0 * i)) for i in (1, 2)]
    rows = []
    for i in (1, 2):
        rows += [
            {
                "participant_id": f"P{i}",
                "sample_id": f"S{i}",
                "bag": f"run{i}",
                "start": 0.0,
                "competence": 4,
                "intention": 2,
                "goal_x": 0.0,
                "goal_y": 0.0,
            }
        ]
    pd.DataFrame(rows).to_csv(tmp_path / "r.csv", index=False)
    (tmp_path / "m.yaml").write_text(__import__("yaml").safe_dump(MAPPING))
    args = [
        "import",
        "bag",
        *map(str, bags),
        "--ratings",
        str(tmp_path / "r.csv"),
        "--mapping",
        str(tmp_path / "m.yaml"),
    ]
    assert main(args + ["--out", str(tmp_path / "one")]) == 0
    assert main(args + ["--out", str(tmp_path / "two"), "--jobs", "2"]) == 0
    a = load_bundle(tmp_path / "one").episodes
    b = load_bundle(tmp_path / "two").episodes
    pd.testing.assert_frame_equal(a, b)
    assert list(a.sample_id.unique()) == ["S1", "S2"]


def test_unset_header_stamps_suggest_receive_times(bag, tmp_path):
    from causalnav.exceptions import CausalNavError

    mapping = {**MAPPING, "time": {"source": "header"}}
    with pytest.raises(CausalNavError) as err:
        import_bags([bag], _ratings(tmp_path / "r.csv"), mapping)
    assert "header stamps are not set. Use time.source: receive" in str(err.value)


def test_bags_on_a_dask_local_cluster_equal_one_by_one(tmp_path):
    pytest.importorskip("distributed")
    bags = [write_bag(tmp_path / f"run{i}", "mcap", _run("mcap", 10.0 * i)) for i in (1, 2)]
    pd.DataFrame(
        [
            {
                "participant_id": f"P{i}",
                "sample_id": f"S{i}",
                "bag": f"run{i}",
                "start": 0.0,
                "competence": 4,
                "intention": 2,
                "goal_x": 0.0,
                "goal_y": 0.0,
            }
            for i in (1, 2)
        ]
    ).to_csv(tmp_path / "r.csv", index=False)
    (tmp_path / "m.yaml").write_text(__import__("yaml").safe_dump(MAPPING))
    args = [
        "import",
        "bag",
        *map(str, bags),
        "--ratings",
        str(tmp_path / "r.csv"),
        "--mapping",
        str(tmp_path / "m.yaml"),
    ]
    assert main(args + ["--out", str(tmp_path / "one")]) == 0
    assert (
        main(args + ["--out", str(tmp_path / "dask"), "--backend", "dask", "--scheduler", "local"])
        == 0
    )
    pd.testing.assert_frame_equal(
        load_bundle(tmp_path / "one").episodes, load_bundle(tmp_path / "dask").episodes
    )


def test_scheduler_without_dask_backend_exit_2(bag, tmp_path, capsys):
    code = main(
        [
            "import",
            "bag",
            str(bag),
            "--ratings",
            str(_ratings(tmp_path / "r.csv")),
            "--mapping",
            str(tmp_path / "r.csv"),
            "--out",
            str(tmp_path / "o"),
            "--scheduler",
            "local",
        ]
    )
    assert code == 2 and "needs --backend dask" in capsys.readouterr().err


def test_predict_timeline_over_a_whole_bag(tmp_path, capsys):
    """predict --timeline BAG --mapping: the bag's run table (frames where robot, human and
    goal are all known) through predict_timeline, windows named after the bag."""
    import yaml

    from causalnav.data.recordings import complete_run, read_run
    from causalnav.model.causal_model import load_model
    from causalnav.model.timeline import predict_timeline

    rng = np.random.default_rng(5)
    m = messages_for("mcap")
    t = np.arange(0.0, 30.0, 0.1)
    items = [
        (
            "/goal_pose",
            "geometry_msgs/msg/PoseStamped",
            round(2.0 * S),
            m.pose_stamped(round(2.0 * S), 4.0, 4.0),
        )
    ]  # the goal comes 2 s in
    for ti in t:
        ns = round((ti + rng.uniform(0, 0.01)) * S)
        items.append(("/odom", "nav_msgs/msg/Odometry", ns, _odometry(m, ns, 0.1 * ti, 0.0, 0.0)))
        items.append(
            (
                "/tf",
                "tf2_msgs/msg/TFMessage",
                ns,
                m.tf([(ns, "map", "body_7", 0.1 * ti - 1.0, 0.2, 0.0)]),
            )
        )
    bag = write_bag(tmp_path / "long", "mcap", sorted(items, key=lambda i: i[2]))
    mapping = {
        "robot": {"topic": "/odom"},
        "human": {"tf": {"parent": "map", "child": "body_7"}},
        "goal": {"topic": "/goal_pose"},
    }
    (tmp_path / "m.yaml").write_text(yaml.safe_dump(mapping))
    model_file = "assets/robot_following_sim.model.json"
    assert (
        main(
            [
                "predict",
                model_file,
                "--timeline",
                str(bag),
                "--mapping",
                str(tmp_path / "m.yaml"),
                "--step",
                "2",
                "--out",
                str(tmp_path / "tl.csv"),
            ]
        )
        == 0
    ), capsys.readouterr().err
    table = pd.read_csv(tmp_path / "tl.csv")
    run = complete_run(read_run(bag, tmp_path / "m.yaml"))
    assert run.t.iloc[0] == pytest.approx(2.0, abs=0.01)  # frames before the goal dropped
    expected = predict_timeline(load_model(model_file), run, step=2.0, run_id="long")
    assert set(table["run"]) == {"long"} and len(table) == len(expected) > 5
    np.testing.assert_allclose(table["p_competence"], expected.p_competence, atol=1e-9)


def test_timeline_refuses_a_bag_with_a_hole(tmp_path, capsys):
    from causalnav.data.recordings import complete_run

    run = pd.DataFrame(
        {
            "t": [0.0, 0.2, 0.4, 0.6],
            **{
                c: [1.0, 1.0, np.nan, 1.0]
                for c in (
                    "robot_x",
                    "robot_y",
                    "robot_theta",
                    "goal_x",
                    "goal_y",
                    "human_x",
                    "human_y",
                    "human_theta",
                )
            },
        }
    )
    from causalnav.exceptions import CausalNavError

    with pytest.raises(CausalNavError, match="1 frame.* between 0.000 s and 0.600 s"):
        complete_run(run)
    assert len(complete_run(run.iloc[:2])) == 2


def test_complete_stretches_splits_a_run_at_its_holes():
    """A run whose streams stop and start again gives one stretch per continuous part; a
    timeline predicts each (``predict --timeline BAG`` names them ``<bag>#k``)."""
    import numpy as np
    import pandas as pd

    from causalnav.data.recordings import complete_stretches
    from causalnav.exceptions import BundleError

    t = np.arange(0, 30.01, 0.2)
    run = pd.DataFrame(
        {
            "t": t,
            "robot_x": t * 0.3,
            "robot_y": 0.0,
            "robot_theta": 0.0,
            "goal_x": 10.0,
            "goal_y": 0.0,
            "human_x": t * 0.3 - 1.0,
            "human_y": 0.0,
            "human_theta": 0.0,
        }
    )
    run.loc[(t > 11.9) & (t < 14.0), "human_x"] = np.nan  # lost the human for 2 s
    run.attrs["bag"] = "run1"
    parts = complete_stretches(run, min_duration_s=8.0)
    assert [p.attrs["stretch"] for p in parts] == [0, 1]
    assert [round(p.attrs["t_offset"], 6) for p in parts] == [0.0, 14.0]
    assert parts[1]["t"].iloc[0] == 0.0 and parts[1]["t"].iloc[-1] == pytest.approx(16.0)
    assert parts[1]["robot_x"].iloc[0] == pytest.approx(14.0 * 0.3)
    assert len(complete_stretches(run, min_duration_s=12.0)) == 1
    with pytest.raises(BundleError, match=r"longest: 16\.000 s of 2 stretch"):
        complete_stretches(run, min_duration_s=20.0)


def test_a_bag_timeline_covers_every_long_enough_stretch():
    import numpy as np
    import pandas as pd

    from causalnav import load_model
    from causalnav.model.timeline import predict_timeline, timeline_of_stretches

    model = load_model("assets/robot_following_sim.model.json")
    t = np.arange(0, 30.01, 0.2)
    run = pd.DataFrame(
        {
            "t": t,
            "robot_x": t * 0.3,
            "robot_y": 0.1 * t,
            "robot_theta": 0.3,
            "goal_x": 10.0,
            "goal_y": 2.0,
            "human_x": t * 0.3 - 1.0,
            "human_y": 0.1 * t - 0.2,
            "human_theta": 0.3,
        }
    )
    run.loc[(t > 11.9) & (t < 14.0), "robot_x"] = np.nan
    run.attrs["bag"] = "run1"
    table = timeline_of_stretches(model, run, step=1.0)
    assert set(table["run"]) == {"run1#0", "run1#1"}
    second = table[table["run"] == "run1#1"]
    assert second["t_start"].min() == pytest.approx(14.0)
    assert second["t_end"].max() <= 30.0 + 1e-9
    # each stretch's windows are exactly the timeline of that stretch on its own
    part = run[t >= 14.0 - 1e-9].reset_index(drop=True)
    part["t"] -= 14.0
    alone = predict_timeline(model, part, step=1.0).to_frame()
    assert np.allclose(second["p_competence"].to_numpy(), alone["p_competence"].to_numpy())
