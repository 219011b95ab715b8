"""Regenerate the README's screenshot of a run report (docs/images/report.png) from the demo run.

    .venv/bin/python scripts/screenshot_report.py [--out docs/images/report.png]

Runs the demo config into a temporary store, writes its report, and photographs it with headless
Chromium (the system's own, as the browser tests use) through Playwright.
"""
from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "images" / "report.png")
    ap.add_argument("--config", type=Path, default=REPO / "configs" / "hammer_nail.yaml")
    args = ap.parse_args()
    exe = next((p for p in ("/usr/lib/chromium/chromium", shutil.which("chromium")) if p and Path(p).exists()), None)
    if exe is None:
        print("needs the system's chromium (Debian: apt-get install chromium)", file=sys.stderr)
        return 2
    from playwright.sync_api import sync_playwright

    from twinframe.flows import api
    from twinframe.flows.engine.store import ArtifactStore
    from twinframe.flows.report import records
    from twinframe.flows.report.run_page import run_report

    with tempfile.TemporaryDirectory() as tmp:
        store = ArtifactStore(Path(tmp) / "store")
        res = api.execute(api.load(args.config), store=store, use_prefect=False)
        if res.error:
            print(f"the demo run failed: {res.error}", file=sys.stderr)
            return 1
        page_file = Path(tmp) / "report.html"
        page_file.write_text(run_report(store, records.find_run(store, res.run.run_id)))
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=exe, args=["--no-sandbox", "--use-angle=swiftshader",
                                                                   "--enable-unsafe-swiftshader"])
            page = browser.new_page(viewport={"width": 1200, "height": 1500}, device_scale_factor=1)
            page.goto(page_file.as_uri())
            page.wait_for_selector("#scene3d[data-drawn=yes]", timeout=60_000)
            args.out.parent.mkdir(parents=True, exist_ok=True)
            # the twins with their boxes, masks and scores, then the registration in 3D
            top = page.locator("#twins").bounding_box()["y"] - 10
            bottom = page.locator("#registration").bounding_box()
            page.screenshot(path=str(args.out), full_page=True, clip={"x": 0, "y": top, "width": 1200,
                                                      "height": bottom["y"] + bottom["height"] - top + 10})
            browser.close()
    print(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
