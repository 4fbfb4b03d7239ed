"""Two real browser sessions against one ``streamlit run app.py``: a hostile upload in one
leaves the other working, and two sessions that upload different bundles never see each
other's data, model or cached results (Streamlit's caches are shared by all sessions).

Fixtures (server, browser, ...) are those of tests/e2e/test_browser.py; this module gets
its own server, so its caches start empty.
"""

from __future__ import annotations

import re
import sys
import time
from pathlib import Path

import pytest
from test_browser import (ROOT, VIEWPORT, WAIT_MS, artifacts, browser, chromium,  # noqa: F401
                          expect_no_exception, metric, range_input, server, shot, url_path,
                          wait_for_run)

pytestmark = [pytest.mark.e2e, pytest.mark.slow]

sys.path.insert(0, str(ROOT / "tests"))


def _context_page(browser):
    context = browser.new_context(viewport=VIEWPORT)
    context.set_default_timeout(WAIT_MS)
    return context, context.new_page()


def _upload(page, path: Path) -> None:
    page.locator('[data-testid="stFileUploader"] input[type="file"]').first.set_input_files(
        str(path))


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
        sub = bundle_from_frames({"name": f"subset-{label}", "window_s": bundle.meta.window_s},
                                 ep.reset_index(drop=True), maps=dict(bundle.maps))
        folder = write_bundle(sub, d / f"subset-{label}")
        path = Path(shutil.make_archive(str(d / f"subset-{label}"), "zip", folder))
        preds = model.predict(sub)
        held = preds[model.split_of(preds["sample_id"]) == "test"]
        out[label] = (path, {"participants": str(len(chosen)),
                             "samples": str(len(sub.sample_ids)),
                             "held-out samples": str(len(held)),
                             "held-out predicted low": str(int((held["competence_pred"] == 0)
                                                               .sum()))})
    assert out["A"][1] != out["B"][1]
    return out


@pytest.fixture(scope="module")
def bomb(tmp_path_factory) -> Path:
    from hostile import zip_bomb

    path = tmp_path_factory.mktemp("bomb") / "bomb.zip"
    path.write_bytes(zip_bomb())
    return path


def test_a_hostile_upload_in_one_session_leaves_another_working(server, browser, artifacts,
                                                                 bomb, default_pair):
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
        expect(a.get_by_test_id("stHeading").filter(
            has_text=default_pair[0].meta.name).first).to_be_visible()
        expect_no_exception(a)
        shot(a, artifacts, "session_a_hostile_upload")
        shot(b, artifacts, "session_b_kept_working")
        assert max(seconds) < 30, seconds
    finally:
        ctx_a.close()
        ctx_b.close()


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
            has=page.get_by_test_id("stMetricLabel").get_by_text(label, exact=True))
        out[label] = m.get_by_test_id("stMetricValue").inner_text().strip()
    return out


def test_two_sessions_never_see_each_others_uploads(server, browser, artifacts, two_bundles):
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
                f"subset-{label}.zip")
            expect(pg.get_by_test_id("stHeading").filter(
                has_text=f"subset-{label}").first).to_be_visible()
            expect_no_exception(pg)
        for label in ("B", "A", "B"):  # predictions are cached: ask in both orders
            shown = _overview(pages[label])
            pages[label].get_by_test_id("stSidebar").get_by_text("Data", exact=True).click()
            expect(pages[label].get_by_test_id("stHeading").filter(
                has_text=f"subset-{label}").first).to_be_visible()
            assert shown == two_bundles[label][1], (label, shown)
            sidebar = pages[label].get_by_test_id("stSidebar")
            expect(sidebar).to_contain_text(f"subset-{label}.zip")
            expect_no_exception(pages[label])
        for label in ("A", "B"):
            shot(pages[label], artifacts, f"session_{label}_own_bundle")
    finally:
        for ctx in contexts:
            ctx.close()
