"""The explanation bundle (causalnav.export.explanation_bundle), the CLI verbs that write
files (explain --bundle-out, render, export) and their bad input, on the default assets."""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
import shlex
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from causalnav import (
    ConfigError,
    explain_sample,
    export,
    figures,
    load_bundle,
    load_model,
    synthesize,
)
from causalnav.cli import main

ROOT = Path(__file__).resolve().parents[1]
MODEL = str(ROOT / "assets" / "robot_following_sim.model.json")
BUNDLE = str(ROOT / "assets" / "robot_following_sim")
EPS, M = 0.8, 2
GIF_FRAMES = 3  # fewer than the 41 frames: the README must say so and the command repeat it
FIGURES = (
    "dag",
    "cpd_competence",
    "search",
    "clusters_robot_pos_change",
    "clusters_robot_rotation_change",
)


@pytest.fixture(scope="module")
def assets():
    return load_model(MODEL), load_bundle(BUNDLE)


@pytest.fixture(scope="module")
def sample(assets):
    """The first held-out sample the search solves at ε = 0.8, m = 2."""
    model, bundle = assets
    for sid in model.test_ids_:
        if explain_sample(model, bundle, sid, epsilon=EPS, min_support=M).status == "solved":
            return sid
    pytest.fail("no held-out sample is solved at ε = 0.8, m = 2")


@pytest.fixture(scope="module")
def built(assets, sample):
    model, bundle = assets
    return export.explanation_bundle(
        model, bundle, sample, epsilon=EPS, min_support=M, gif_max_frames=GIF_FRAMES
    )


@pytest.fixture(scope="module")
def members(built):
    with zipfile.ZipFile(io.BytesIO(built)) as zf:
        return {name: zf.read(name) for name in zf.namelist()}


def run(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def listing(folder: Path) -> list[str]:
    return sorted(os.listdir(folder))


# --- the bundle ------------------------------------------------------------------------------


def test_zip_is_valid_with_the_documented_members(built, members):
    with zipfile.ZipFile(io.BytesIO(built)) as zf:
        assert zf.testzip() is None
        assert {i.date_time for i in zf.infolist()} == {(1980, 1, 1, 0, 0, 0)}
    expected = [
        "README.md",
        "explain.json",
        "model.json",
        "model.bif",
        "model.bifxml",
        "counterfactual.csv",
        "plan.csv",
        "plan.mcap",
        "animation.html",
        "animation.gif",
    ]
    expected += [f"figures/{f}.png" for f in FIGURES]  # one PNG each unless asked
    assert list(members) == expected
    assert all(members[f"figures/{f}.png"][:8] == b"\x89PNG\r\n\x1a\n" for f in FIGURES)
    # small: one plotly.js (animation.html), not one per figure
    assert len(built) < 3_500_000, len(built)


def test_png_figures_drawn_by_chromium_at_twice_their_size(assets, sample, members):
    """Every figure PNG is kaleido's (Chromium's), RGBA with the transparent paper, at
    scale 2; the README says what their pixels depend on."""
    model, bundle = assets
    exp = explain_sample(model, bundle, sample, epsilon=EPS, min_support=M)
    figs = export.bundle_figures(model, exp)
    assert tuple(figs) == FIGURES
    again = export.figures_to_bytes([(fig, "png") for fig in figs.values()])
    for (name, fig), png in zip(figs.items(), again):
        layout = fig.to_dict()["layout"]
        size = (2 * (layout.get("width") or 700), 2 * (layout.get("height") or 500))
        with Image.open(io.BytesIO(members[f"figures/{name}.png"])) as im:
            im.load()  # the whole file decodes
            assert (im.format, im.mode, im.size) == ("PNG", "RGBA", size)
            assert im.getextrema()[3] == (0, 255)  # transparent paper, opaque marks
        assert members[f"figures/{name}.png"] == png  # kaleido's, byte for byte
    readme = members["README.md"].decode()
    assert "the PNG and PDF figures (drawn by Chromium) on Chromium and its fonts" in readme
    assert "--renderer" not in readme and "drawn by Pillow" not in readme


def test_without_chromium_the_bundle_says_how_to_build_it(
    assets, sample, monkeypatch, capsys, tmp_path
):
    """No browser: a ConfigError naming figure_formats (the CLI: exit 2 and --formats, no
    traceback); figures as HTML or none need no browser."""
    from causalnav.export import render

    render._stop_server()  # (the next test that renders starts it again)
    monkeypatch.setenv("BROWSER_PATH", str(tmp_path / "no-such-chromium"))
    model, bundle = assets
    options = dict(epsilon=EPS, min_support=M, include_gif=False)
    with pytest.raises(
        ConfigError,
        match=r"BROWSER_PATH.*png figures need it; "
        r"figure_formats=\('html',\)",
    ) as err:
        export.explanation_bundle(model, bundle, sample, **options)
    assert err.value.params == ("figure_formats",)
    code, _, stderr = run(
        capsys,
        "explain",
        MODEL,
        BUNDLE,
        "--sample",
        sample,
        "--epsilon",
        EPS,
        "--min-support",
        M,
        "--no-gif",
        "--bundle-out",
        tmp_path / "b.zip",
    )
    assert code == 2 and "Traceback" not in stderr, stderr
    assert "hint: figure_formats is --formats on the command line" in stderr
    assert listing(tmp_path) == []
    data = export.explanation_bundle(model, bundle, sample, figure_formats=("html",), **options)
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        assert "figures/dag.html" in zf.namelist()
    assert not render.server_started()


@pytest.fixture(scope="module")
def every_format(assets, sample):
    model, bundle = assets
    data = export.explanation_bundle(
        model,
        bundle,
        sample,
        epsilon=EPS,
        min_support=M,
        include_gif=False,
        figure_formats=("png", "svg", "pdf", "html"),
    )
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        return {name: zf.read(name) for name in zf.namelist()}


def test_every_format_when_asked(every_format):
    names = list(every_format)
    assert "animation.gif" not in names
    assert [n for n in names if n.startswith("figures/")] == [
        f"figures/{f}.{fmt}" for f in FIGURES for fmt in ("png", "svg", "pdf", "html")
    ]
    assert all(every_format[f"figures/{f}.pdf"][:5] == b"%PDF-" for f in FIGURES)
    assert "--formats png svg pdf html --no-gif" in every_format["README.md"].decode()


def _readme_command(members, tmp_path: Path, marker: str) -> list[str]:
    """The README's command line ending in ``marker``, as argv after ``python -m causalnav``,
    with the bundle's model.json unpacked where the command expects it (cwd: tmp_path)."""
    readme = members["README.md"].decode()
    line = next(x for x in readme.splitlines() if x.endswith(marker))
    argv = shlex.split(line[: -len(marker)].rstrip(" |").removesuffix(" | sha256sum"))
    assert argv[:4] == ["python", "-m", "causalnav", "explain"]
    model = tmp_path / argv[4]
    model.parent.mkdir(exist_ok=True)
    model.write_bytes(members["model.json"])
    return argv[3:]


def test_readme_command_rebuilds_the_same_bytes(members, built, capsys, tmp_path, monkeypatch):
    argv = _readme_command(members, tmp_path, "# this bundle again")
    assert argv[-2:] == ["--bundle-out", "again.zip"]
    assert f"--gif-frames {GIF_FRAMES}" in shlex.join(argv)
    monkeypatch.chdir(tmp_path)
    code, stdout, err = run(capsys, *argv, "--json")
    assert code == 0, err
    assert (tmp_path / "again.zip").read_bytes() == built  # deterministic: same bytes
    assert stdout.encode() == members["explain.json"]  # exactly what explain --json prints
    assert "wrote" in err and f"{len(members)} files" in err
    assert sorted(os.listdir(tmp_path)) == ["again.zip", Path(argv[1]).parts[0]]


def test_explain_json_has_the_full_trace(assets, sample, members):
    model, bundle = assets
    got = json.loads(members["explain.json"])
    exp = explain_sample(model, bundle, sample, epsilon=EPS, min_support=M)
    assert got == json.loads(json.dumps(exp.to_dict()))
    assert got["status"] == "solved" and got["trace"] and got["path"]
    assert (got["epsilon"], got["min_support"], got["sample_id"]) == (EPS, M, sample)


def _cpd_in_our_order(cpd, parents, state_names):
    values = np.asarray(cpd.values, dtype=float)
    assert [list(cpd.state_names[x]) for x in cpd.variables] == [
        state_names[x] for x in cpd.variables
    ]  # c0, q0, low: in index order
    return np.transpose(values, [0] + [1 + cpd.variables[1:].index(p) for p in parents])


@pytest.mark.parametrize("fmt", ["bif", "xmlbif"])
def test_model_formats_read_back_equal_to_the_artifact(assets, members, tmp_path, fmt):
    from pgmpy.readwrite import BIFReader, XMLBIFReader

    model, _ = assets
    assert members["model.json"].decode() == model.to_json()
    artifact = json.loads(members["model.json"])
    load_model(members["model.json"])  # its content hash checks out
    ext = {"bif": "bif", "xmlbif": "bifxml"}[fmt]
    path = tmp_path / f"model.{ext}"
    path.write_bytes(members[f"model.{ext}"])
    reader = BIFReader(str(path)) if fmt == "bif" else XMLBIFReader(str(path))
    read = reader.get_model()
    names, _ = model.network_annotations()
    assert set(read.edges()) == {tuple(e) for e in model.structure_.edges}
    for v, cpd in artifact["cpds"].items():
        got = _cpd_in_our_order(read.get_cpds(v), cpd["parents"], names)
        np.testing.assert_allclose(got, np.asarray(cpd["values"]), rtol=0, atol=1e-9)


def _readme_hashes(readme: str) -> dict[str, tuple[int, str]]:
    rows = re.findall(r"^\| `([^`]+)` \| (\d+) \| `([0-9a-f]{64})` \|$", readme, re.M)
    return {name: (int(size), sha) for name, size, sha in rows}


def test_readme_hashes_settings_and_json_command(
    assets, sample, members, capsys, tmp_path, monkeypatch
):
    model, bundle = assets
    readme = members["README.md"].decode()
    hashes = _readme_hashes(readme)
    assert set(hashes) == set(members) - {"README.md"}
    for name, (size, sha) in hashes.items():
        assert (size, sha) == (len(members[name]), hashlib.sha256(members[name]).hexdigest())
    for key in ("model.json", "explain.json"):
        assert f"| SHA-256 of {key} | `{hashlib.sha256(members[key]).hexdigest()}` |" in readme
    assert "| ε (success: P > ε) | 0.8 |" in readme and "| m (support > m) | 2 |" in readme
    assert "| estimator | mle |" in readme and "| model seed (`random_state`) | 0 |" in readme
    for v, k in model.cardinality_.items():
        if v not in ("competence", "intention"):
            assert f"{v} = {k}" in readme
    assert f"| GIF frames | {GIF_FRAMES} |" in readme
    # the first sentence of the explanation, in words
    exp = explain_sample(model, bundle, sample, epsilon=EPS, min_support=M)
    assert exp.words[0] in readme
    # the command it gives reproduces explain.json, run where the zip was unpacked
    argv = _readme_command(members, tmp_path, "# = the SHA-256 of explain.json")
    monkeypatch.chdir(tmp_path)
    code, stdout, err = run(capsys, *argv)
    assert code == 0, err
    assert (
        hashlib.sha256(stdout.encode()).hexdigest()
        == hashlib.sha256(members["explain.json"]).hexdigest()
    )


def test_svg_members_parse_and_html_members_are_offline(members, every_format):
    assert [k for k in members if k.endswith(".html")] == ["animation.html"]
    members = {**members, **every_format}
    svgs = [k for k in members if k.endswith(".svg")]
    htmls = [k for k in members if k.endswith(".html")]
    assert len(svgs) == len(FIGURES) and len(htmls) == len(FIGURES) + 1
    for k in svgs:
        assert ET.fromstring(members[k]).tag.endswith("svg")
    for k in htmls:
        html = members[k].decode("utf-8")
        assert "Plotly" in html and export.external_resources(html) == []


def test_gif_has_one_frame_per_animation_frame(assets, sample, members):
    model, bundle = assets
    exp = explain_sample(model, bundle, sample, epsilon=EPS, min_support=M)
    anim = figures.topdown_animation(synthesize(model, bundle, sample, exp))
    expected = len(export.animation_frames(anim, max_frames=GIF_FRAMES))
    with Image.open(io.BytesIO(members["animation.gif"])) as im:
        assert im.format == "GIF" and im.n_frames == expected == GIF_FRAMES
    csv = members["counterfactual.csv"].decode().splitlines()
    assert csv[0].startswith("participant_id,sample_id,t,") and len(csv) == len(anim.frames) + 1


def test_unsolved_sample_bundle_has_no_animation(assets):
    model, bundle = assets
    sid = next(
        s
        for s in model.test_ids_
        if explain_sample(model, bundle, s, epsilon=EPS, min_support=M).status == "already_high"
    )
    data = export.explanation_bundle(
        model, bundle, sid, epsilon=EPS, min_support=M, figure_formats=()
    )
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        names = zf.namelist()
        readme = zf.read("README.md").decode()
    assert names == ["README.md", "explain.json", "model.json", "model.bif", "model.bifxml"]
    assert "no counterfactual behaviour to show (status already_high)" in readme
    assert "--formats none" in readme and "already high" in readme


@pytest.mark.parametrize(
    "options, needle",
    [
        ({"view": "sky"}, "view='sky'"),
        ({"follower": "ghost"}, "follower='ghost'"),
        ({"figure_formats": ("png", "bmp")}, "figure format 'bmp'"),
        ({"gif_max_frames": 1}, "gif_max_frames=1"),
        ({"epsilon": 1.5}, "epsilon=1.5"),
    ],
)
def test_bad_bundle_options_raise_before_any_work(assets, sample, options, needle):
    model, bundle = assets
    with pytest.raises(ConfigError, match=re.escape(needle)):
        export.explanation_bundle(model, bundle, sample, **options)
    with pytest.raises(ConfigError, match="not in bundle"):
        export.explanation_bundle(model, bundle, "no-such-sample")


def test_write_explanation_bundle(assets, sample, tmp_path):
    model, bundle = assets
    options = dict(epsilon=EPS, min_support=M, include_gif=False, figure_formats=())
    with pytest.raises(ConfigError, match="does not exist"):
        export.write_explanation_bundle(model, bundle, sample, tmp_path / "no" / "b.zip", **options)
    path = export.write_explanation_bundle(model, bundle, sample, tmp_path / "b.zip", **options)
    with zipfile.ZipFile(path) as zf:
        assert zf.namelist() == [
            "README.md",
            "explain.json",
            "model.json",
            "model.bif",
            "model.bifxml",
            "counterfactual.csv",
            "plan.csv",
            "plan.mcap",
            "animation.html",
        ]
        assert "--formats none --no-gif" in zf.read("README.md").decode()
    assert listing(tmp_path) == ["b.zip"]
    assert export.bundle_file_name("P01/S 48", "both") == "explanation_P01-S-48_both.zip"


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--bundle-out", "{tmp}/b.txt"], "unknown extension .txt"),
        (["--bundle-out", "{tmp}/no/dir/b.zip"], "cannot be written"),
        (["--bundle-out", "{tmp}/b.zip", "--gif-frames", "1"], "--gif-frames 1"),
        (["--no-gif"], "--no-gif: only used with --bundle-out"),
        (["--view", "robot", "--gif-frames", "3"], "--view, --gif-frames: only used with"),
        (["--bundle-out", "{tmp}/b.zip", "--formats", "bmp"], "invalid choice"),
        (["--bundle-out", "{tmp}/b.zip", "--renderer", "pillow"], "unrecognized arguments"),
    ],
)
def test_cli_bundle_out_bad_input_exits_2(sample, capsys, tmp_path, extra, needle):
    extra = [a.replace("{tmp}", str(tmp_path)) for a in extra]
    code, _, err = run(capsys, "explain", MODEL, BUNDLE, "--sample", sample, *extra)
    assert code == 2 and needle in err, err
    assert listing(tmp_path) == []


def test_cli_bundle_out_unknown_sample_exits_2(capsys, tmp_path):
    code, _, err = run(
        capsys, "explain", MODEL, BUNDLE, "--sample", "P99_S99", "--bundle-out", tmp_path / "b.zip"
    )
    assert code == 2 and "not in bundle" in err and listing(tmp_path) == []


# --- render: every format ----------------------------------------------------------------------


def render(capsys, sample, out, *extra):
    return run(
        capsys,
        "render",
        MODEL,
        BUNDLE,
        "--sample",
        sample,
        "--epsilon",
        EPS,
        "--min-support",
        M,
        "--out",
        out,
        *extra,
    )


@pytest.mark.parametrize("fmt", ["png", "svg", "pdf"])
def test_render_still(sample, capsys, tmp_path, fmt):
    out = tmp_path / f"cf.{fmt}"
    code, _, err = render(capsys, sample, out, "--frame", "3", "--width", "600", "--height", "400")
    assert code == 0, err
    assert "frame 3 of" in err
    data = out.read_bytes()
    if fmt == "png":
        with Image.open(out) as im:
            assert im.size == (1200, 800)  # scale 2
    elif fmt == "svg":
        root = ET.fromstring(data)
        assert root.get("viewBox") == "0 0 600 400"
    else:
        assert data[:5] == b"%PDF-"


def test_render_html(sample, capsys, tmp_path):
    out = tmp_path / "cf.html"
    code, _, err = render(capsys, sample, out)
    assert code == 0, err
    html = out.read_text(encoding="utf-8")
    assert "Plotly" in html and export.external_resources(html) == []


def test_render_gif_with_fps_size_and_frames(sample, capsys, tmp_path):
    out = tmp_path / "cf.gif"
    code, _, err = render(
        capsys, sample, out, "--max-frames", "3", "--fps", "5", "--width", "400", "--height", "300"
    )
    assert code == 0, err
    assert re.search(r"3 frames of (\d+)", err)
    n = int(re.search(r"3 frames of (\d+)", err)[1])
    with Image.open(out) as im:
        assert (im.n_frames, im.size) == (3, (400, 300))
        # 3 of n frames at 5 fps: each shown n/3/5 s, stored in 10 ms steps
        assert abs(im.info["duration"] - 1000 * n / 3 / 5) <= 10


def test_render_mp4(sample, capsys, tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    out = tmp_path / "cf.mp4"
    code, _, err = render(
        capsys, sample, out, "--max-frames", "2", "--width", "320", "--height", "240"
    )
    assert code == 0, err
    assert out.read_bytes()[4:8] == b"ftyp"


def test_render_mp4_without_ffmpeg_exits_2_before_rendering(sample, capsys, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # import fails
    code, _, err = render(capsys, sample, tmp_path / "cf.mp4")
    assert code == 2 and "imageio-ffmpeg" in err and "GIF" in err
    assert listing(tmp_path) == []


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--out", "{tmp}/cf.bmp"], "unknown extension .bmp"),
        (["--out", "{tmp}/cf"], "unknown extension (none)"),
        (["--out", "{tmp}/no/such/dir/cf.gif"], "cannot be written"),
        (["--out", "{tmp}/file.txt/cf.png"], "cannot be written"),
        (["--out", "{tmp}/cf.png", "--frame", "999"], "--frame 999"),
        (["--out", "{tmp}/cf.png", "--fps", "5"], "--fps 5.0 applies to .gif/.mp4 only"),
        (["--out", "{tmp}/cf.html", "--max-frames", "3"], "--max-frames 3 applies to .gif/.mp4"),
        (["--out", "{tmp}/cf.gif", "--frame", "2"], "--frame 2 applies to .png/.svg/.pdf"),
        (["--out", "{tmp}/cf.gif", "--width", "0"], "--width 0"),
        (["--out", "{tmp}/cf.gif", "--fps", "80"], "fps=80.0"),
        (["--out", "{tmp}/cf.gif", "--fps", "nan"], "--fps nan"),
        (["--out", "{tmp}/cf.gif", "--max-frames", "1"], "max_frames=1"),
    ],
)
def test_render_bad_input_exits_2_and_leaves_nothing(sample, capsys, tmp_path, extra, needle):
    (tmp_path / "file.txt").write_text("a file, not a folder")
    before = listing(tmp_path)
    extra = [a.replace("{tmp}", str(tmp_path)) for a in extra]
    code, _, err = run(
        capsys,
        "render",
        MODEL,
        BUNDLE,
        "--sample",
        sample,
        "--epsilon",
        EPS,
        "--min-support",
        M,
        *extra,
    )
    assert code == 2 and needle in err, err
    assert "Traceback" not in err
    assert listing(tmp_path) == before


def test_render_unknown_sample_exits_2(capsys, tmp_path):
    code, _, err = run(
        capsys, "render", MODEL, BUNDLE, "--sample", "P01_S999", "--out", tmp_path / "cf.gif"
    )
    assert code == 2 and "'P01_S999' is not in bundle" in err and "did you mean" in err
    assert listing(tmp_path) == []


# --- export: model formats ---------------------------------------------------------------------


@pytest.mark.parametrize(
    "fmt, ext",
    [("bif", "bif"), ("xmlbif", "bifxml"), ("xmlbif", "xmlbif"), ("json", "json"), ("dot", "dot")],
)
@pytest.mark.parametrize("give_format", [True, False])
def test_export_formats(assets, members, capsys, tmp_path, fmt, ext, give_format):
    model, _ = assets
    out = tmp_path / f"model.{ext}"
    code, _, err = run(
        capsys, "export", MODEL, *(["--format", fmt] if give_format else []), "--out", out
    )
    assert code == 0, err
    if fmt == "dot":
        text = out.read_text()
        assert text == figures.dag_dot(model.structure_) and text.startswith("digraph")
        for a, b in model.structure_.edges:
            assert re.search(rf'"?{a}"?\s*->\s*"?{b}"?', text)
    else:  # the same bytes the explanation bundle holds
        assert out.read_bytes() == members[{"xmlbif": "model.bifxml"}.get(fmt, f"model.{fmt}")]


def test_export_default_out_is_next_to_the_model(capsys, tmp_path):
    model = tmp_path / "net.model.json"
    model.write_bytes(Path(MODEL).read_bytes())
    for fmt, ext in (("xmlbif", "bifxml"), ("bif", "bif"), ("dot", "dot")):
        code, _, err = run(capsys, "export", model, "--format", fmt)
        assert code == 0, err
        assert (tmp_path / f"net.model.{ext}").is_file()


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--format", "png", "--out", "{tmp}/m.png"], "invalid choice"),
        (["--format", "bif", "--out", "{tmp}/no/dir/m.bif"], "cannot be written"),
        (["--format", "dot", "--out", "{tmp}"], "is a folder"),
        (["--out", "{tmp}/m.txt"], "cannot tell the format"),
        (["--format", "bif", "--out", "{tmp}/m.bifxml"], "does not match"),
        (["--format", "json"], "needs --out"),
        ([], "needs --format"),
    ],
)
def test_export_bad_input_exits_2(capsys, tmp_path, extra, needle):
    extra = [a.replace("{tmp}", str(tmp_path)) for a in extra]
    code, _, err = run(capsys, "export", MODEL, *extra)
    assert code == 2 and needle in err, err
    assert listing(tmp_path) == []
