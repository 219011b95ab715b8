"""The report page and the UI as a person sees them: headless Chromium (Debian's own) driven by Playwright.

Skipped when the system has no chromium or Playwright is not installed (`make setup` installs both).
"""
from __future__ import annotations

import shutil
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from twinframe.flows import api
from twinframe.flows.engine.store import ArtifactStore
from twinframe.flows.report import records
from twinframe.flows.report.run_page import run_report

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
DEMO = REPO / "configs" / "hammer_nail.yaml"


def chromium_path() -> str | None:
    for p in ("/usr/lib/chromium/chromium", shutil.which("chromium"), shutil.which("chromium-browser")):
        if p and Path(p).exists():
            return p
    return None


@pytest.fixture(scope="module")
def browser():
    sync_api = pytest.importorskip("playwright.sync_api")
    exe = chromium_path()
    if exe is None:
        pytest.skip("no system chromium (Debian: apt-get install chromium; `make setup` does it)")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=exe, headless=True,
                              args=["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"])
        yield b
        b.close()


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The demo run, then the same config with `--set stages.twin.seed=3` up to detect, in one store."""
    store = ArtifactStore(tmp_path_factory.mktemp("browser") / "store")
    first = api.execute(api.load(DEMO), store=store, use_prefect=False)
    second = api.execute(api.load(DEMO, ["stages.twin.seed=3"]), store=store, use_prefect=False, to_stage="detect")
    assert first.error is None and second.error is None
    return store, first.run.run_id, second.run.run_id


def open_page(browser, url: str):
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    errors: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url)
    return page, errors


def test_report_page_loads_clean_with_twins_overlays_3d_and_stage_details(browser, runs, tmp_path):
    store, run_id, _ = runs
    html = tmp_path / "run.html"
    html.write_text(run_report(store, records.find_run(store, run_id)))
    page, errors = open_page(browser, html.as_uri())
    page.wait_for_selector("#scene3d[data-drawn=yes]", timeout=60_000)
    assert errors == []
    loaded = page.eval_on_selector_all("figure.twin img", "els => els.map(e => e.complete && e.naturalWidth > 0)")
    assert loaded == [True] * 8                      # four twin images and four mask layers
    boxes = page.eval_on_selector_all("figure.twin rect.box", "els => els.map(e => e.getBBox().width)")
    assert len(boxes) == 4 and all(w > 1 for w in boxes)
    shot = page.locator("#scene3d canvas").first.screenshot()
    import cv2
    img = cv2.imdecode(np.frombuffer(shot, np.uint8), cv2.IMREAD_COLOR)
    drawn = np.any(np.abs(img.astype(int) - img[0, 0].astype(int)) > 30, axis=2).mean()
    assert drawn > 0.005, f"the 3D view drew {drawn:.4f} of its pixels"
    orange = ((img[..., 2] > 200) & (img[..., 1] > 100) & (img[..., 1] < 180) & (img[..., 0] < 80)).sum()
    assert orange > 20                               # the labelled feature points (orange) are drawn
    stage = page.locator("details.stage[data-stage=register]")
    assert stage.get_attribute("open") is None and not stage.locator("text=cache key").is_visible()
    stage.locator("summary").click()
    assert stage.get_attribute("open") is not None and stage.locator("text=cache key").is_visible()
    page.close()


@pytest.fixture(scope="module")
def ui(runs):
    import uvicorn

    from twinframe.flows.ui.app import create_app
    store = runs[0]
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(create_app(store), host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 20
    while not server.started and time.monotonic() < deadline:
        time.sleep(0.05)
    assert server.started
    yield f"http://127.0.0.1:{port}"
    server.should_exit = True
    thread.join(10)


def test_ui_lists_the_demo_run_and_its_diff_names_the_changed_setting(browser, runs, ui):
    _, first, second = runs
    page, errors = open_page(browser, ui + "/")
    rows = page.eval_on_selector_all("#run-list tbody tr", "els => els.map(e => e.dataset.run)")
    assert rows == [second, first]                   # newest first
    page.locator(f"tr[data-run='{second}'] a.diff").click()
    page.wait_for_selector("#changes")
    changed = page.eval_on_selector_all("#changes tr.changed td:nth-child(3)", "els => els.map(e => e.textContent)")
    assert "stages.twin.seed" in changed
    reran = dict(page.eval_on_selector_all("#reruns tbody tr", "els => els.map(e => [e.cells[0].textContent, "
                                                                "e.cells[2].textContent])"))
    assert reran["interpret"] == "cached" and reran["twin"] == "ran"
    page.goto(f"{ui}/runs/{first}")
    page.wait_for_selector("#scene3d[data-drawn=yes]", timeout=60_000)
    page.locator("details.stage[data-stage=frame] summary").click()
    page.locator("details.stage[data-stage=frame] a.lineage").first.click()
    page.wait_for_selector("#lineage g.node")
    labels = page.eval_on_selector_all("#lineage g.node text:first-of-type", "els => els.map(e => e.textContent)")
    assert {"input.cloud", "interpret.taskspec", "register.registration"} <= set(labels)
    assert page.locator("#lineage line.edge").count() >= len(labels) - 1
    page.goto(f"{ui}/?flow=pointing")
    assert page.eval_on_selector_all("#run-list tbody tr", "els => els.length") == 0
    assert errors == []
    page.close()


def test_batch_table_sorts_on_a_click_and_links_each_run(browser, runs, tmp_path):
    store, first, second = runs
    rng = np.random.default_rng(7)
    seconds = rng.uniform(0.1, 9.0, size=2).round(2).tolist()      # the table shows two decimals
    rows = [{"label": "a", "status": "ok", "run_id": first, "seconds": seconds[0]},
            {"label": "b", "status": "ok", "run_id": second, "seconds": seconds[1]},
            {"label": "c", "status": "failed", "run_id": "", "seconds": 0.05, "error": "no task matches 'sandwich'"}]
    from twinframe.flows.report.batch_page import batch_report
    bid = records.save_batch(store, "sorting", rows, time.time())
    html = tmp_path / "batch.html"
    html.write_text(batch_report(store, records.find_batch(store, bid)))
    page, errors = open_page(browser, html.as_uri())
    header = page.locator("#batch-runs th", has_text="seconds")
    order = "els => els.map(e => e.cells[6].textContent)"
    header.click()
    assert [float(x) for x in page.eval_on_selector_all("#batch-runs tbody tr", order)] == sorted(seconds + [0.05])
    header.click()
    assert [float(x) for x in page.eval_on_selector_all("#batch-runs tbody tr", order)] == sorted(seconds + [0.05])[::-1]
    assert page.locator(f"a[href='{first}.html']").count() == 1
    assert page.locator("#batch-runs img.thumb").count() == 2
    assert errors == []
    page.close()
