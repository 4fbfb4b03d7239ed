"""One real-browser walkthrough of the dashboard: ``streamlit run app.py`` in a subprocess,
Debian's /usr/bin/chromium driven by Playwright.

Every page renders its title without a Streamlit exception; on Explain the ε slider moves
with the keyboard and the result follows, the ▶ button steps the search; the shared URL
reopens the same view in a fresh browser context; on Counterfactual the animation plays.
Two sessions at once: a hostile upload in one while the other moves ε; two different uploads
that never leak into each other, while a dozen more sessions speaking Streamlit's websocket
protocol (benchmarks/server_bench.py) load the search pages and must see only the default.
Screenshots (1400x900) go to $CAUSALNAV_ARTIFACTS (else a temporary folder).

Without /usr/bin/chromium the tests skip, except under CI (env CI set), where they fail.
"""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path
from urllib.parse import parse_qs, urlsplit

import pytest

pytestmark = [pytest.mark.e2e, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
VIEWPORT = {"width": 1400, "height": 900}
TITLES = {
    "overview": "causalnav",
    "data": "Data",
    "model": "The causal model",
    "clusters": "Intervals and clusters",
    "explain": "Explain a low prediction",
    "counterfactual": "Counterfactual behaviour",
    "timeline": "Timeline",
    "evaluation": "Evaluation",
}
WAIT_MS = 60_000  # a cold server on a busy 2-core machine renders its first page slowly


def url_path(page: str) -> str:
    """The URL path Streamlit serves a page under (``ui.PAGES``, what app.py gives
    ``st.navigation``): the Overview is "/", the Explain page "/Explain"."""
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    import ui

    [url] = [u for _, title, _, u in ui.PAGES if title.lower() == page]
    return "/" + url


# --- fixtures -------------------------------------------------------------------------------


@pytest.fixture(scope="session")
def artifacts(tmp_path_factory) -> Path:
    d = os.environ.get("CAUSALNAV_ARTIFACTS")
    path = Path(d) if d else tmp_path_factory.mktemp("e2e_artifacts")
    path.mkdir(parents=True, exist_ok=True)
    return path


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="session")
def chromium() -> str:
    """/usr/bin/chromium, or skip (locally) / fail (under CI) before starting anything."""
    if not Path(CHROMIUM).exists():
        if os.environ.get("CI"):
            pytest.fail(f"{CHROMIUM} is missing on CI (apt-get install -y chromium)")
        pytest.skip(f"{CHROMIUM} is missing (apt-get install -y chromium)")
    return CHROMIUM


@pytest.fixture(scope="session")
def server(chromium, artifacts):
    """Base URL of ``streamlit run app.py`` on a free port; stopped by its pid at the end."""
    port = _free_port()
    log = (artifacts / "streamlit.log").open("wb")
    cmd = [
        sys.executable,
        "-m",
        "streamlit",
        "run",
        "app.py",
        "--server.headless",
        "true",
        "--server.port",
        str(port),
        "--browser.gatherUsageStats",
        "false",
        # others may edit the tree meanwhile: no reruns or notices from file changes
        "--server.fileWatcherType",
        "none",
    ]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
    base = f"http://localhost:{port}"
    try:
        deadline = time.monotonic() + 60
        while True:
            if proc.poll() is not None:
                pytest.fail(f"streamlit exited with {proc.returncode}; see {log.name}")
            try:
                with urllib.request.urlopen(f"{base}/_stcore/health", timeout=2) as r:
                    if r.status == 200:
                        break
            except OSError:
                pass
            if time.monotonic() > deadline:
                pytest.fail(f"streamlit did not answer on {base} within 60 s; see {log.name}")
            time.sleep(0.2)
        yield base
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
        log.close()


@pytest.fixture(scope="session")
def browser(chromium):
    from playwright.sync_api import expect, sync_playwright

    expect.set_options(timeout=WAIT_MS)
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=chromium, args=CHROMIUM_ARGS)
        yield b
        b.close()


@pytest.fixture
def page(browser, artifacts, request):
    context = browser.new_context(viewport=VIEWPORT)
    context.set_default_timeout(WAIT_MS)
    pg = context.new_page()
    yield pg
    shot(pg, artifacts, f"last_{request.node.name}")  # how it ended (pass or fail)
    context.close()


@pytest.fixture(scope="session")
def case():
    """A held-out sample predicted low whose outcome changes when ε goes one slider step
    (0.01) down at the default m, solved there with a trace of a few events; chosen with
    the library on the bundle and model the app opens on. ``(sample, m, eps, eps_down,
    before, after)`` with the two Explanations."""
    import causalnav
    from causalnav.search.explain import explain_sample

    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    import ui  # the same default paths (and CAUSALNAV_* overrides) the server uses

    bundle, model = causalnav.load_bundle(ui.DEFAULT_BUNDLE), causalnav.load_model(ui.DEFAULT_MODEL)
    preds = model.predict(bundle)
    held = preds[(model.split_of(preds["sample_id"]) == "test") & (preds["competence_pred"] == 0)]
    m = ui.SEARCH_STATE["m"][0]
    for sample in held["sample_id"]:
        for k in range(99, 50, -1):
            eps, down = k / 100, (k - 1) / 100
            before = explain_sample(model, bundle, sample, epsilon=eps, min_support=m)
            after = explain_sample(model, bundle, sample, epsilon=down, min_support=m)
            if (
                after.status == "solved"
                and len(after.result.trace) >= 3
                and (before.status, len(before.result.path))
                != (after.status, len(after.result.path))
            ):
                return sample, m, eps, down, before, after
    pytest.fail("no held-out sample changes its outcome with one ε step")


# --- helpers --------------------------------------------------------------------------------


def shot(page, artifacts: Path, name: str) -> None:
    page.screenshot(path=str(artifacts / f"{name}.png"))


def wait_for_run(page) -> None:
    """Until the script run is over (the attribute Streamlit's own e2e tests wait on);
    call it once the page shows something of the run, so it cannot see the one before."""
    from playwright.sync_api import expect

    expect(page.get_by_test_id("stApp")).to_have_attribute("data-test-script-state", "notRunning")


def expect_no_exception(page) -> None:
    from playwright.sync_api import expect

    expect(page.get_by_test_id("stException")).to_have_count(0, timeout=1000)


def sentence(new, old) -> str:
    """A sentence of explanation ``new`` that ``old`` lacks (plain text: no Markdown)."""
    return next(
        w
        for w in new.words
        if w not in old.words and not w.startswith("- ") and not re.search(r"[*_`\[]", w)
    )


def result_alert(page, sample: str):
    return page.get_by_test_id("stAlert").filter(has_text=f"Sample {sample} (")


def metric(page, label: str):
    return page.get_by_test_id("stMetric").filter(has_text=label).get_by_test_id("stMetricValue")


def range_input(page, label_start: str):
    return page.locator(f'input[type="range"][aria-label^="{label_start}"]')


def _dark_share(png: bytes) -> float:
    """Share of near-black pixels (the map's obstacles) in a screenshot."""
    import io

    import numpy as np
    from PIL import Image

    a = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=int)
    return float((a.sum(axis=2) < 100).mean())


def query(url: str) -> dict:
    return {k: v[0] for k, v in parse_qs(urlsplit(url).query).items()}


# --- the walkthrough ------------------------------------------------------------------------


def test_every_page_renders(server, page, artifacts):
    from playwright.sync_api import expect

    import ui

    assert sorted(TITLES) == sorted(title.lower() for _, title, _, _ in ui.PAGES)
    # Explain first: the first run of a fresh server is the one Streamlit serves from the
    # pages/ folder by itself (ui.page_start); it must look like every later one
    for name in sorted(TITLES, key=lambda n: n != "explain"):
        page.goto(server + url_path(name))  # a direct link, as from a bookmark
        expect(page.locator("h1").first).to_have_text(TITLES[name])
        wait_for_run(page)
        # a direct link opens its page without Streamlit's "Page not found" dialog (shown
        # when a pages/ file is named otherwise than its URL path), through app.py (its
        # sidebar note of what is loaded)
        expect(page.get_by_text("Page not found")).to_have_count(0)
        expect(page.get_by_test_id("stSidebar").get_by_text("Model:")).to_be_visible()
        if name not in ("counterfactual", "evaluation"):  # may show a note instead
            expect(page.get_by_test_id("stPlotlyChart").filter(visible=True).first).to_be_visible()
        for table in page.get_by_test_id("stDataFrame").filter(visible=True).all():
            expect(table.locator("[role=gridcell]").first).to_be_attached()  # rows drawn
        expect_no_exception(page)
        shot(page, artifacts, f"page_{name}")
    # the dialog looked for above is the one a wrong link shows (so its absence means
    # something)
    page.goto(server + "/NoSuchPage")
    expect(page.get_by_text("Page not found").first).to_be_visible()


def test_explain_slider_steps_and_shared_url(server, browser, page, artifacts, case):
    from playwright.sync_api import expect

    sample, m, eps, down, before, after = case
    page.goto(f"{server}{url_path('explain')}?sample={sample}&m={m}&eps={eps}")
    expect(result_alert(page, sample)).to_contain_text(sentence(before, after))
    expect(metric(page, "changes")).to_have_text(str(len(before.result.path)))

    # ε one step down with the keyboard: the result follows
    eps_input = range_input(page, "ε")
    eps_input.focus()
    eps_input.press("ArrowLeft")
    expect(result_alert(page, sample)).to_contain_text(sentence(after, before))
    expect(metric(page, "changes")).to_have_text(str(len(after.result.path)))
    expect(page).to_have_url(re.compile(rf"[?&]eps={down}(&|$)"))
    wait_for_run(page)  # a slider whose range changed is redrawn: the stale one goes last
    expect_no_exception(page)
    shot(page, artifacts, "explain_after_epsilon")

    # step through the search: start, then ▶ twice
    steps = range_input(page, "Trace event")
    expect(steps).to_have_value(str(len(after.result.trace)))

    # the step buttons are Material icons (the Unicode media glyphs have no font here)
    def step_button(key):  # Streamlit draws a button with help twice (one hidden)
        return page.locator(f".st-key-{key} button").filter(visible=True).first

    for key, icon in (
        ("step_first", "first_page"),
        ("step_back", "chevron_left"),
        ("step_next", "chevron_right"),
        ("step_last", "last_page"),
    ):
        glyph = step_button(key).get_by_test_id("stIconMaterial")
        expect(glyph).to_have_text(icon)
        font = glyph.evaluate("e => getComputedStyle(e).fontFamily")
        assert "Material" in font, (key, font)  # drawn by the bundled icon font, no box
    step_button("step_first").click()
    expect(steps).to_have_value("0")
    step_button("step_next").click()
    expect(steps).to_have_value("1")
    step_button("step_next").click()
    expect(steps).to_have_value("2")
    expect(page.get_by_text(re.compile(r"^Event 2:"))).to_be_visible()
    expect(page).to_have_url(re.compile(r"[?&]step=2(&|$)"))
    expect_no_exception(page)
    page.get_by_text(re.compile(r"^Event 2:")).scroll_into_view_if_needed()
    page.evaluate("document.activeElement.blur()")  # no ▶ tooltip over the figure
    page.mouse.move(700, 880)
    shot(page, artifacts, "explain_step_2")

    # the shared URL reopens the same view in a fresh browser context
    shared = page.url
    assert query(shared)["sample"] == sample
    other = browser.new_context(viewport=VIEWPORT)
    try:
        again = other.new_page()
        again.set_default_timeout(WAIT_MS)
        again.goto(shared)
        expect(result_alert(again, sample)).to_contain_text(sentence(after, before))
        expect(again.get_by_role("combobox", name=re.compile(r"^Sample"))).to_have_value(sample)
        expect(range_input(again, "ε")).to_have_value(str(down))
        expect(range_input(again, "Trace event")).to_have_value("2")
        expect(again.get_by_text(re.compile(r"^Event 2:"))).to_be_visible()
        expect_no_exception(again)
        shot(again, artifacts, "explain_shared_url")
    finally:
        other.close()

    # on to the counterfactual with the sidebar: the session carries sample, ε, m
    page.get_by_test_id("stSidebar").get_by_text("Counterfactual", exact=True).click()
    expect(page.locator("h1").first).to_have_text(TITLES["counterfactual"])
    expect(page.get_by_text(f"ε = {down:g}, m = {m}, realisable search")).to_be_visible()
    current = page.locator(".js-plotly-plot g.slider-group > text.slider-label").first
    expect(current).to_have_text("t = 0.0 s")
    play = page.locator(".js-plotly-plot g.updatemenu-button").filter(has_text="Play")
    chart = page.get_by_test_id("stPlotlyChart").first
    chart.scroll_into_view_if_needed()
    before = _dark_share(chart.locator(".cartesianlayer").first.screenshot())
    play.click()
    expect(current).not_to_have_text("t = 0.0 s")  # the animation advances by itself
    page.wait_for_timeout(2000)
    # the occupancy map stays during Play: its dark (occupied) pixels are still in the plot
    # area (a heatmap the frames left out used to vanish here)
    playing = _dark_share(chart.locator(".cartesianlayer").first.screenshot())
    assert before > 0.01 and playing > 0.5 * before, (before, playing)
    expect_no_exception(page)
    page.get_by_test_id("stPlotlyChart").first.evaluate("e => e.scrollIntoView()")
    shot(page, artifacts, "counterfactual_playing")
    assert query(page.url)["sample"] == sample and float(query(page.url)["eps"]) == down

    # can a robot execute it: the checks, the clearance chart, and the plan as a ROS 2 bag
    expect(page.get_by_text("Can a robot execute it?")).to_be_visible()
    expect(page.get_by_text(re.compile(r"Clearance over time"))).to_be_visible()
    with page.expect_download() as got:
        page.get_by_role("button", name=re.compile(r"ROS 2 \(MCAP\)")).click()
    plan = artifacts / f"plan_{sample}.mcap"
    got.value.save_as(plan)
    from rosbags.highlevel import AnyReader

    with AnyReader([plan]) as reader:
        topics = {c.topic: c.msgcount for c in reader.connections}
    assert topics["/causalnav/plan/pose"] > 1 and topics["/causalnav/plan"] == 1
    expect_no_exception(page)


# --- two sessions: a hostile upload, and isolation ------------------------------------------
# A hostile upload in one session leaves another working; two sessions that upload different
# bundles never see each other's data, model or cached results (Streamlit's caches are shared
# by all sessions of a server).

if str(ROOT / "tests") not in sys.path:
    sys.path.insert(0, str(ROOT / "tests"))  # tests/hostile.py


def _context_page(browser):
    context = browser.new_context(viewport=VIEWPORT)
    context.set_default_timeout(WAIT_MS)
    return context, context.new_page()


def _upload(page, path: Path) -> None:
    page.locator('[data-testid="stFileUploader"] input[type="file"]').first.set_input_files(
        str(path)
    )


@pytest.fixture(scope="module")
def default_pair():
    import causalnav

    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    import ui

    return causalnav.load_bundle(ui.DEFAULT_BUNDLE), causalnav.load_model(ui.DEFAULT_MODEL)


@pytest.fixture(scope="module")
def two_bundles(default_pair, tmp_path_factory):
    """Two zips of disjoint participant subsets of the default bundle, with what the
    Overview page must show for each (computed with the library)."""
    import shutil

    from causalnav import bundle_from_frames, write_bundle

    bundle, model = default_pair
    pids = bundle.participant_ids
    out = {}
    d = tmp_path_factory.mktemp("two")
    for label, chosen in (("A", pids[:6]), ("B", pids[6:15])):
        ep = bundle.episodes[bundle.episodes["participant_id"].isin(chosen)]
        sub = bundle_from_frames(
            {"name": f"subset-{label}", "window_s": bundle.meta.window_s},
            ep.reset_index(drop=True),
            maps=dict(bundle.maps),
        )
        folder = write_bundle(sub, d / f"subset-{label}")
        path = Path(shutil.make_archive(str(d / f"subset-{label}"), "zip", folder))
        preds = model.predict(sub)
        held = preds[model.split_of(preds["sample_id"]) == "test"]
        out[label] = (
            path,
            {
                "participants": str(len(chosen)),
                "samples": str(len(sub.sample_ids)),
                "held-out samples": str(len(held)),
                "held-out predicted low": str(int((held["competence_pred"] == 0).sum())),
            },
        )
    assert out["A"][1] != out["B"][1]
    return out


@pytest.fixture(scope="module")
def bomb(tmp_path_factory) -> Path:
    from hostile import zip_bomb

    path = tmp_path_factory.mktemp("bomb") / "bomb.zip"
    path.write_bytes(zip_bomb())
    return path


def test_a_hostile_upload_in_one_session_leaves_another_working(
    server, browser, artifacts, bomb, default_pair
):
    from playwright.sync_api import expect

    ctx_a, a = _context_page(browser)
    ctx_b, b = _context_page(browser)
    try:
        b.goto(server + url_path("explain"))
        eps = range_input(b, "ε")
        expect(eps).to_be_visible()
        wait_for_run(b)
        start_eps = float(eps.get_attribute("aria-valuenow") or eps.input_value())

        a.goto(server + url_path("data"))
        expect(a.locator("h1").first).to_have_text("Data")
        wait_for_run(a)
        _upload(a, bomb)  # validated on the server while B works
        seconds = []
        for k in range(1, 4):  # B moves ε three steps down, each answered promptly
            t0 = time.perf_counter()
            eps.focus()
            eps.press("ArrowLeft")
            want = round(start_eps - 0.01 * k, 2)
            expect(b).to_have_url(re.compile(rf"[?&]eps={want}(&|$)"))
            wait_for_run(b)
            seconds.append(time.perf_counter() - t0)
        expect_no_exception(b)
        err = a.get_by_test_id("stAlert").filter(has_text="CAUSALNAV_MAX_ZIP_RATIO")
        expect(err).to_contain_text("stays active")
        expect(
            a.get_by_test_id("stHeading").filter(has_text=default_pair[0].meta.name).first
        ).to_be_visible()
        expect_no_exception(a)
        shot(a, artifacts, "session_a_hostile_upload")
        shot(b, artifacts, "session_b_kept_working")
        assert max(seconds) < 30, seconds
    finally:
        ctx_a.close()
        ctx_b.close()


def test_use_the_bundled_default_empties_the_uploader(
    server, page, artifacts, two_bundles, default_pair
):
    """After an upload, "Use the bundled default" brings the default back and empties the
    uploader; the upload is not loaded again on the next runs (going to another page and
    back)."""
    from playwright.sync_api import expect

    default_name = default_pair[0].meta.name
    page.goto(server + url_path("data"))
    expect(page.locator("h1").first).to_have_text("Data")
    wait_for_run(page)
    _upload(page, two_bundles["A"][0])
    expect(page.get_by_test_id("stAlert").filter(has_text="Loaded subset-A.zip")).to_be_visible()
    chip = page.get_by_test_id("stFileChipName").filter(has_text="subset-A.zip")
    expect(chip).to_have_count(1)
    wait_for_run(page)
    page.get_by_role("button", name="Use the bundled default").click()
    expect(page.get_by_test_id("stAlert").filter(has_text="active again")).to_be_visible()
    wait_for_run(page)
    shot(page, artifacts, "data_back_to_the_default")
    sidebar = page.get_by_test_id("stSidebar")
    for run in range(2):  # after the button, then after Overview and back to Data
        expect(page.get_by_test_id("stHeading").filter(has_text=default_name).first).to_be_visible()
        expect(sidebar).to_contain_text("bundled default (simulated)")
        expect(chip).to_have_count(0)
        expect(page.get_by_test_id("stAlert").filter(has_text="Loaded subset-A")).to_have_count(0)
        expect(page.get_by_test_id("stHeading").filter(has_text="subset-A")).to_have_count(0)
        expect_no_exception(page)
        if run == 0:
            _overview(page)
            sidebar.get_by_text("Data", exact=True).click()
            expect(page.locator("h1").first).to_have_text("Data")
            wait_for_run(page)


def _overview(page) -> dict:
    from playwright.sync_api import expect

    # through the sidebar: a new URL would open a new session (and lose the upload)
    page.get_by_test_id("stSidebar").get_by_text("Overview", exact=True).click()
    expect(page.locator("h1").first).to_have_text("causalnav")
    wait_for_run(page)
    labels = ("participants", "samples", "held-out samples", "held-out predicted low")
    out = {}
    for label in labels:
        m = page.get_by_test_id("stMetric").filter(
            has=page.get_by_test_id("stMetricLabel").get_by_text(label, exact=True)
        )
        out[label] = m.get_by_test_id("stMetricValue").inner_text().strip()
    return out


class ProtocolLoad:
    """``n`` sessions speaking Streamlit's websocket protocol (benchmarks/server_bench.py, no
    browser) that load /Explain, /Counterfactual and / over and over, in a background thread,
    until stopped (at most ``max_s`` seconds). Each run's text is kept: these sessions never
    upload, so they must see the bundled default on every run."""

    def __init__(self, server: str, n: int = 12, max_s: float = 240.0):
        import threading

        if str(ROOT / "benchmarks") not in sys.path:
            sys.path.insert(0, str(ROOT / "benchmarks"))
        import server_bench

        self._sb, self.base, self.n, self.max_s = server_bench, urlsplit(server).netloc, n, max_s
        self.runs: list = []
        self.failures: list = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._main, daemon=True)

    def __enter__(self) -> ProtocolLoad:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(timeout=180)
        assert not self._thread.is_alive(), "the protocol load did not stop"

    def _main(self) -> None:
        import asyncio

        asyncio.run(self._all())

    async def _all(self) -> None:
        import asyncio

        await asyncio.gather(*(self._one(i) for i in range(self.n)))

    async def _one(self, i: int) -> None:
        pages = ["Explain", "Counterfactual", ""]
        deadline = time.monotonic() + self.max_s
        try:
            async with self._sb.Session(self.base, timeout=120) as s:
                k = i
                while not self._stop.is_set() and time.monotonic() < deadline:
                    page = pages[k % len(pages)]
                    run = await s.run(page, self._sb.QUERY)
                    self.runs.append((page, run))
                    k += 1
        except Exception as err:  # reported by the test, not swallowed
            self.failures.append(repr(err))


def test_two_sessions_never_see_each_others_uploads(server, browser, artifacts, two_bundles):
    """...while a dozen protocol-level sessions load the search pages at the same time."""
    with ProtocolLoad(server) as load:
        _two_sessions_see_only_their_own_uploads(server, browser, artifacts, two_bundles)
    assert not load.failures, load.failures
    print(f"protocol load: {len(load.runs)} runs by {load.n} sessions")
    assert len(load.runs) >= 2 * load.n, len(load.runs)  # the load was really running
    bad = [(page, r.status, r.exceptions) for page, r in load.runs if not r.ok]
    assert not bad, bad[:3]
    for page, r in load.runs:
        text = "\n".join(r.texts)
        assert "subset-" not in text, (page, text[:300])
        assert "**Data:** bundled default (simulated)" in text, (page, text[:300])


def _two_sessions_see_only_their_own_uploads(server, browser, artifacts, two_bundles):
    from playwright.sync_api import expect

    pages = {}
    contexts = []
    try:
        for label in ("A", "B"):
            ctx, pg = _context_page(browser)
            contexts.append(ctx)
            pages[label] = pg
            pg.goto(server + url_path("data"))
            expect(pg.locator("h1").first).to_have_text("Data")
            wait_for_run(pg)
        # interleaved: A uploads, B uploads, then each looks at its own pages
        for label in ("A", "B"):
            _upload(pages[label], two_bundles[label][0])
        for label in ("A", "B"):
            pg = pages[label]
            expect(pg.get_by_test_id("stAlert").filter(has_text="Loaded subset-")).to_contain_text(
                f"subset-{label}.zip"
            )
            expect(
                pg.get_by_test_id("stHeading").filter(has_text=f"subset-{label}").first
            ).to_be_visible()
            expect_no_exception(pg)
        for label in ("B", "A", "B"):  # predictions are cached: ask in both orders
            shown = _overview(pages[label])
            pages[label].get_by_test_id("stSidebar").get_by_text("Data", exact=True).click()
            expect(
                pages[label].get_by_test_id("stHeading").filter(has_text=f"subset-{label}").first
            ).to_be_visible()
            assert shown == two_bundles[label][1], (label, shown)
            sidebar = pages[label].get_by_test_id("stSidebar")
            expect(sidebar).to_contain_text(f"subset-{label}.zip")
            expect_no_exception(pages[label])
        for label in ("A", "B"):
            shot(pages[label], artifacts, f"session_{label}_own_bundle")
    finally:
        for ctx in contexts:
            ctx.close()
