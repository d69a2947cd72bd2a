"""Real-browser checks in headless Chromium (Debian's, driven by Playwright):

(a) the built book: every page loads with nothing fetched from the network and every image
    decoded; on the Results page the tables are there and each meshcat iframe draws into a WebGL
    canvas (SwiftShader, no GPU);
(b) JupyterLab on localhost: open ``06_directives.ipynb``, run all cells, drag the force slider
    as a user would, and check that the displayed rollout changes.

They skip, saying why, where Chromium, Playwright, JupyterLab or the built book is absent; with
``BIMODE_EDU_REQUIRE_BROWSER=1`` (CI) a missing piece fails instead. Screenshots go to
``$BIMODE_EDU_SCREENSHOTS`` (default ``test-output/screenshots/``).
"""

from __future__ import annotations

import functools
import http.server
import io
import json
import os
import re
import secrets
import shutil
import socket
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path
from urllib.parse import urlsplit

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
BOOK_HTML = Path(os.environ.get("BIMODE_EDU_BOOK_HTML", ROOT / "book" / "_build" / "html"))
SHOTS = Path(os.environ.get("BIMODE_EDU_SCREENSHOTS", ROOT / "test-output" / "screenshots"))
REQUIRED = os.environ.get("BIMODE_EDU_REQUIRE_BROWSER") == "1"
#: Chromium flags: headless, as root, no GPU (WebGL falls back to SwiftShader), no phoning home.
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
]


def _missing(reason: str):
    """Skip with ``reason``, or fail where the browser tests are required (CI)."""
    if REQUIRED:
        pytest.fail(f"{reason} (BIMODE_EDU_REQUIRE_BROWSER=1: the browser tests must run)")
    pytest.skip(reason)


def _chromium() -> str | None:
    found = os.environ.get("BIMODE_EDU_CHROMIUM") or shutil.which("chromium")
    return found or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def browser():
    path = _chromium()
    if path is None:
        _missing("no chromium on this machine (Debian: apt-get install chromium)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _missing("Python playwright is not installed (pip install '.[test]')")
    with sync_playwright() as p:
        # Scrollbars drawn as a reader's browser draws them (Playwright's headless default hides
        # them), so that a check can see whether content that scrolls shows a scrollbar.
        b = p.chromium.launch(
            executable_path=path, args=CHROMIUM_ARGS, ignore_default_args=["--hide-scrollbars"]
        )
        yield b
        b.close()


@pytest.fixture
def page(browser):
    """A fresh page whose requests may only go to this machine; the others are recorded and
    refused (``page.external``), as are script errors (``page.errors``)."""
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    external: list[str] = []
    errors: list[str] = []

    def gate(route):
        url = urlsplit(route.request.url)
        if url.scheme in ("http", "https", "ws", "wss") and url.hostname not in (
            "127.0.0.1",
            "localhost",
        ):
            external.append(route.request.url)
            return route.abort()
        return route.continue_()

    context.route("**/*", gate)
    pg = context.new_page()
    pg.on("pageerror", lambda err: errors.append(str(err)))
    pg.external, pg.errors = external, errors
    yield pg
    context.close()


def _shot(target, name: str, full_page: bool = True) -> bytes:
    """Screenshot of a page (all of it, unless ``full_page`` is False) or of an element."""
    SHOTS.mkdir(parents=True, exist_ok=True)
    extra = {"full_page": full_page} if hasattr(target, "goto") else {}
    # A long page with three WebGL animations takes a while to capture in software rendering on
    # a busy machine (30 s, Playwright's default, ran out once): a generous limit, not a flake.
    return target.screenshot(path=str(SHOTS / f"{name}.png"), timeout=120_000, **extra)


def _pixel_spread(png: bytes) -> float:
    """Standard deviation of the grey levels of a PNG screenshot: ~0 for a blank area."""
    from PIL import Image

    grey = np.asarray(Image.open(io.BytesIO(png)).convert("L"), dtype=float)
    return float(grey.std())


@pytest.fixture(scope="module")
def book_url():
    """The built book served over HTTP on localhost (as a static host would)."""
    if not (BOOK_HTML / "results.html").is_file():
        _missing(f"the book is not built at {BOOK_HTML}: run `jupyter-book build book/` first")
    handler = functools.partial(_QuietHandler, directory=str(BOOK_HTML))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_address[1]}"
    server.shutdown()


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args) -> None:
        pass


def _images_decoded(pg) -> tuple[int, list[str]]:
    """(number of <img> in the article, those that did not decode)."""
    pg.wait_for_load_state("load")
    result = pg.evaluate(
        """() => [...document.querySelectorAll('article img, main img')].map(
            i => [i.getAttribute('src'), i.complete && i.naturalWidth > 0])"""
    )
    return len(result), [src for src, ok in result if not ok]


def test_every_book_page_loads_offline_with_its_images(page, book_url):
    skip = ("search.html", "genindex.html", "index.html")  # index.html redirects to intro.html
    pages = sorted(
        p.relative_to(BOOK_HTML).as_posix()
        for p in BOOK_HTML.rglob("*.html")
        if "_static" not in p.parts and p.name not in skip and p.parent.name != "cpu"
    )
    assert {"intro.html", "results.html"} <= set(pages) and len(
        [p for p in pages if p.startswith("notebooks/")]
    ) == 8
    typeset = 0
    for name in pages:
        response = page.goto(f"{book_url}/{name}")
        assert response is not None and response.ok, name
        count, broken = _images_decoded(page)
        assert not broken, f"{name}: images that did not load: {broken}"
        if page.locator(".math").count():  # MathJax, served by the book itself, typesets it
            page.wait_for_selector("mjx-container", state="attached", timeout=180_000)
            typeset += 1
        if name.startswith("notebooks/"):
            _shot(page, "book_" + Path(name).stem, full_page=False)  # the page's first screen
            if name != "notebooks/04_model.html":  # 04 prints its checks; it draws no figure
                assert count > 0, f"{name}: no figure on the page"
    assert typeset >= 5, f"math typeset on only {typeset} pages"
    page.goto(f"{book_url}/intro.html")
    _shot(page, "book_intro")
    assert not page.external, f"pages fetched from the network: {sorted(set(page.external))}"


def test_the_directives_page_shows_policies_that_wipe(page, book_url):
    """The book is built in full mode on the published policies: notebook 06's page shows its
    rollout grid's task success and the speed slider's stroke durations at the three levels."""
    page.goto(f"{book_url}/notebooks/06_directives.html")
    text = page.locator("article").inner_text()
    if "(cpu) policies of training seeds (0, 1, 2)" not in text:
        _missing("the book was built in quick mode: nothing here wipes (CI builds it in full)")
    tsr = re.search(r"task success rate (\d+)%", text)
    assert tsr and int(tsr.group(1)) >= 90, tsr
    for speed, nominal in (("0.0", 6.0), ("0.5", 4.0), ("1.0", 2.0)):
        line = re.search(
            rf"speed slider {speed} \(force 0.5\): \[([\d. ]+)\] s per stroke over training "
            r"seeds \(demonstrated pace ([\d.]+) s\)",
            text,
        )
        assert line, f"no speed-slider line for {speed}"
        durations, target = [float(x) for x in line.group(1).split()], float(line.group(2))
        assert abs(target - nominal) <= 0.1 * nominal, (speed, target)  # 6 / 4 / 2 s demonstrated
        assert abs(np.mean(durations) - target) <= 0.15 * target, (speed, durations)
    _shot(page, "book_06_full")


def test_results_page_shows_table_figures_and_meshcat(page, book_url):
    page.goto(f"{book_url}/results.html")
    count, broken = _images_decoded(page)
    # adherence, profiles, seeds, unseen, response, interference, and the study's three
    assert count == 9 and not broken, f"{count} images, broken: {broken}"
    assert "Three training seeds per cell" in page.locator("article").inner_text()
    tables = page.locator("article table")
    assert tables.count() >= 2  # ours and the paper's Table II (and interference, unseen levels)
    ours, paper = tables.nth(0).inner_text(), tables.nth(1).inner_text()
    for label in ("Baseline", "No z_u", "Decoder conditioned", "Bi-MoDe"):
        assert label in ours and label in paper
    assert "0.036" in paper and "0.968" in paper  # the paper's Bi-MoDe physical MDE and slope
    _shot(page.locator("article table").first, "results_table")
    _shot(page, "results_page")

    assert page.locator("article iframe.bimode-explorer").count() == 1  # the static sliders
    frames = page.locator("article iframe:not(.bimode-explorer)")
    assert frames.count() == 3  # the meshcat animations, one per force level
    for i in range(3):
        element = frames.nth(i)
        element.scroll_into_view_if_needed()
        frame = element.element_handle().content_frame()
        frame.wait_for_selector("canvas", timeout=180_000)
        frame.wait_for_function("() => window.viewer && window.viewer.renderer", timeout=180_000)
        gl = frame.evaluate(
            """() => { const gl = window.viewer.renderer.getContext();
                       const c = gl.canvas;
                       return {width: c.width, height: c.height, lost: gl.isContextLost(),
                               webgl2: typeof WebGL2RenderingContext !== 'undefined'
                                       && gl instanceof WebGL2RenderingContext,
                               renderer: gl.getParameter(gl.RENDERER)}; }"""
        )
        assert gl["width"] > 100 and gl["height"] > 100 and not gl["lost"], gl
        time.sleep(1.0)  # a few animation frames
        png = _shot(element, f"results_meshcat_{i}")
        assert _pixel_spread(png) > 5.0, f"iframe {i}: the canvas drew nothing ({gl})"
    assert not page.external, f"fetched from the network: {sorted(set(page.external))}"
    assert not page.errors, f"script errors: {page.errors}"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def jupyterlab(tmp_path):
    """JupyterLab on localhost serving a copy of notebook 06 (so the repository's copy stays
    cleared); yields (base URL, token). Quick mode, as in CI; the kernel draws inline."""
    try:
        import jupyterlab  # noqa: F401
    except ImportError:
        _missing("JupyterLab is not installed (pip install '.[test]')")
    work = tmp_path / "lab"
    work.mkdir()
    shutil.copy(ROOT / "notebooks" / "06_directives.ipynb", work)
    port, token = _free_port(), secrets.token_hex(16)
    env = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"}
    env.update(
        BIMODE_EDU_QUICK="1",
        JUPYTER_CONFIG_DIR=str(tmp_path / "config"),
        JUPYTERLAB_SETTINGS_DIR=str(tmp_path / "settings"),
        JUPYTERLAB_WORKSPACES_DIR=str(tmp_path / "workspaces"),
    )
    # A fresh user: no news toast over the notebook (it would ask to fetch news from the web).
    news = tmp_path / "settings" / "@jupyterlab" / "apputils-extension"
    news.mkdir(parents=True)
    (news / "notification.jupyterlab-settings").write_text('{"fetchNews": "false"}')
    log = open(tmp_path / "jupyterlab.log", "w")  # closed in the finally below
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "jupyter",
            "lab",
            "--no-browser",
            f"--port={port}",
            "--ip=127.0.0.1",
            f"--IdentityProvider.token={token}",
            f"--ServerApp.root_dir={work}",
            "--ServerApp.allow_root=True",
            "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate",
        ],
        cwd=work,
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 300  # a condition, with a limit generous on a busy machine
        while True:
            try:
                urllib.request.urlopen(f"{base}/api/status?token={token}", timeout=2)
                break
            except OSError:
                if proc.poll() is not None or time.monotonic() > deadline:
                    pytest.fail(
                        "JupyterLab did not start:\n"
                        + (tmp_path / "jupyterlab.log").read_text()[-3000:]
                    )
                time.sleep(0.5)
        yield base, token
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
        log.close()
    # Nothing the lab started (its kernel, the kernel's meshcat server) outlives it.
    deadline = time.monotonic() + 120
    while (left := _started_with(env["JUPYTER_CONFIG_DIR"])) and time.monotonic() < deadline:
        time.sleep(0.5)
    assert not left, f"still running after JupyterLab ended: {left}"


def _started_with(config_dir: str) -> list[str]:
    """Live processes (not zombies) whose environment names this JUPYTER_CONFIG_DIR (Linux)."""
    found = []
    for proc in Path("/proc").glob("[0-9]*"):
        try:
            environ = (proc / "environ").read_bytes().split(b"\0")
            state = (proc / "stat").read_text().rsplit(")", 1)[1].split()[0]
            cmdline = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode()[:120]
        except OSError:
            continue
        if state != "Z" and f"JUPYTER_CONFIG_DIR={config_dir}".encode() in environ:
            found.append(f"{proc.name}: {cmdline}")
    return found


def _status_text(pg) -> str:
    """The explorer's status line (the widget's HTML that starts with the rollout's z_c)."""
    return pg.locator(".widget-html-content", has_text="z_c =").last.inner_text()


def test_jupyterlab_force_slider_reruns_the_rollout(page, jupyterlab):
    base, token = jupyterlab
    page.set_default_timeout(180_000)
    page.goto(f"{base}/lab/tree/06_directives.ipynb?token={token}&reset")
    page.wait_for_selector(".jp-Notebook .jp-Cell", timeout=300_000)
    # A fresh JupyterLab may ask which kernel to start: a user takes the notebook's own.
    select = page.locator(".jp-Dialog button", has_text="Select")
    kernel_idle = page.locator(".jp-StatusBar-TextItem", has_text="Python 3 (ipykernel) | Idle")
    deadline = time.monotonic() + 300
    while not kernel_idle.count() and time.monotonic() < deadline:
        if select.count() and select.first.is_visible():
            select.first.click()
        time.sleep(0.5)
    page.locator(".lm-MenuBar-itemLabel", has_text="Run").first.click()
    page.locator(".lm-Menu-itemLabel", has_text="Run All Cells").first.click()
    # Wait until every code cell ran (each prompt numbered), or one raised.
    deadline = time.monotonic() + 600
    while True:
        prompts = page.evaluate(
            "() => [...document.querySelectorAll('.jp-CodeCell .jp-InputPrompt')]"
            ".map(p => p.textContent)"
        )
        raised = [
            o for o in page.locator(".jp-OutputArea-output").all_inner_texts() if "Traceback" in o
        ]
        done = prompts and all(re.search(r"\[\d+\]", p) for p in prompts)
        if select.count() and select.first.is_visible():
            select.first.click()
        if done or raised or time.monotonic() > deadline:
            break
        time.sleep(2.0)
    if not done or raised:
        _shot(page, "lab_failed")
        pytest.fail(
            f"the notebook did not run through (prompts {prompts}): "
            f"{raised[0][-2000:] if raised else 'timed out'}"
        )

    cell = page.locator(
        ".jp-CodeCell", has=page.locator(".widget-slider", has_text="force y_phys")
    ).last
    slider = cell.locator(".widget-slider", has_text="force y_phys")
    slider.scroll_into_view_if_needed()
    readout = slider.locator(".widget-readout")
    before_value, before_status = readout.inner_text(), _status_text(page)
    assert before_value == "1.00"  # the notebook's last cell set it from code
    before_plot = cell.locator("img").last.get_attribute("src")
    # The live 3-D view: the kernel's meshcat viewer in an iframe inside the explorer.
    viewer = cell.locator(".widget-html-content iframe")
    assert viewer.count() == 1 and "/static/" in viewer.get_attribute("src")
    _shot(cell, "lab_before")

    # Drag the handle to the track's first quarter and release, as a hand would; on a loaded
    # machine a drag can land before the page follows the mouse: a hand that sees the slider
    # unmoved drags again (the readout is the condition, not a pause).
    handle = slider.locator(".noUi-handle")
    for _ in range(3):
        track = slider.locator(".noUi-target").bounding_box()
        box = handle.bounding_box()
        page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
        page.mouse.down()
        page.mouse.move(track["x"] + 0.25 * track["width"], box["y"] + box["height"] / 2, steps=12)
        page.mouse.up()
        deadline = time.monotonic() + 30
        while readout.inner_text() == before_value and time.monotonic() < deadline:
            time.sleep(0.25)
        if readout.inner_text() != before_value:
            break
    if readout.inner_text() == before_value:
        _shot(cell, "lab_drag_failed")
        pytest.fail(f"three drags left the force slider at {before_value}")

    page.wait_for_function(
        """([before]) => { const s = [...document.querySelectorAll('.widget-html-content')]
                             .filter(e => e.textContent.includes('z_c ='));
                           return s.length && s[s.length - 1].textContent !== before; }""",
        arg=[page.locator(".widget-html-content", has_text="z_c =").last.text_content()],
        timeout=300_000,
    )
    after_value, after_status = readout.inner_text(), _status_text(page)
    assert float(after_value) < 0.5, f"the slider reads {after_value} after the drag"
    assert after_status != before_status
    # z_c's physical component follows the force directive.
    zc = [
        float(s.split("z_c = (")[1].split(")")[0].split(",")[1])
        for s in (before_status, after_status)
    ]
    assert zc[0] != zc[1], (before_status, after_status)
    # The status line is set before the figure is redrawn: give the plot a moment to follow.
    deadline = time.monotonic() + 300
    while cell.locator("img").last.get_attribute("src") == before_plot:
        assert time.monotonic() < deadline, "the rollout plot did not change"
        time.sleep(0.5)
    _shot(cell, "lab_after")
    assert not page.external, f"fetched from the network: {sorted(set(page.external))}"


def _explorer_data() -> dict:
    """The explorer's data the book was built from: the published record of it."""
    from bimode_edu.learning.policy import INDEX_FILE, published_dirs

    root = next(p for p in published_dirs("cpu") if (p / INDEX_FILE).is_file())
    index = json.loads((root / INDEX_FILE).read_text())
    name = next(n for n in index["evaluations"] if n.endswith("-explorer.json"))
    return json.loads((root / "evaluations" / name).read_text())


@pytest.mark.parametrize("where", ["results.html", "notebooks/06_directives.html"])
def test_the_static_sliders_show_each_points_stored_rollout(page, book_url, where):
    """Without a kernel: each slider moved to several values, the numbers, the traces and the
    top view change to that grid point's stored rollout; nothing is fetched from the network;
    the page's first paint is measured."""
    data = _explorer_data()
    page.goto(f"{book_url}/{where}")
    paint = page.evaluate(
        "() => (performance.getEntriesByName('first-contentful-paint')[0] || {}).startTime"
    )
    frame = page.frame_locator("iframe.bimode-explorer").first
    frame.locator("#bx-readout").wait_for(timeout=60_000)
    seen_traces, seen_tops = set(), set()
    for speed, force in ((0.5, 0.5), (1.0, 0.5), (0.0, 0.5), (0.25, 0.75), (0.75, 0.0), (1.0, 1.0)):
        for name, value in (("speed", speed), ("force", force)):
            slider = frame.locator(f"#bx-{name}")
            slider.fill(str(value))
            slider.dispatch_event("input")
        stored = data["points"][f"{speed:g},{force:g}"]["features"]
        shown_duration = float(frame.locator("#bx-duration").inner_text())
        shown_press = float(frame.locator("#bx-press").inner_text())
        assert shown_duration == pytest.approx(stored["temporal"], abs=0.006), (speed, force)
        assert shown_press == pytest.approx(stored["physical"], abs=0.0006), (speed, force)
        marker = frame.locator("#bx-point-physical").get_attribute("data-value")
        assert float(marker) == pytest.approx(stored["physical"], abs=1e-4)
        seen_traces.add(frame.locator("#bx-trace-joint1").get_attribute("d"))
        seen_tops.add(_shot(frame.locator("#bx-top"), f"explorer_{speed:g}_{force:g}"))
    assert len(seen_traces) == 6 and len(seen_tops) >= 5  # every point drew its own rollout
    # First paint, measured (the engineering notes give it on an idle machine); the bound only
    # catches a page that hangs, since a loaded CI machine takes seconds
    print(f"first contentful paint of {where}: {paint} ms")
    assert paint is not None and paint < 30_000, f"first paint after {paint} ms"
    assert not page.errors, page.errors
    assert not page.external, f"fetched from the network: {sorted(set(page.external))}"


def test_the_results_page_sizes_its_explorer_frame_as_the_notebooks_do():
    """The Results page's explorer frame (no browser needed) carries the notebooks' handler that
    sizes the frame to its content."""
    from bimode_edu.ui.explorer import FIT_FRAME_ONLOAD

    assert f'onload="{FIT_FRAME_ONLOAD}"' in (ROOT / "book" / "results.md").read_text()


#: Each table, code block and frame of the article: what it shows and whether it hides any of it.
#: A table scrolls in its container (the theme's .pst-scrollable-table-container), a frame's
#: content in the frame's document. Closed folds (the exercises' solutions) are opened first.
_FIT_JS = r"""() => {
  document.querySelectorAll('article details').forEach((d) => { d.open = true; });
  const art = document.querySelector('article.bd-article');
  const vw = document.documentElement.clientWidth;
  const column = art.getBoundingClientRect().right - parseFloat(getComputedStyle(art).paddingRight);
  const px = (v) => parseFloat(v) || 0;
  const scroller = (e) => {
    for (let x = e; x && x !== art; x = x.parentElement) {
      const o = getComputedStyle(x).overflowX;
      if (o === 'auto' || o === 'scroll') return x;
    }
    return e;
  };
  const shown = [...art.querySelectorAll('table, pre, iframe')].filter((e) => e.checkVisibility());
  return shown.map((e, i) => {
    e.dataset.fitIndex = i;
    const box = e.tagName === 'TABLE' ? scroller(e) : e, cs = getComputedStyle(box);
    const r = box.getBoundingClientRect();
    const text = (e.innerText || e.title || '').trim().replace(/\s+/g, ' ');
    const item = {
      i, tag: e.tagName, right: r.right, vw, column, label: `${e.tagName} "${text.slice(0, 60)}"`,
      sw: box.scrollWidth, cw: box.clientWidth, sh: box.scrollHeight, ch: box.clientHeight,
      ox: cs.overflowX, oy: cs.overflowY,
      // the scrollbars' own thickness: what is left of the box once the borders are taken away
      barH: box.offsetHeight - box.clientHeight - px(cs.borderTopWidth) - px(cs.borderBottomWidth),
      barW: box.offsetWidth - box.clientWidth - px(cs.borderLeftWidth) - px(cs.borderRightWidth),
    };
    if (e.tagName === 'IFRAME') {
      const d = e.contentDocument && e.contentDocument.documentElement;
      item.doc = d ? [d.scrollWidth, d.scrollHeight] : null;
    }
    if (e.tagName === 'TABLE' && box.scrollWidth > box.clientWidth + 1) {
      // scrolled to its right end, the row labels (each row's first cell) are still in the box
      const was = box.scrollLeft;
      box.scrollLeft = box.scrollWidth;
      const left = box.getBoundingClientRect().left + px(cs.borderLeftWidth);
      item.labelsLost = [...e.rows].map((row) => row.cells[0]).filter((c) => {
        const b = c.getBoundingClientRect();
        return b.left < left - 1 || b.right > left + box.clientWidth + 1;
      }).map((c) => c.innerText.trim().slice(0, 30));
      box.scrollLeft = was;
    }
    return item;
  });
}"""
#: Whether what is at the right end of an element's box (inside the screen) is the element itself:
#: None, or what covers it.
_COVERED_JS = """e => {
  const s = e.closest('.pst-scrollable-table-container') || e, r = s.getBoundingClientRect();
  const y = Math.min(Math.max(r.top + r.height / 2, 80), innerHeight - 20);
  const top = document.elementFromPoint(
    Math.min(r.right, document.documentElement.clientWidth) - 20, y);
  if (s === top || s.contains(top)) return null;
  return top ? top.tagName + '.' + top.className : 'nothing';
}"""


def _hidden_content(item: dict) -> str | None:
    """Why a table, code block or frame (an item of ``_FIT_JS``) hides some of its content with no
    visible way to reach it; None when it does not."""
    if item["tag"] == "IFRAME":
        if item["doc"] is None:
            return "its document cannot be read"
        width, height = item["doc"]
        if width > item["cw"] + 1 or height > item["ch"] + 1:
            return f"content {width} x {height} px in a {item['cw']} x {item['ch']} px frame"
        return None
    scrolls = ("auto", "scroll")
    if item["sw"] > item["cw"] + 1 and not (item["ox"] in scrolls and item["barH"] > 0):
        return f"{item['sw']} px of content in {item['cw']} px, no horizontal scrollbar"
    if item["sh"] > item["ch"] + 1 and not (item["oy"] in scrolls and item["barW"] > 0):
        return f"{item['sh']} px of content in {item['ch']} px, no vertical scrollbar"
    if item.get("labelsLost"):
        return f"scrolled to the right, its row labels leave the view: {item['labelsLost']}"
    if item["right"] > item["vw"] + 1:
        return f"past the page's right edge ({item['right']:.0f} > {item['vw']} px)"
    return None


WHERE_FITS = ["results.html", "intro.html", "notebooks/06_directives.html"]


@pytest.mark.parametrize("where", WHERE_FITS)
def test_wide_tables_and_printed_lines_stay_within_the_page(page, book_url, where):
    """At 1280 x 800 px no table, code block or frame hides content without a visible way to reach
    it: each fits, or scrolls with a scrollbar that takes room (a table keeping its row labels in
    view); a frame is as tall as its content; whatever reaches past the text column into the
    margin (the theme's full width) is not covered there; no printed line shows raw HTML and no
    widget is left as a blank."""
    page.set_viewport_size({"width": 1280, "height": 800})
    page.goto(f"{book_url}/{where}")
    page.wait_for_load_state("load")
    if page.locator(".math").count():  # typeset math changes the tables' widths
        page.wait_for_selector("mjx-container", state="attached", timeout=180_000)
    overflow = page.evaluate(
        """() => [document.documentElement.scrollWidth, document.documentElement.clientWidth]"""
    )
    assert overflow[0] <= overflow[1] + 1, f"{where}: the page scrolls sideways ({overflow})"
    # A frame takes its content's height once its document has loaded: give it a moment.
    deadline = time.monotonic() + 60
    while True:
        items = page.evaluate(_FIT_JS)
        hidden = [(it["label"], why) for it in items if (why := _hidden_content(it))]
        frames = [it for it in items if it["tag"] == "IFRAME" and _hidden_content(it)]
        if not frames or time.monotonic() > deadline:
            break
        time.sleep(0.5)
    assert items, f"{where}: no table, code block or frame found"
    assert not hidden, f"{where}: content hidden at 1280 px: {hidden}"
    # What reaches into the margin (the theme's full-width content) is not covered there: the
    # theme folds the in-page contents away while it is on the screen.
    for it in items:
        if it["right"] <= it["column"] + 1:
            continue
        element = page.locator(f'[data-fit-index="{it["i"]}"]')
        element.evaluate("e => e.scrollIntoView({block: 'center'})")
        time.sleep(0.8)  # the theme's fold takes 0.4 s
        on_top = element.evaluate(_COVERED_JS)
        assert on_top is None, f"{where}: {it['label']} is covered in the margin by {on_top}"
    printed = page.locator("article .cell_output").all_inner_texts()
    raw = [t[:80] for t in printed if re.search(r"</?b>", t)]
    assert not raw, f"{where}: printed output shows raw HTML tags: {raw}"
    blank = page.locator(
        'article .cell_output script[type="application/vnd.jupyter.widget-view+json"]'
    ).count()
    assert blank == 0, f"{where}: {blank} widget output(s) left blank in the static page"

    # What a reader sees there, one screen each.
    stem = Path(where).stem
    if stem == "results":
        _fit_shot(page, _item(items, "TABLE", "Decoder cond."), "fit_results_table_ii")
        leverage = _item(items, "TABLE", "departure, speed 0")
        _fit_shot(page, leverage, "fit_results_leverage_scrolled", scroll_to_end=True)
        _fit_shot(page, _item(items, "IFRAME", "directive explorer"), "fit_results_explorer")
    elif stem == "intro":
        _fit_shot(page, _item(items, "PRE", "pip install torch"), "fit_intro_code")
    else:
        _fit_shot(page, _item(items, "IFRAME", "directive explorer"), "fit_06_explorer")
        status = page.locator("article .cell_output", has_text="this machine's rollout (live)")
        assert status.count() >= 1, "notebook 06: the status line is not on the page"
        status.first.evaluate("e => e.scrollIntoView({block: 'center'})")
        _shot(page, "fit_06_status_line", full_page=False)


def _item(items: list[dict], tag: str, text: str) -> int:
    """The ``_FIT_JS`` index of the first item of this tag whose label holds ``text``."""
    return next(it["i"] for it in items if it["tag"] == tag and text in it["label"])


def _fit_shot(page, index: int, name: str, scroll_to_end: bool = False) -> None:
    """A screenshot of the screen with item ``index`` of ``_FIT_JS`` at its top (below the sticky
    header); ``scroll_to_end``: its scroll box scrolled to the right end first."""
    element = page.locator(f'[data-fit-index="{index}"]')
    element.evaluate("e => e.scrollIntoView({block: 'start'})")
    page.evaluate("() => window.scrollBy(0, -70)")
    if scroll_to_end:
        element.evaluate(
            "e => { const s = e.closest('.pst-scrollable-table-container') || e;"
            " s.scrollLeft = s.scrollWidth; }"
        )
    time.sleep(0.8)  # the theme folds the in-page contents away in 0.4 s
    _shot(page, name, full_page=False)
