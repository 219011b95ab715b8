"""What a Prefect user finds: the run's parameters and tags, its markdown summary with the report link, a batch's table."""
from __future__ import annotations

import json
import time
from pathlib import Path

import httpx
import pytest

CONFIG = "flow: feature\ntask: please put a nail in the wall\n"


def _flow_run(api_url: str, name_part: str) -> dict:
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        runs = httpx.post(f"{api_url}/flow_runs/filter", json={"flow_runs": {"name": {"like_": name_part}}}).json()
        if runs:
            return runs[0]
        time.sleep(0.3)
    pytest.fail(f"no Prefect flow run named like {name_part!r}")


def _artifacts(api_url: str, flow_run_id: str) -> list[dict]:
    return httpx.post(f"{api_url}/artifacts/filter",
                      json={"artifacts": {"flow_run_id": {"any_": [flow_run_id]}}}).json()


@pytest.mark.slow
def test_a_run_shows_its_config_sets_tags_summary_and_report_link(cli, tmp_path, prefect_api):
    cfg = tmp_path / "run.yaml"
    cfg.write_text(CONFIG)
    r = cli("run", cfg, "--set", "stages.twin.seed=2", "--to", "twin", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    fr = _flow_run(prefect_api, out["run_id"])
    assert fr["parameters"] == {"config": str(cfg.resolve()), "overrides": ["stages.twin.seed=2"]}
    assert {"twinframe", "flow:feature", "task:please put a nail in the wall"} <= set(fr["tags"])
    arts = _artifacts(prefect_api, fr["id"])
    assert [a["type"] for a in arts] == ["markdown"]
    md = arts[0]["data"]
    assert md.startswith("# twinframe")
    assert "**task**: please put a nail in the wall -> hammer on nail (hammering)" in md
    assert "**feature**: striking face (plane)" in md
    assert "| interpret | ran |" in md and "| twin | ran |" in md and "`stages.twin.seed=2`" in md
    assert f"[its page in twinframe ui](http://127.0.0.1:8765/runs/{out['run_id']})" in md
    # Each stage is a task run of the flow run, untagged: a tagged task run takes a tag concurrency slot,
    # a database write per task that collides with the local server's task-run recorder.
    tasks = _task_runs(prefect_api, fr["id"], {"interpret", "twin"})
    assert {t["name"] for t in tasks} == {"interpret", "twin"}
    assert all(t["tags"] == [] for t in tasks)


def _task_runs(api_url: str, flow_run_id: str, names: set[str]) -> list[dict]:
    deadline = time.monotonic() + 30                 # the local server records task runs in batches
    while time.monotonic() < deadline:
        runs = httpx.post(f"{api_url}/task_runs/filter",
                          json={"task_runs": {"flow_run_id": {"any_": [flow_run_id]}}}).json()
        if names <= {t["name"] for t in runs}:
            return runs
        time.sleep(0.5)
    pytest.fail(f"the flow run's task runs {sorted(names)} were not recorded")


@pytest.mark.slow
def test_a_batch_flow_run_gets_its_summary_table(cli, tmp_path, prefect_api):
    (tmp_path / "good.yaml").write_text(CONFIG)
    (tmp_path / "bad.yaml").write_text("flow: feature\ntask: make me a sandwich\n")
    batch = tmp_path / "tablebatch.yaml"
    batch.write_text("runs:\n  - {config: good.yaml, to: interpret}\n  - {config: bad.yaml, to: interpret}\n")
    r = cli("batch", batch, "--json")
    rows = json.loads(r.stdout)["runs"]
    fr = _flow_run(prefect_api, "tablebatch")
    assert "flow:batch" in fr["tags"]
    tables = [a for a in _artifacts(prefect_api, fr["id"]) if a["type"] == "table"]
    assert len(tables) == 1
    data = tables[0]["data"]
    table = json.loads(data) if isinstance(data, str) else data
    assert [t["status"] for t in table] == [x["status"] for x in rows] == ["ok", "failed"]
    assert table[0]["run_id"] == rows[0]["run_id"] and "sandwich" in table[1]["error"]
    report = cli("report", "--batch", rows[0]["run_id"], "--to", tmp_path / "b.html")
    assert report.returncode == 0, report.stderr
    assert (tmp_path / "b.html").exists() and (tmp_path / f"{rows[0]['run_id']}.html").exists()


def test_markdown_names_task_frame_confidence_and_every_stage():
    from types import SimpleNamespace

    import numpy as np

    from twinframe.flows.engine.prefect_artifacts import run_markdown, run_tags
    from twinframe.flows.engine.runner import StageReport

    rng = np.random.default_rng(12)
    reports = [StageReport(name, str(rng.choice(["ran", "cached"])), float(rng.uniform(0, 2)), reason="why | not")
               for name in ("interpret", "twin", "register", "frame")]
    run = SimpleNamespace(flow=SimpleNamespace(name="feature"), run_id="20260101-000000-abcdef", config_id="/c/demo.yaml",
                          overrides=["stages.twin.seed=3"], reports=reports, store=SimpleNamespace(root=Path("/s")),
                          cfg=SimpleNamespace(task="please put a nail in the wall"))
    origin, z = rng.normal(size=3).round(4).tolist(), [0.0, 0.0, 1.0]
    summary = {"task": {"request": "please put a nail in the wall", "tool": "hammer", "target": "nail",
                        "action": "hammering", "feature": "striking face", "feature_type": "plane"},
               "frame": {"origin": origin, "z_axis": z, "confidence": 0.8764}}
    md = run_markdown(run, summary)
    assert "**confidence**: 0.876" in md
    assert "**frame**: origin [" + ", ".join(f"{x:+.4f}" for x in origin) + "] m, z [+0.0000, +0.0000, +1.0000]" in md
    for rep in reports:
        assert f"| {rep.name} | {rep.status} | {rep.seconds:.3f} | why \\| not |" in md
    assert "`twinframe report 20260101-000000-abcdef --store /s`" in md
    assert run_tags(run) == ["twinframe", "flow:feature", "task:please put a nail in the wall"]


def test_only_the_stages_a_run_computes_become_task_runs(prefect_api, tmp_path, monkeypatch):
    """A cache hit is a lookup of milliseconds: as a Prefect task run it cost a cached run more than the lookup."""
    from twinframe.flows import api
    from twinframe.flows.engine import prefect_flows

    called: list[str] = []
    real_task = prefect_flows.task

    def counting_task(fn, **options):
        made = real_task(fn, **options)

        class Counting:
            def with_options(self, **more):
                inner = made.with_options(**more)
                return lambda stage: (called.append(more["task_run_name"]), inner(stage))[1]
        return Counting()

    monkeypatch.setattr(prefect_flows, "task", counting_task)
    cfg = tmp_path / "run.yaml"
    cfg.write_text(CONFIG)
    store = api.open_store(api.load(cfg).cfg, tmp_path / "store")
    first = api.execute(api.load(cfg), store=store, to_stage="twin")
    assert first.error is None and called == ["interpret", "twin"]
    called.clear()
    again = api.execute(api.load(cfg, ["stages.twin.seed=3"]), store=store, to_stage="twin")
    assert again.error is None and called == ["twin"]                 # interpret was a hit: no task run
    assert [r.status for r in again.run.reports] == ["cached", "ran"]
    called.clear()
    cached = api.execute(api.load(cfg), store=store, to_stage="twin")
    assert called == [] and [r.status for r in cached.run.reports] == ["cached", "cached"]
    store.close()


def test_stages_found_in_the_store_one_after_another_are_one_log_line(prefect_api, monkeypatch):
    """A cached run's log says its hits in one line per reason, not one line per stage."""
    from twinframe.flows.engine import prefect_flows

    lines: list[str] = []

    class Logger:
        def info(self, fmt, *args):
            lines.append(fmt % args)

    monkeypatch.setattr(prefect_flows, "get_run_logger", lambda: Logger())
    same = "inputs, settings and code unchanged"
    from twinframe.flows.engine.runner import StageReport

    hits = [StageReport("interpret", "cached", reason=same), StageReport("twin", "cached", reason=same),
            StageReport("detect", "cached", reason="computed meanwhile by another run")]
    prefect_flows._log_hits(hits)
    assert lines == [f"interpret, twin: cached, {same}", "detect: cached, computed meanwhile by another run"]
    assert hits == []
    prefect_flows._log_hits(hits)
    assert len(lines) == 2                                   # nothing new to say, nothing logged
