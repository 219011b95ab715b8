"""The CLI contract: --json output, exit codes and messages, status, artifacts, batch, Prefect records."""
from __future__ import annotations

import json
import time
from pathlib import Path

import httpx
import pytest

pytestmark = pytest.mark.slow          # every test here runs `twinframe` subprocesses against the Prefect server

CONFIG = "flow: feature\ntask: please put a nail in the wall\n"


def write(tmp_path: Path, text: str = CONFIG, name: str = "run.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_run_json_prints_only_the_contract_object(cli, tmp_path):
    p = write(tmp_path)
    r = cli("run", p, "--json", "--to", "interpret")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)                       # stdout holds exactly one JSON object
    assert out["flow"] == "feature"
    assert out["stages"][0]["name"] == "interpret" and out["stages"][0]["status"] == "ran"
    assert out["stages"][0]["outputs"]["taskspec"].startswith("sha256:")
    assert set(out["stages"][0]["outputs"]) == {"taskspec", "modellog"}
    assert out["task"] == {"request": "please put a nail in the wall", "tool": "hammer", "target": "nail",
                           "action": "hammering", "feature_type": "plane", "feature": "striking face",
                           "task_id": "hammer_nail"}
    again = json.loads(cli("run", p, "--json", "--to", "interpret").stdout)
    assert again["stages"][0]["status"] == "cached"
    assert "INFO" not in r.stderr and "Prefect" not in r.stderr       # no Prefect noise for users


def test_prefect_keeps_a_record_of_every_stage(cli, tmp_path, prefect_api):
    out = json.loads(cli("run", write(tmp_path), "--json", "--to", "twin").stdout)
    names = set()
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and "twin" not in names:
        flows = httpx.post(f"{prefect_api}/flow_runs/filter",
                           json={"flow_runs": {"name": {"like_": out["run_id"]}}}).json()
        if flows:
            tasks = httpx.post(f"{prefect_api}/task_runs/filter",
                               json={"flow_runs": {"id": {"any_": [flows[0]["id"]]}}}).json()
            names = {t["name"] for t in tasks if t["state_type"] == "COMPLETED"}
        time.sleep(0.5)
    assert {"interpret", "twin"} <= names


def test_bad_yaml_exits_2_and_names_the_problem(cli, tmp_path):
    r = cli("run", write(tmp_path, "flow: feature\ntask: x\n  bad: indent\n"))
    assert r.returncode == 2 and "not valid YAML at line 3" in r.stderr
    assert "Traceback" not in r.stderr


def test_unknown_stage_exits_2(cli, tmp_path):
    r = cli("run", write(tmp_path), "--from", "twim")
    assert r.returncode == 2 and "unknown stage 'twim'" in r.stderr


def test_unknown_field_exits_2_with_did_you_mean(cli, tmp_path):
    r = cli("status", write(tmp_path, CONFIG + "stages:\n  interpet: {}\n"))
    assert r.returncode == 2 and "did you mean 'interpret'" in r.stderr


def test_pipeline_error_exits_1_with_one_paragraph(cli, tmp_path):
    r = cli("run", write(tmp_path, "flow: feature\ntask: make me a sandwich\n"), "--to", "interpret")
    assert r.returncode == 1
    assert "no task in the knowledge base matches" in r.stderr and "Traceback" not in r.stderr


def test_status_says_what_would_run_and_why(cli, tmp_path):
    p = write(tmp_path)
    first = cli("status", p, "--to", "interpret", "--json")
    assert json.loads(first.stdout)["stages"][0]["status"] == "would run"
    cli("run", p, "--to", "interpret")
    r = cli("status", p, "--to", "interpret", "--set", "task=hammer the nail in", "--json")
    st = json.loads(r.stdout)["stages"][0]
    assert st["status"] == "would run" and "changed setting task" in st["reason"]


def test_artifacts_ls_show_lineage_export_gc(cli, tmp_path):
    p = write(tmp_path)
    out = json.loads(cli("run", p, "--json", "--to", "interpret").stdout)
    digest = out["stages"][0]["outputs"]["taskspec"]
    ls = cli("artifacts", "ls", "--json")
    assert digest in [row["digest"] for row in json.loads(ls.stdout)]
    shown = json.loads(cli("artifacts", "show", digest[7:19]).stdout)
    assert shown["type"] == "taskspec" and shown["content"]["taskspec.json"]["tool"] == "hammer"
    lin = cli("artifacts", "lineage", f"{out['run_id']}/interpret.taskspec")
    assert "interpret.taskspec" in lin.stdout
    exp = cli("artifacts", "export", "latest", "--to", tmp_path / "out")
    assert (tmp_path / "out" / "interpret.taskspec.taskspec.json").exists(), exp.stderr
    gc = cli("artifacts", "gc", "--json")
    assert json.loads(gc.stdout)["removed_blobs"] == 0
    assert json.loads(cli("run", p, "--json", "--to", "interpret").stdout)["stages"][0]["status"] == "cached"


def test_batch_runs_all_and_reports_the_failure(cli, tmp_path):
    write(tmp_path, CONFIG, "good.yaml")
    write(tmp_path, "flow: feature\ntask: make me a sandwich\n", "bad.yaml")
    batch = tmp_path / "batch.yaml"
    batch.write_text("runs:\n  - {config: bad.yaml, to: twin}\n  - {config: good.yaml, to: twin}\n"
                     "sweep:\n  config: good.yaml\n  to: twin\n"
                     "  set:\n    task: ['hammer the nail', 'set the cup down on the desk']\n")
    r = cli("batch", batch, "--json")
    out = json.loads(r.stdout)
    assert r.returncode == 1 and out["failed"] == 1 and len(out["runs"]) == 4
    assert out["runs"][0]["status"] == "failed" and "sandwich" in out["runs"][0]["error"]
    assert [x["status"] for x in out["runs"][1:]] == ["ok", "ok", "ok"]
