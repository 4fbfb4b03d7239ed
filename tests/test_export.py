"""causalnav.export: formats by magic bytes, offline HTML, GIF frame counts, atomic writes."""

from __future__ import annotations

import io
import os
import stat
import xml.etree.ElementTree as ET
import zipfile
from html.parser import HTMLParser

import plotly.graph_objects as go
import pytest
from PIL import Image

from causalnav import _io as export_io
from causalnav import export
from causalnav.exceptions import ConfigError
from causalnav.export import animation as export_animation
from causalnav.export import render as export_render


class _ExternalRefs(HTMLParser):
    """Independent oracle: every src/href in markup that points at the network."""

    def __init__(self):
        super().__init__()
        self.refs = []

    def handle_starttag(self, tag, attrs):
        for name, value in attrs:
            if (
                name in ("src", "href")
                and value
                and value.strip().lower().startswith(("http://", "https://", "//"))
            ):
                self.refs.append((tag, name, value))


def external_refs(html: str) -> list:
    parser = _ExternalRefs()
    parser.feed(html)
    return parser.refs


@pytest.fixture(scope="session")
def kaleido_server():
    """Start the shared kaleido server once for the whole session (the first render)."""
    export.figure_to_bytes(go.Figure(go.Scatter(x=[0, 1], y=[0, 1])), "png", scale=1)
    return export


@pytest.fixture
def fig():
    f = go.Figure(go.Scatter(x=[0, 1, 2], y=[2, 0, 1], mode="lines+markers", name="robot"))
    f.update_layout(width=320, height=240, title="t")
    return f


def animated(n_frames: int = 6, *, repeat_every: int = 2) -> go.Figure:
    """Two traces, a play button and a slider; consecutive frames repeat (k // repeat_every)
    so the GIF writer's merging of identical frames is exercised."""
    f = go.Figure(
        data=[
            go.Scatter(x=[0], y=[0], mode="markers", name="robot"),
            go.Scatter(x=[0, 1], y=[1, 1], mode="lines", name="follower"),
        ],
        layout=dict(
            width=240,
            height=180,
            xaxis=dict(range=[0, 10]),
            yaxis=dict(range=[-1, 2]),
            updatemenus=[
                dict(
                    type="buttons",
                    buttons=[
                        dict(
                            label="Play",
                            method="animate",
                            args=[None, {"frame": {"duration": 200}}],
                        )
                    ],
                )
            ],
            sliders=[
                dict(
                    steps=[
                        dict(method="animate", args=[[str(k)]], label=str(k))
                        for k in range(n_frames)
                    ]
                )
            ],
        ),
    )
    f.frames = [
        go.Frame(name=str(k), data=[go.Scatter(x=[k // repeat_every], y=[0])], traces=[0])
        for k in range(n_frames)
    ]
    return f


# --- figures ------------------------------------------------------------------------------------


def test_formats_are_the_documented_ones():
    assert export.FIGURE_FORMATS == ("png", "svg", "pdf", "html")
    assert export.ANIMATION_FORMATS == ("html", "gif", "mp4")


def test_png_svg_pdf_are_valid(kaleido_server, fig, tmp_path):
    png = export.write_figure(fig, tmp_path / "f.png").read_bytes()
    assert png.startswith(b"\x89PNG\r\n\x1a\n")
    assert Image.open(io.BytesIO(png)).size == (640, 480)  # scale 2 by default
    svg = export.write_figure(fig, tmp_path / "f.svg").read_bytes()
    root = ET.fromstring(svg)
    assert root.tag.endswith("svg")
    pdf = export.write_figure(fig, tmp_path / "F.PDF").read_bytes()  # suffix case-insensitive
    assert pdf.startswith(b"%PDF")


def test_later_exports_reuse_the_one_server(kaleido_server, fig, monkeypatch):
    """(What that saves is measured in benchmarks/export_bench.py, ``png_shared_server``.)"""
    import kaleido

    def no_new_server(*args, **kwargs):  # pragma: no cover - would mean a second browser
        raise AssertionError("a second kaleido server was started")

    monkeypatch.setattr(kaleido, "start_sync_server", no_new_server)
    for _ in range(2):
        assert export.figure_to_bytes(fig, "png", scale=1).startswith(b"\x89PNG")
    assert export_render.server_started()


def test_html_is_self_contained(fig, tmp_path):
    path = export.write_figure(fig, tmp_path / "f.html")
    html = path.read_text(encoding="utf-8")
    assert external_refs(html) == []
    assert export.external_resources(html) == []
    assert "mathjax" not in html.lower().split("<body", 1)[0]  # no MathJax loader in <head>
    assert len(html) > 1_000_000  # plotly.js is inlined
    assert export.figure_to_bytes(fig, "html") == html.encode()  # deterministic


def test_external_resources_catches_cdn_tags():
    page = (
        '<html><head><script src="https://cdn.example/x.js"></script>'
        '<link rel="stylesheet" href="//cdn.example/x.css">'
        '<script>var a = "<a href=\\"https://example.org\\">";</script></head></html>'
    )
    found = export.external_resources(page)
    assert len(found) == 2 and all("cdn.example" in f for f in found)


@pytest.mark.parametrize("bad", ["bmp", ".jpeg", "gif"])
def test_unknown_figure_format(fig, bad, tmp_path):
    with pytest.raises(ConfigError, match="expected one of png, svg, pdf, html"):
        export.figure_to_bytes(fig, bad)
    with pytest.raises(ConfigError, match="unknown figure format"):
        export.write_figure(fig, tmp_path / f"f.{bad.lstrip('.')}")
    assert list(tmp_path.iterdir()) == []


def test_missing_extension_and_bad_scale(fig, tmp_path):
    with pytest.raises(ConfigError, match="no file extension"):
        export.write_figure(fig, tmp_path / "figure")
    with pytest.raises(ConfigError, match="scale"):
        export.figure_to_bytes(fig, "png", scale=0)
    with pytest.raises(ConfigError, match="plotly figure"):
        export.figure_to_bytes(object(), "png")


# --- animations ---------------------------------------------------------------------------------


def test_gif_has_one_frame_per_figure_frame(kaleido_server, tmp_path):
    anim = animated(6, repeat_every=2)  # frames 0,0,1,1,2,2: pairs are pixel-identical
    path = export.write_animation(anim, tmp_path / "a.gif")
    data = path.read_bytes()
    assert data.startswith(b"GIF89a")
    im = Image.open(path)
    assert im.n_frames == len(anim.frames) == 6
    assert im.info["loop"] == 0
    assert im.info["duration"] == 200  # fps from the play button (200 ms per frame)
    assert im.size == (240, 180)


def test_gif_max_frames_keeps_playing_time(kaleido_server):
    anim = animated(6, repeat_every=1)
    im = Image.open(io.BytesIO(export.animation_to_bytes(anim, "gif", fps=10, max_frames=3)))
    assert im.n_frames == 3
    assert im.info["duration"] == 200  # 6 frames at 100 ms shown as 3 frames at 200 ms


def test_mp4_is_an_iso_media_file(kaleido_server, tmp_path):
    data = export.write_animation(animated(4), tmp_path / "a.mp4", fps=5).read_bytes()
    assert data[4:8] == b"ftyp"


def test_animation_html_keeps_frames_offline(tmp_path):
    html = export.write_animation(animated(4), tmp_path / "a.html").read_text(encoding="utf-8")
    assert external_refs(html) == []
    assert '"frames"' in html or "addFrames" in html


def test_animation_errors(fig, tmp_path):
    with pytest.raises(ConfigError, match="no animation frames"):
        export.animation_to_bytes(fig, "gif")
    with pytest.raises(ConfigError, match="expected a number in"):
        export.animation_to_bytes(animated(3), "gif", fps=60)
    with pytest.raises(ConfigError, match="expected one of html, gif, mp4"):
        export.write_animation(animated(3), tmp_path / "a.avi")
    with pytest.raises(ConfigError, match="max_frames"):
        export.animation_frames(animated(5), max_frames=1)
    assert list(tmp_path.iterdir()) == []


def test_animation_frames_apply_updates_like_plotly_js():
    f = go.Figure(
        data=[go.Scatter(x=[0], y=[0], marker=dict(color="red", size=5)), go.Scatter(x=[9], y=[9])],
        layout=dict(title="base", sliders=[dict(steps=[])], updatemenus=[dict(buttons=[])]),
    )
    f.frames = [
        go.Frame(data=[go.Scatter(x=[1], marker=dict(size=7))], traces=[0]),
        go.Frame(data=[go.Scatter(y=[5])], traces=[1], layout=dict(title="second")),
    ]
    states = export.animation_frames(f)
    assert len(states) == 2
    first, second = states
    assert list(first["data"][0]["x"]) == [1] and list(first["data"][0]["y"]) == [0]
    assert first["data"][0]["marker"] == {"color": "red", "size": 7}  # nested merge
    assert "sliders" not in first["layout"] and "updatemenus" not in first["layout"]
    # updates accumulate, as when the animation plays
    assert list(second["data"][0]["x"]) == [1] and list(second["data"][1]["y"]) == [5]
    assert second["layout"]["title"]["text"] == "second"
    assert f.layout.sliders  # the input figure is untouched


def test_mp4_without_ffmpeg_is_a_config_error(monkeypatch):
    import imageio_ffmpeg

    def missing():
        raise RuntimeError("No ffmpeg exe could be found")

    monkeypatch.setattr(imageio_ffmpeg, "get_ffmpeg_exe", missing)
    with pytest.raises(ConfigError, match="ffmpeg"):
        export_animation._mp4_bytes(lambda k: None, 1, 10.0)


def test_missing_browser_is_a_config_error(monkeypatch, tmp_path):
    monkeypatch.setenv("BROWSER_PATH", str(tmp_path / "no-such-chromium"))
    with pytest.raises(ConfigError, match="BROWSER_PATH"):
        export_render._find_browser()


# --- atomic writes ------------------------------------------------------------------------------


def test_failed_replace_leaves_old_file_and_no_temp(fig, tmp_path, monkeypatch):
    target = tmp_path / "f.html"
    target.write_text("old")

    def broken_replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(export_io.os, "replace", broken_replace)
    with pytest.raises(ConfigError, match="No space left on device"):
        export.write_figure(fig, target)
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.html"]


def test_failed_render_writes_nothing(tmp_path, monkeypatch):
    target = tmp_path / "f.png"
    target.write_bytes(b"old")

    def broken_render(*args, **kwargs):
        raise RuntimeError("renderer crashed")

    monkeypatch.setattr(export_render, "figure_to_bytes", broken_render)
    with pytest.raises(RuntimeError, match="renderer crashed"):
        export.write_figure(go.Figure(), target)
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.png"]


def test_unwritable_targets(fig, tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        export.write_figure(fig, tmp_path / "missing" / "f.html")
    with pytest.raises(ConfigError, match="is a directory"):
        export.write_bytes_atomic(tmp_path, b"x")
    if os.geteuid() != 0:  # root ignores directory permissions
        locked = tmp_path / "locked"
        locked.mkdir()
        locked.chmod(0o500)
        try:
            with pytest.raises(ConfigError, match="cannot write"):
                export.write_text_atomic(locked / "a.txt", "x")
            assert list(locked.iterdir()) == []
        finally:
            locked.chmod(0o700)


def test_text_and_bytes_round_trip_and_keep_mode(tmp_path):
    p = export.write_text_atomic(tmp_path / "a.json", '{"π": 1}\n')
    assert p.read_bytes() == '{"π": 1}\n'.encode()
    assert stat.S_IMODE(p.stat().st_mode) == 0o644
    p.chmod(0o600)
    export.write_bytes_atomic(p, b"new")
    assert p.read_bytes() == b"new" and stat.S_IMODE(p.stat().st_mode) == 0o600
    assert sorted(x.name for x in tmp_path.iterdir()) == ["a.json"]


# --- zip ------------------------------------------------------------------------------------------


def test_zip_is_deterministic_and_readable(tmp_path):
    members = {"README.txt": "explanation\n", "figures/dag.svg": b"<svg/>", "trace.json": "[]"}
    a = export.make_zip(members, tmp_path / "a.zip").read_bytes()
    b = export.zip_bytes(dict(members))
    assert a == b
    with zipfile.ZipFile(io.BytesIO(a)) as zf:
        assert zf.namelist() == list(members)
        assert zf.read("figures/dag.svg") == b"<svg/>"
        assert {i.date_time for i in zf.infolist()} == {(1980, 1, 1, 0, 0, 0)}


@pytest.mark.parametrize("name", ["/abs.txt", "../up.txt", "a//b", "a\\b", ""])
def test_zip_rejects_unsafe_names(name, tmp_path):
    with pytest.raises(ConfigError, match="zip member name"):
        export.make_zip({name: b"x"}, tmp_path / "z.zip")
    assert list(tmp_path.iterdir()) == []
