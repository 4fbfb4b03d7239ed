"""The dashboard in a real browser: warm first load of the Explain page and its update
latency, against a trivial Streamlit page served and measured the same way.

Run from the repository root (needs Debian's /usr/bin/chromium and playwright)::

    python benchmarks/browser_bench.py [--repeats 5]

Starts ``streamlit run app.py`` (and, as the baseline, ``streamlit run`` of a four-line
script: a title, a slider and its value) on free ports, drives /usr/bin/chromium with
Playwright and prints ONE JSON object:

* ``explain_first_load_s``: server started and warmed by one visit; then, per repetition, a
  fresh page (a new Streamlit session; the browser's HTTP cache is warm, as for a returning
  user) opens /Explain; time from navigation until the search figure is visible. Baseline:
  ``trivial_first_load_s``, a fresh page opening the trivial page until its title is
  visible; ``trivial_with_components_first_load_s``, the same page with a 60-row
  ``st.dataframe`` and a small ``st.plotly_chart`` (the two heavy front-end parts Explain
  uses) until the chart is visible - Streamlit's and the browser's floor for such a page.
  ``*_new_context_s``: the same with a new browser context per page (empty HTTP cache:
  Streamlit's and plotly's JavaScript are fetched and compiled again).
* ``epsilon_update_s``: the ε slider moved one step with the keyboard (ArrowLeft), from the
  key press until the result box shows the new result and the script run is over (a new ε,
  so a new search, each time). ``sample_update_s``: another sample picked in the selectbox
  (typed, Enter), measured the same way. Baseline: ``trivial_update_s``, ArrowLeft on the
  trivial page's slider until its value text changes and the run is over.
* ``ratio_*``: dashboard time / the matching trivial-page time (the part that is ours, not
  Streamlit's and the browser's floor); ``meets_targets``: first load < 5 s, updates < 1 s.
* ``machine``: nproc, CPU, RAM, versions, load average before and after.

Every figure is the median of ``--repeats`` repetitions (all values are listed too).

``--sessions N`` (N >= 2) measures N real Chromium sessions at once instead (a study team
demoing to several browsers): N browser contexts open /Explain together, then each moves ε
``--repeats`` times with the keyboard, all concurrently (``--cache warm``, the default: each
session is a new tab of one browser context that has loaded the page once, so Streamlit's and
plotly's JavaScript come from the browser's cache, as for returning users and as in the
one-session first load; ``--cache cold``: each session is a new empty context); it prints
``sessions``: ``load_p50_s`` / ``load_p95_s`` and ``update_p50_s`` / ``update_p95_s`` over every
session and repetition, the same for the trivial page driven the same way (the baseline,
``trivial_*``) and for it with a dataframe and a plotly chart (``trivial_with_components_*``: the
browser's floor for a page like Explain when N renderers share the machine), and ``meets_targets``
(8 sessions: update p95 < 3 s, load p95 < 6 s).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from _server import Server, machine  # benchmarks/_server.py, beside this file

ROOT = Path(__file__).resolve().parents[1]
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
TIMEOUT_MS = 60_000
TARGETS = {"first_load_s": 5.0, "update_s": 1.0}

TRIVIAL_APP = """import streamlit as st
st.title("baseline")
if st.query_params.get("components"):  # the two heavy front-end parts the Explain page uses
    import pandas as pd
    import plotly.graph_objects as go

    st.dataframe(pd.DataFrame({"a": range(60), "b": [0.5] * 60}), height=300)
    st.plotly_chart(go.Figure(go.Heatmap(z=[[1, 2], [3, 4]])), key="fig")
v = st.slider("value", 0, 100, 50)
st.markdown(f"value is {v}")
"""

# Resolves with the time (performance.now(), ms) at which, after the key press recorded by
# the keydown listener, the element ``sel`` has a text different from before and the script
# run is over (stApp's data-test-script-state, what Streamlit's own e2e tests wait on).
WATCH_JS = """([sel, key]) => {
  const app = document.querySelector('[data-testid="stApp"]');
  const text = () => (document.querySelector(sel) || {}).innerText;
  const before = text();
  window.__t0 = null;
  document.addEventListener('keydown', e => {
    if (e.key === key && window.__t0 === null) window.__t0 = performance.now();
  }, {capture: true, once: true});
  window.__done = new Promise((resolve, reject) => {
    setTimeout(() => reject(new Error(`no update of ${sel} within 60 s`)), 60000);
    const check = () => {
      if (window.__t0 !== null && text() !== before
          && app.getAttribute('data-test-script-state') === 'notRunning') {
        obs.disconnect();
        resolve(performance.now() - window.__t0);
      }
    };
    const obs = new MutationObserver(check);
    obs.observe(document.body, {subtree: true, childList: true, characterData: true,
                                attributes: true});
  });
}"""


def wait_idle(page) -> None:
    page.wait_for_selector(
        '[data-testid="stApp"][data-test-script-state="notRunning"]', timeout=TIMEOUT_MS
    )


def first_load(target, url: str, visible: str) -> float:
    """A fresh page (a new Streamlit session) opens ``url``; seconds until ``visible``.

    ``target`` is a browser context (its HTTP cache is warm from earlier pages) or the
    browser itself (a new, empty context for the page)."""
    page = target.new_page(**({"viewport": VIEWPORT} if hasattr(target, "contexts") else {}))
    try:
        t0 = time.perf_counter()
        page.goto(url)
        page.wait_for_selector(visible, state="visible", timeout=TIMEOUT_MS)
        return time.perf_counter() - t0
    finally:
        page.close()


def keyed_update(page, watch: str, key: str, act) -> float:
    """Seconds from pressing ``key`` (inside ``act``) until ``watch`` changed and the run ended."""
    page.evaluate(WATCH_JS, [watch, key])
    act()
    return page.evaluate("window.__done") / 1000.0


def summary(values: list[float]) -> dict:
    return {"median_s": round(statistics.median(values), 3), "all_s": [round(v, 3) for v in values]}


SESSION_TARGETS = {"load_p95_s": 6.0, "update_p95_s": 3.0}


def _pct(values: list[float], q: float) -> float:
    import numpy as np

    return round(float(np.percentile(values, q)), 3)


async def _one_session(
    browser, url: str, visible: str, slider: str, watch: str, repeats: int, start, shared=None
) -> tuple[float, list[float]]:
    """One Streamlit session: a new tab of ``shared`` (a warmed browser context: HTTP and
    code caches hold Streamlit's and plotly's JavaScript) or, when ``shared`` is None, of a
    new empty context."""
    context = shared or await browser.new_context(viewport=VIEWPORT)
    try:
        page = await context.new_page()
        page.set_default_timeout(TIMEOUT_MS)
        await start.wait()  # every session starts loading at the same moment
        t0 = time.perf_counter()
        await page.goto(url)
        await page.wait_for_selector(visible, state="visible")
        load = time.perf_counter() - t0
        await page.wait_for_selector('[data-testid="stApp"][data-test-script-state="notRunning"]')
        box = page.locator(slider)
        updates = []
        for _ in range(repeats):
            await page.evaluate(WATCH_JS, [watch, "ArrowLeft"])
            await box.focus()
            await box.press("ArrowLeft")
            updates.append(await page.evaluate("window.__done") / 1000.0)
        return load, updates
    finally:
        await (page.close() if shared else context.close())


def sessions_at_once(
    app_url: str, trivial_url: str, n: int, repeats: int, cache: str = "warm"
) -> dict:
    """N concurrent sessions on /Explain and on the trivial page (asyncio + Playwright).

    ``cache="warm"``: every session is a new tab of one browser context that has visited the
    page once (returning users: the JavaScript is cached, as in the one-session first load);
    ``"cold"``: every session is a new, empty browser context (first-time visitors)."""
    import asyncio

    from playwright.async_api import async_playwright

    async def run(url, visible, slider, watch):
        async with async_playwright() as p:
            browser = await p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            try:
                warm = await browser.new_context(viewport=VIEWPORT)  # server caches warm
                page = await warm.new_page()
                await page.goto(url)
                await page.wait_for_selector(visible, state="visible", timeout=TIMEOUT_MS)
                await page.close()
                shared = warm if cache == "warm" else None
                start = asyncio.Event()
                tasks = [
                    asyncio.create_task(
                        _one_session(browser, url, visible, slider, watch, repeats, start, shared)
                    )
                    for _ in range(n)
                ]
                await asyncio.sleep(0.5)
                start.set()
                try:
                    return await asyncio.gather(*tasks), browser.version
                finally:
                    await warm.close()
            finally:
                await browser.close()

    explain, version = asyncio.run(
        run(
            f"{app_url}/Explain",
            ".st-key-search_fig .js-plotly-plot",
            'input[type="range"][aria-label^="ε"]',
            '[data-testid="stAlert"]',
        )
    )
    trivial, _ = asyncio.run(
        run(trivial_url, "h1", 'input[type="range"]', '[data-testid="stMarkdown"]')
    )
    components, _ = asyncio.run(
        run(
            f"{trivial_url}/?components=1",
            ".st-key-fig .js-plotly-plot",
            'input[type="range"]',
            '[data-testid="stMarkdown"]',
        )
    )
    out = {"sessions": n, "repeats": repeats, "cache": cache}
    for name, results in (
        ("", explain),
        ("trivial_", trivial),
        ("trivial_with_components_", components),
    ):
        loads = [r[0] for r in results]
        updates = [u for r in results for u in r[1]]
        out.update(
            {
                f"{name}load_p50_s": _pct(loads, 50),
                f"{name}load_p95_s": _pct(loads, 95),
                f"{name}update_p50_s": _pct(updates, 50),
                f"{name}update_p95_s": _pct(updates, 95),
            }
        )
    out["ratio_update_p95_vs_trivial"] = round(out["update_p95_s"] / out["trivial_update_p95_s"], 2)
    out["ratio_load_p95_vs_trivial_with_components"] = round(
        out["load_p95_s"] / out["trivial_with_components_load_p95_s"], 2
    )
    out["targets"] = SESSION_TARGETS
    out["meets_targets"] = bool(
        out["load_p95_s"] < SESSION_TARGETS["load_p95_s"]
        and out["update_p95_s"] < SESSION_TARGETS["update_p95_s"]
    )
    out["chromium"] = version
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument(
        "--sessions",
        type=int,
        default=1,
        help="N >= 2: N Chromium sessions at once (load and update p50/p95)",
    )
    ap.add_argument(
        "--cache",
        choices=("warm", "cold"),
        default="warm",
        help="with --sessions: each session a new tab of one warmed browser "
        "context (warm, returning users) or a new empty context (cold)",
    )
    args = ap.parse_args(argv)
    if args.sessions < 1 or args.repeats < 1:
        print("--sessions and --repeats must be positive integers", file=sys.stderr)
        return 2
    if not Path(CHROMIUM).exists():
        print(f"{CHROMIUM} is missing (apt-get install -y chromium)", file=sys.stderr)
        return 2
    from playwright.sync_api import sync_playwright

    load_before = os.getloadavg()[0]
    tmp = Path(tempfile.mkdtemp(prefix="causalnav_browser_bench_"))
    (tmp / "trivial.py").write_text(TRIVIAL_APP)
    servers = []
    try:
        app = Server(ROOT / "app.py", tmp / "app.log", ready_s=60)
        servers.append(app)
        trivial = Server(tmp / "trivial.py", tmp / "trivial.log", cwd=tmp, ready_s=60)
        servers.append(trivial)
        if args.sessions > 1:
            out = sessions_at_once(app.url, trivial.url, args.sessions, args.repeats, args.cache)
            out["machine"] = machine(load_before, "playwright", chromium=out.pop("chromium"))
            print(json.dumps(out, indent=2))
            return 0
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
            search_fig = ".st-key-search_fig .js-plotly-plot"
            context = browser.new_context(viewport=VIEWPORT)
            # warm both servers with one visit each (imports, default bundle/model, caches;
            # the context's HTTP cache gets Streamlit's and plotly's JavaScript)
            warm_s = first_load(context, f"{app.url}/Explain", search_fig)
            first_load(context, trivial.url, "h1")

            first_load(context, f"{trivial.url}/?components=1", ".st-key-fig .js-plotly-plot")
            loads = {}
            for name, target in (("", context), ("_new_context", browser)):
                loads["trivial" + name] = [
                    first_load(target, trivial.url, "h1") for _ in range(args.repeats)
                ]
                loads["components" + name] = [
                    first_load(
                        target, f"{trivial.url}/?components=1", ".st-key-fig .js-plotly-plot"
                    )
                    for _ in range(args.repeats)
                ]
                loads["explain" + name] = [
                    first_load(target, f"{app.url}/Explain", search_fig)
                    for _ in range(args.repeats)
                ]
            explain_load, trivial_load = loads["explain"], loads["trivial"]

            page = context.new_page()
            page.set_default_timeout(TIMEOUT_MS)

            # baseline update: the trivial page's slider
            page.goto(trivial.url)
            page.wait_for_selector("h1")
            wait_idle(page)
            slider = page.locator('input[type="range"]')
            trivial_update = []
            for _ in range(args.repeats):
                trivial_update.append(
                    keyed_update(
                        page,
                        '[data-testid="stMarkdown"]',
                        "ArrowLeft",
                        lambda: (slider.focus(), slider.press("ArrowLeft")),
                    )
                )

            # the Explain page: ε one step down, then other samples
            page.goto(f"{app.url}/Explain")
            page.wait_for_selector(search_fig, state="visible")
            wait_idle(page)
            alert = '[data-testid="stAlert"]'
            eps = page.locator('input[type="range"][aria-label^="ε"]')
            eps_update = []
            for _ in range(args.repeats):
                eps_update.append(
                    keyed_update(
                        page, alert, "ArrowLeft", lambda: (eps.focus(), eps.press("ArrowLeft"))
                    )
                )
            box = page.get_by_role("combobox", name="Sample", exact=False).first
            current = box.input_value()
            page.locator(".st-key-w_sample").get_by_role("button", name="Open").click()
            options = [o for o in page.get_by_role("option").all_inner_texts() if o != current]
            page.keyboard.press("Escape")
            sample_update = []
            for sample in options[: args.repeats]:

                def pick(sample=sample):
                    box.click()
                    box.fill(sample)
                    page.get_by_role("option", name=sample, exact=True).wait_for()
                    box.press("Enter")

                sample_update.append(keyed_update(page, alert, "Enter", pick))
                assert box.input_value() == sample, (box.input_value(), sample)
            chromium_version = browser.version
            context.close()
            browser.close()
    finally:
        for s in servers:
            s.stop()

    med = statistics.median
    out = {
        "explain_first_load_s": summary(explain_load),
        "trivial_first_load_s": summary(trivial_load),
        "ratio_first_load_vs_trivial": round(med(explain_load) / med(trivial_load), 2),
        "trivial_with_components_first_load_s": summary(loads["components"]),
        "ratio_first_load_vs_trivial_with_components": round(
            med(explain_load) / med(loads["components"]), 2
        ),
        "explain_first_load_new_context_s": summary(loads["explain_new_context"]),
        "trivial_first_load_new_context_s": summary(loads["trivial_new_context"]),
        "trivial_with_components_first_load_new_context_s": summary(
            loads["components_new_context"]
        ),
        "epsilon_update_s": summary(eps_update),
        "sample_update_s": summary(sample_update),
        "trivial_update_s": summary(trivial_update),
        "ratio_epsilon_update_vs_trivial": round(med(eps_update) / med(trivial_update), 2),
        "ratio_sample_update_vs_trivial": round(med(sample_update) / med(trivial_update), 2),
        "targets": TARGETS,
        "meets_targets": bool(
            med(explain_load) < TARGETS["first_load_s"]
            and max(med(eps_update), med(sample_update)) < TARGETS["update_s"]
        ),
        "cold": {
            "app_server_startup_s": round(app.startup_s, 2),
            "first_visit_explain_s": round(warm_s, 2),
        },
        "repeats": args.repeats,
        "machine": machine(load_before, "playwright", chromium=chromium_version),
    }
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
