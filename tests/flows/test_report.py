"""Report pages and their data: the run page of the demo, the pointing page, batches, run lists, diffs, lineage."""
from __future__ import annotations

import json
import re
import time
from pathlib import Path

import numpy as np
import pytest

from twinframe.core.errors import ConfigError
from twinframe.flows import api, inspect
from twinframe.flows.cli.main import main
from twinframe.flows.engine.store import ArtifactStore
from twinframe.flows.inspect import lineage_in_run
from twinframe.flows.report import records, scene3d
from twinframe.flows.report.batch_page import batch_report
from twinframe.flows.report.diff import diff_runs
from twinframe.flows.report.lineage_page import lineage_svg
from twinframe.flows.report.run_page import run_report

REPO = Path(__file__).resolve().parents[2]
DEMO = REPO / "configs" / "hammer_nail.yaml"
POINTING = REPO / "configs" / "pointing_demo.yaml"


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """The demo run (offline, without Prefect) in a store of this module's own."""
    store = ArtifactStore(tmp_path_factory.mktemp("report") / "store")
    res = api.execute(api.load(DEMO), store=store, use_prefect=False)
    assert res.error is None, res.error
    return store, records.find_run(store, res.run.run_id)


def test_demo_page_is_self_contained_small_and_in_the_flows_order(demo, tmp_path):
    store, rec = demo
    out = tmp_path / "run.html"
    t0 = time.perf_counter()
    assert main(["report", rec["run_id"][:12], "--to", str(out), "--store", str(store.root)]) == 0
    made_s = time.perf_counter() - t0
    text = out.read_text()
    assert out.stat().st_size < 5_000_000
    assert made_s < 10          # the figure people read is in benchmarks/report.py; this only catches a blow-up
    assert not re.search(r"""(src|href)=["']https?://""", text)          # nothing is fetched from the network
    ids = [m for m in re.findall(r'<section id="([a-z0-9-]+)"', text)]
    assert ids == ["summary", "task", "prompts", "twins", "feature", "registration", "frame", "stages"]
    assert text.count('<figure class="twin') == 4 and text.count('class="over mask"') == 4
    assert text.count('class="box"') == 4 and text.count("figure class=\"twin chosen\"") == 1
    for s in rec["stages"]:
        assert f'data-stage="{s["name"]}"' in text
        for digest in s["outputs"].values():
            assert f"twinframe artifacts show {digest[7:19]} --store {store.root}" in text


def test_scene_holds_the_cloud_the_aligned_twin_and_axes_at_the_frame(demo):
    store, rec = demo
    outs = {f"{s['name']}.{k}": d for s in rec["stages"] for k, d in s["outputs"].items()}
    reg, twin = store.get_artifact(outs["register.registration"]), store.get_artifact(outs["reconstruct.twin_feature"])
    frame = store.get_artifact(outs["frame.frame"])
    fig = scene3d.registration_figure(reg, twin, frame)
    names = [t["name"] for t in fig["data"]]
    assert names[0].startswith("real cloud") and names[1].startswith("aligned twin")
    assert names[2].startswith("feature points") and names[3:] == ["frame x", "frame y", "frame z (task direction)"]
    cloud = np.asarray(reg.labelled_cloud.points)
    lo, hi = cloud.min(0) - 1e-4, cloud.max(0) + 1e-4
    for t in fig["data"][:3]:
        pts = np.column_stack([t["x"], t["y"], t["z"]])
        assert 0 < len(pts) <= scene3d.MAX_CLOUD_POINTS
        if not t["name"].startswith("aligned"):
            assert np.all((pts >= lo) & (pts <= hi))
    for t, axis in zip(fig["data"][3:], (frame.x_axis, frame.y_axis, frame.z_axis)):
        start, end = np.array([t["x"][0], t["y"][0], t["z"][0]]), np.array([t["x"][1], t["y"][1], t["z"][1]])
        assert np.allclose(start, frame.origin)
        assert np.allclose((end - start) / np.linalg.norm(end - start), axis, atol=1e-9)
    assert scene3d.registration_figure(reg, twin, frame) == fig         # same run, same page


def test_pointing_page_draws_the_answered_quadrant_and_its_centroid(tmp_path):
    store = ArtifactStore(tmp_path / "store")
    res = api.execute(api.load(POINTING), store=store, use_prefect=False)
    assert res.error is None, res.error
    text = run_report(store, records.find_run(store, "latest"))
    label = res.summary["quadrant"]
    assert f'id="quadrant-label">{label}<' in text
    cx, cy = (float(v) for v in re.search(r'class="centroid" cx="([-\d.]+)" cy="([-\d.]+)"', text).groups())
    m = re.search(r'class="quadrant" d="M ([-\d.]+) ([-\d.]+) ', text)
    wx, wy = float(m.group(1)), float(m.group(2))
    right, up = cx > wx, cy < wy                   # the dot lies in the answered quadrant of the wheel
    assert label == f"{'upper' if up else 'lower'}_{'right' if right else 'left'}"
    assert 'id="dispatch"' in text and "dry run" in text


def _fake_run(store: ArtifactStore, i: int, *, flow="feature", status="ok", config="/cfg/a.yaml", seed=0) -> str:
    run_id = time.strftime("%Y%m%d-%H%M%S", time.gmtime(1_700_000_000 + i)) + f"-{i:06x}"
    parts = {"stage": "twin", "code": "1-abc", "settings": {"seed": seed, "views": 4}, "backend": {"kind": "procedural"},
             "reads": {}, "inputs": {"interpret.taskspec": "sha256:" + "1" * 64}}
    rec = {"run_id": run_id, "flow": flow, "config": config, "started": 1_700_000_000 + i,
           "finished": 1_700_000_001.5 + i, "status": status, "error": "boom" if status == "failed" else "",
           "overrides": [f"stages.twin.seed={seed}"] if seed else [],
           "stages": [{"name": "twin", "status": "ran", "seconds": 0.5, "outputs": {}, "reason": "first run",
                       "key": "sha256:" + "2" * 64, "key_parts": parts}], "summary": {}}
    store.save_run(rec)
    return run_id


def test_run_list_pages_newest_first_and_filters(tmp_path):
    store = ArtifactStore(tmp_path / "store")
    rng = np.random.default_rng(4)
    kinds = [(str(rng.choice(["feature", "pointing"])), str(rng.choice(["ok", "failed"])),
              str(rng.choice(["/c/a.yaml", "/c/b.yaml"]))) for _ in range(60)]
    ids = [_fake_run(store, i, flow=f, status=s, config=c) for i, (f, s, c) in enumerate(kinds)]
    page = records.list_runs(store, offset=0, limit=25)
    assert page.total == 60 and [r["run_id"] for r in page.rows] == ids[::-1][:25]
    page2 = records.list_runs(store, offset=50, limit=25)
    assert [r["run_id"] for r in page2.rows] == ids[::-1][50:]
    want = [i for i, k in zip(ids, kinds) if k[0] == "pointing" and k[1] == "failed" and "b.yaml" in k[2]]
    got = records.list_runs(store, flow="pointing", status="failed", config="b.yaml", limit=100)
    assert got.total == len(want) and [r["run_id"] for r in got.rows] == want[::-1]
    assert records.find_run(store, "latest")["run_id"] == ids[-1]
    assert records.find_run(store, ids[7][:-2])["run_id"] == ids[7]


def test_an_unknown_run_is_a_config_error_that_says_what_to_do(tmp_path):
    store = ArtifactStore(tmp_path / "store")
    with pytest.raises(ConfigError, match="holds no runs yet; run a config first"):
        records.find_run(store, "latest")
    _fake_run(store, 1)
    with pytest.raises(ConfigError, match="no stored run starts with '1999'"):
        records.find_run(store, "1999")
    assert main(["report", "1999", "--store", str(store.root)]) == 2


def test_diff_names_the_changed_setting_and_the_rerun(tmp_path):
    store = ArtifactStore(tmp_path / "store")
    a = records.find_run(store, _fake_run(store, 1, seed=0))
    b = records.find_run(store, _fake_run(store, 2, seed=3))
    d = diff_runs(a, b)
    assert d["same_config"] and d["overrides"] == ([], ["stages.twin.seed=3"])
    assert d["stages"][0]["changes"] == [("setting", "stages.twin.seed", "0", "3")]
    assert diff_runs(a, a)["stages"][0]["changes"] == []


def test_batch_record_is_found_by_its_id_or_a_run_of_it_and_paged(tmp_path):
    store = ArtifactStore(tmp_path / "store")
    rid = _fake_run(store, 3)
    rows = [{"label": "good", "status": "ok", "run_id": rid, "seconds": 1.25,
             "frame": {"feature_type": "plane", "origin": [0.1, 0.2, 0.3], "confidence": 0.87}},
            {"label": "bad", "status": "failed", "run_id": "", "seconds": 0.01, "error": "no task matches 'sandwich'"}]
    bid = records.save_batch(store, "sweep", rows, time.time())
    assert records.find_batch(store, bid)["runs"] == rows
    assert records.find_batch(store, rid[:-1])["batch_id"] == bid
    with pytest.raises(ConfigError, match="no batch or batch run matches"):
        records.find_batch(store, "zzz")
    text = batch_report(store, records.find_batch(store, "latest"))
    assert text.count("<tr data-run=") == 2 and f'href="{rid}.html"' in text
    assert "plane at [+0.100, +0.200, +0.300]" in text and "no task matches &#39;sandwich&#39;" in text


def test_lineage_graph_has_a_box_per_artifact_and_an_arrow_per_input(demo):
    store, rec = demo
    frame = next(s for s in rec["stages"] if s["name"] == "frame")["outputs"]["frame"]
    chain = inspect.lineage(store, frame)
    svg = lineage_svg(chain, frame)
    inputs = {d for e in chain for d in e["inputs"].values()}
    assert svg.count('<g class="node"') == len({e["digest"] for e in chain} | inputs)
    assert svg.count('<line class="edge"') == sum(len(e["inputs"]) for e in chain)
    assert lineage_in_run(rec, frame) == chain           # one record is enough: its stages list their inputs


def test_report_json_says_what_it_wrote(demo, tmp_path, capsys):
    store, rec = demo
    out = tmp_path / "r.html"
    assert main(["report", "latest", "--to", str(out), "--store", str(store.root), "--json"]) == 0
    said = json.loads(capsys.readouterr().out)
    assert said["report"] == [{"path": str(out), "bytes": out.stat().st_size}]
    assert main(["report", "latest", "--to", str(tmp_path / "r.txt"), "--store", str(store.root)]) == 2
    assert "should name an .html file" in capsys.readouterr().err


def test_a_model_backends_prompts_and_replies_are_on_the_page(tmp_path):
    from twinframe.core.artifacts import ModelLog
    from twinframe.flows.report.stages import stages_section

    store = ArtifactStore(tmp_path / "store")
    log = ModelLog(backend="anthropic", exchanges=[{"url": "https://api.example/v1/messages", "status": 200,
                                                     "request": {"messages": [{"content": "which tool <drives> a nail?"}]},
                                                     "reply": {"content": "a hammer"}}])
    digest = store.put_artifact(log, meta={"stage": "interpret", "output": "modellog"})
    empty = store.put_artifact(ModelLog(backend="knowledge"), meta={"stage": "twin", "output": "modellog"})
    rec = {"stages": [{"name": "interpret", "status": "ran", "seconds": 1.5, "reason": "first run",
                       "outputs": {"modellog": digest}, "key_parts": {}},
                      {"name": "twin", "status": "cached", "seconds": 0.0, "reason": "", "outputs": {"modellog": empty}}]}
    text = stages_section(store, rec)
    assert "model log (anthropic, 1 exchanges)" in text and text.count('class="modellog"') == 1
    assert "which tool &lt;drives&gt; a nail?" in text and "a hammer" in text      # escaped, never markup


def test_ui_on_another_host_warns_that_it_has_no_login(tmp_path, monkeypatch, capsys):
    from twinframe.flows.ui import app

    served = {}
    monkeypatch.setattr(app, "serve", lambda store, host, port: served.update(host=host, port=port))
    assert main(["ui", "--host", "0.0.0.0", "--port", "9999", "--store", str(tmp_path / "s")]) == 0
    assert served == {"host": "0.0.0.0", "port": 9999}
    assert "warning: serving on 0.0.0.0" in capsys.readouterr().err
    assert main(["ui", "--store", str(tmp_path / "s")]) == 0
    assert served["host"] == "127.0.0.1" and "warning" not in capsys.readouterr().err


def test_ui_on_a_busy_port_is_a_config_error_naming_it(tmp_path, capsys):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        assert main(["ui", "--port", str(port), "--store", str(tmp_path / "s")]) == 2
    assert f"cannot listen on 127.0.0.1:{port}" in capsys.readouterr().err


def test_a_failed_run_has_a_page_that_says_why_and_what_is_missing(tmp_path):
    store = ArtifactStore(tmp_path / "store")
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("flow: feature\ntask: make me a sandwich\n")
    res = api.execute(api.load(cfg), store=store, use_prefect=False, to_stage="twin")
    assert res.error is not None
    text = run_report(store, records.find_run(store, "latest"))
    assert '<span class="status-failed">failed</span>' in text and "sandwich" in text
    assert "Not in this run: task spec" in text and "Not in this run: twin images" in text
    assert 'data-stage="interpret"' in text and 'id="scene3d"' not in text


def test_ui_answers_json_and_says_not_found_in_words(tmp_path):
    import warnings

    warnings.filterwarnings("ignore", message=".*httpx.*")
    from starlette.testclient import TestClient

    from twinframe.flows.ui.app import create_app
    store = ArtifactStore(tmp_path / "store")
    ids = [_fake_run(store, i, status="failed" if i % 2 else "ok") for i in range(5)]
    client = TestClient(create_app(store))
    got = client.get("/api/runs?status=failed").json()
    assert got["total"] == 2 and [r["run_id"] for r in got["runs"]] == [ids[3], ids[1]]
    r = client.get("/runs/1999")
    assert r.status_code == 404 and "no stored run starts with &#x27;1999&#x27;" in r.text
    r = client.get("/artifacts/..index/lineage")
    assert r.status_code == 404 and "is not an artifact digest" in r.text
    assert client.post("/").status_code == 405                     # read-only: GET only
    other = _fake_run(store, 9, config="/cfg/other.yaml")
    page = client.get(f"/runs/{ids[4]}").text
    assert f'href="/diff?a={ids[3]}&amp;b={ids[4]}"' in page          # the previous run of the same config
    assert "/diff?" not in client.get(f"/runs/{other}").text and "/diff?" not in client.get(f"/runs/{ids[0]}").text
