"""Tests for the top-down animation in causalnav.figures (original vs counterfactual)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from cf_support import SEAN_MAP, geometry_bundle, small_world

from causalnav import ConfigError
from causalnav.data.maps import read_map
from causalnav.figures import COLORS, topdown_animation
from causalnav.search.synthesis import synthesize

POS = "robot_pos_change"


@pytest.fixture(scope="module")
def sim_cf():
    bundle, model = small_world()
    return synthesize(model, bundle, bundle.sample_ids[3], {POS: 0})


@pytest.fixture(scope="module")
def shelf_cf():
    """A counterfactual that drives through a shelf of the real SEAN map."""
    _, model = small_world()
    m = read_map(SEAN_MAP)
    b = geometry_bundle(
        {"shelf": dict(start=(5.0, 26.5), goal=(5.0, 36.0), theta0_deg=20, scene_id="sean")},
        maps={"sean": m},
    )
    return synthesize(model, b, "shelf", {POS: 0})


def traces(fig, panel=None):
    return {(t.meta, t.name): t for t in fig.data if panel is None or t.meta == panel}


def test_one_frame_per_bundle_frame_with_slider_and_buttons(sim_cf):
    fig = topdown_animation(sim_cf)
    n = len(sim_cf.frames)
    assert len(fig.frames) == n == 41
    assert [f.name for f in fig.frames] == [str(k) for k in range(n)]
    steps = fig.layout.sliders[0].steps
    assert len(steps) == n and steps[0].label == "0.0" and steps[-1].label == "8.0"
    assert [list(s.args[0]) for s in steps] == [[str(k)] for k in range(n)]
    labels = [b.label for b in fig.layout.updatemenus[0].buttons]
    assert any("Play" in lab for lab in labels) and any("Pause" in lab for lab in labels)
    play = fig.layout.updatemenus[0].buttons[0]
    assert play.args[1]["frame"]["duration"] == pytest.approx(200.0)  # 5 Hz, real time


def test_traces_named_coloured_and_in_both_panels(sim_cf):
    fig = topdown_animation(sim_cf)
    t = traces(fig)
    for panel in ("original", "counterfactual"):
        for role in ("goal", "robot", "robot trail", "follower", "follower trail", "pedestrians"):
            assert (panel, role) in t, (panel, role)
        assert t[(panel, "robot")].marker.color == COLORS["robot"]
        assert t[(panel, "follower")].marker.color == COLORS["follower"]
        assert t[(panel, "pedestrians")].marker.color == COLORS["pedestrian"]
        assert t[(panel, "goal")].fillcolor == COLORS["goal"]
    # the world view's map: one layout image per panel, below the traces, in data units
    images = [im for im in fig.layout.images if im.name == "map"]
    assert [(im.xref, im.yref) for im in images] == [("x", "y"), ("x2", "y2")]
    assert all(
        im.layer == "below" and im.source.startswith("data:image/png;base64,") for im in images
    )
    # the original panel shows the original robot, the other the counterfactual one
    assert t[("original", "robot")].x[0] == pytest.approx(sim_cf.original.robot_x.iloc[0])
    assert t[("original", "robot")].xaxis == "x" and t[("counterfactual", "robot")].xaxis == "x2"
    last = fig.frames[-1]
    robot_i = [
        i for i, tr in enumerate(fig.data) if tr.meta == "counterfactual" and tr.name == "robot"
    ][0]
    data = dict(zip(last.traces, last.data))
    assert data[robot_i].x[0] == pytest.approx(sim_cf.frames.robot_x.iloc[-1])


def test_world_view_shares_one_square_scale_and_keeps_the_map_static(sim_cf):
    fig = topdown_animation(sim_cf, view="world")
    xr, yr = fig.layout.xaxis.range, fig.layout.yaxis.range
    assert tuple(fig.layout.xaxis2.range) == tuple(xr)
    assert tuple(fig.layout.yaxis2.range) == tuple(yr)
    assert xr[1] - xr[0] == pytest.approx(yr[1] - yr[0])
    assert fig.layout.xaxis.scaleanchor == "y" and fig.layout.xaxis2.scaleanchor == "y2"
    for df in (sim_cf.original, sim_cf.frames):
        for c, r in (("robot_x", xr), ("robot_y", yr), ("human_x", xr), ("goal_y", yr)):
            assert r[0] <= df[c].min() and df[c].max() <= r[1]
    # the map is a layout image: no frame can drop it (a heatmap left out of the frames
    # vanished during Play in the browser)
    assert not [tr for tr in fig.data if tr.name == "map"]
    assert [im.name for im in fig.layout.images] == ["map", "map"]
    assert all(not f.layout.to_plotly_json() for f in fig.frames)
    assert fig.layout.xaxis.title.text == "x (m)"


def test_robot_view_keeps_the_robot_centred_facing_up(sim_cf):
    fig = topdown_animation(sim_cf, view="robot")
    robot_i = [i for i, tr in enumerate(fig.data) if tr.name == "robot"]
    for f in fig.frames[::10]:
        data = dict(zip(f.traces, f.data))
        for i in robot_i:
            assert data[i].x[0] == pytest.approx(0, abs=1e-9)
            assert data[i].y[0] == pytest.approx(0, abs=1e-9)
            assert data[i].marker.angle[0] == pytest.approx(0, abs=1e-9)
    assert tuple(fig.layout.xaxis.range) == (-4.5, 4.5)
    assert "ahead" in fig.layout.yaxis.title.text
    # the map moves with the robot: it is in every frame, a light crop (36 x 36 cells)
    map_i = [i for i, tr in enumerate(fig.data) if tr.name == "map"]
    assert set(map_i) <= set(fig.frames[5].traces)
    z = np.asarray(fig.data[map_i[0]].z, dtype=float)
    assert z.shape == (36, 36)


def test_ticks_are_given_as_values_and_texts(sim_cf):
    """A fixed layout: ticks on a 1-2-5 step ~80 px apart, as tick values and plotly's
    texts (no trailing zeros, a true minus sign), the same on every panel."""
    robot = topdown_animation(sim_cf, view="robot").layout
    assert robot.xaxis.tickmode == "array" and robot.xaxis.automargin is False
    assert list(robot.xaxis.tickvals) == [-4, -2, 0, 2, 4]
    assert list(robot.xaxis.ticktext) == ["−4", "−2", "0", "2", "4"]
    assert list(robot.yaxis2.ticktext) == list(robot.yaxis.ticktext)
    world = topdown_animation(sim_cf, view="world").layout
    for ax in (world.xaxis, world.yaxis):
        values = np.asarray(ax.tickvals)
        step = values[1] - values[0]
        assert np.allclose(np.diff(values), step) and len(values) >= 3
        assert step / 10 ** np.floor(np.log10(step)) in (1, 2, 5)
        assert ax.range[0] <= values[0] and values[-1] <= ax.range[1]
        assert list(ax.ticktext) == [f"{v:g}".replace("-", "−") for v in values]


def test_robot_view_transform_of_the_follower(sim_cf):
    fig = topdown_animation(sim_cf, view="robot")
    k = 20
    f = dict(zip(fig.frames[k].traces, fig.frames[k].data))
    i = [
        j for j, tr in enumerate(fig.data) if tr.meta == "counterfactual" and tr.name == "follower"
    ][0]
    r = sim_cf.frames.iloc[k]
    dx, dy = r.human_x - r.robot_x, r.human_y - r.robot_y
    ahead = dx * math.cos(r.robot_theta) + dy * math.sin(r.robot_theta)
    right = dx * math.sin(r.robot_theta) - dy * math.cos(r.robot_theta)
    assert f[i].x[0] == pytest.approx(right) and f[i].y[0] == pytest.approx(ahead)


def test_frames_stay_light(sim_cf):
    for view in ("world", "robot"):
        fig = topdown_animation(sim_cf, view=view)
        for f in fig.frames[::8]:
            n = sum(np.asarray(d.z).size if d.type == "heatmap" else len(d.x or ()) for d in f.data)
            assert n < 4000, (view, n)


def test_collision_flag_annotated_and_marked(shelf_cf):
    fig = topdown_animation(shelf_cf)
    t = traces(fig, "counterfactual")
    assert ("counterfactual", "collision") in t
    assert t[("counterfactual", "collision")].marker.color == "#d62728"
    assert ("original", "collision") not in traces(fig)
    assert any("occupied map cell" in (a.text or "") for a in fig.layout.annotations)
    # the real map is drawn: both occupied (black) and free (white) pixels in the image
    import base64
    import io

    from PIL import Image

    im = fig.layout.images[0]
    png = Image.open(io.BytesIO(base64.b64decode(im.source.split(",", 1)[1])))
    colours = {c for _, c in png.convert("RGB").getcolors(1 << 16)}
    assert (255, 255, 255) in colours and min(sum(c) for c in colours) < 100


def test_overlay_and_no_map(sim_cf):
    fig = topdown_animation(sim_cf, layout="overlay", occupancy_map=False)
    names = {t.name for t in fig.data}
    assert {"original robot", "counterfactual robot", "follower"} <= names
    assert "map" not in names and all(t.meta == "overlay" for t in fig.data)
    assert not fig.layout.images
    assert len(fig.frames) == 41 and "xaxis2" not in fig.layout.to_plotly_json()


def test_bad_view_or_layout(sim_cf):
    with pytest.raises(ConfigError, match="view"):
        topdown_animation(sim_cf, view="sky")
    with pytest.raises(ConfigError, match="layout"):
        topdown_animation(sim_cf, layout="grid")
