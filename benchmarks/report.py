"""Report pages and the UI's run list: how long the demo run's page takes and how big it is, and how fast the
run list answers with 10,000 stored runs (unfiltered, filtered cold and filtered warm).

    .venv/bin/python benchmarks/report.py [--runs 10000]
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10_000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()

    import warnings

    warnings.filterwarnings("ignore", message=".*httpx.*")
    from starlette.testclient import TestClient

    from twinframe.flows import api
    from twinframe.flows.engine.store import ArtifactStore
    from twinframe.flows.report import records
    from twinframe.flows.report.run_page import run_report
    from twinframe.flows.ui.app import create_app

    with tempfile.TemporaryDirectory() as tmp:
        store = ArtifactStore(Path(tmp) / "store")
        res = api.execute(api.load(REPO / "configs" / "hammer_nail.yaml"), store=store, use_prefect=False)
        if res.error:
            print(f"the demo run failed: {res.error}", file=sys.stderr)
            return 1
        rec = records.find_run(store, res.run.run_id)
        times, size = [], 0
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            size = len(run_report(store, records.find_run(store, rec["run_id"])).encode())
            times.append(time.perf_counter() - t0)
        report_s, first_s = statistics.median(times), times[0]

        # 10,000 run records shaped like the demo's, of two configs, some failed
        t0 = time.perf_counter()
        base = json.dumps(rec)
        for i in range(args.runs):
            r = json.loads(base)
            r["run_id"] = time.strftime("%Y%m%d-%H%M%S", time.gmtime(1_600_000_000 + i)) + f"-{i:06x}"
            r["started"], r["finished"] = 1_600_000_000 + i, 1_600_000_002 + i
            r["config"] = "/configs/a.yaml" if i % 3 else "/configs/b.yaml"
            r["status"] = "failed" if i % 7 == 0 else "ok"
            (store.runs / f"{r['run_id']}.json").write_text(json.dumps(r))
        fill_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        store.records.runs(limit=1)           # records saved by runs are indexed as they are saved; these were not
        index_s = time.perf_counter() - t0
        records._ROWS.clear()
        client = TestClient(create_app(store))     # no lifespan: every cache starts cold
        timed = {}
        for label, url in (("list", "/"), ("list_page_100", "/?offset=5000"), ("filtered_cold", "/?config=b.yaml&status=failed"),
                           ("filtered_warm", "/?config=b.yaml&status=failed"), ("list_warm", "/")):
            t0 = time.perf_counter()
            resp = client.get(url)
            timed[label] = time.perf_counter() - t0
            assert resp.status_code == 200, resp.text[:300]
        t0 = time.perf_counter()
        client.get(f"/runs/{rec['run_id']}")
        ui_run_s = time.perf_counter() - t0

    print(f"report of the demo run: {size / 1e6:.2f} MB, {report_s:.3f} s median of {args.repeats} "
          f"(first, with plotly.js packed: {first_s:.3f} s)")
    print(f"{args.runs} stored runs (written in {fill_s:.1f} s); GET timings through the UI app:")
    print(f"  {'request':<16} {'seconds':>8}")
    for k, v in timed.items():
        print(f"  {k:<16} {v:>8.3f}")
    print(f"  {'run page':<16} {ui_run_s:>8.3f}")
    print(f"indexing the records written behind the store's back (once; runs index their own): {index_s:.3f} s")
    print(f"RESULT report page_bytes={size} page_s={report_s:.4f} first_page_s={first_s:.4f} runs={args.runs} "
          + " ".join(f"{k}_s={v:.4f}" for k, v in timed.items()) + f" ui_run_page_s={ui_run_s:.4f} index_s={index_s:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
