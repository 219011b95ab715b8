"""Refusals through the whole flow: the run fails with exit 1, nothing reaches the arm, the JSON says why."""
from __future__ import annotations

import json
from pathlib import Path

from twinframe.core.errors import RefusalError
from twinframe.flows import api
from twinframe.flows.engine.store import ArtifactStore

REPO = Path(__file__).resolve().parents[2]
CAPTURE = REPO / "configs" / "data" / "hammer_nail_capture.ply"


def _config(tmp_path: Path, task: str) -> Path:
    p = tmp_path / "run.yaml"
    p.write_text(f"flow: feature\ntask: {task}\nreal_object:\n  point_cloud: {CAPTURE}\n"
                 "arm:\n  link: loop://\n")
    return p


def test_a_frame_below_min_confidence_fails_the_run_and_is_never_dispatched(tmp_path):
    store = ArtifactStore(tmp_path / "store")
    res = api.execute(api.load(_config(tmp_path, "please put a nail in the wall"), ["stages.frame.min_confidence=1.0"]),
                      store=store, use_prefect=False)
    assert isinstance(res.error, RefusalError)
    ran = {r.name: r.status for r in res.run.reports}
    assert ran["register"] == "ran" and ran["frame"] == "failed" and "dispatch" not in ran
    out = res.as_json()
    assert "frame" not in out and "dispatch" not in out                  # nothing a script could act on
    details = out["error"]["details"]
    assert details["reason"] == "low_confidence" and details["min_confidence"] == 1.0
    assert 0.0 <= details["confidence"] < 1.0 and details["refused_frame"]["feature_type"] == "plane"
    assert "stages.frame.min_confidence" in out["error"]["message"]
    json.dumps(out)                                                      # the contract object stays JSON


def test_the_default_floor_keeps_the_demo_frame(tmp_path):
    res = api.execute(api.load(_config(tmp_path, "please put a nail in the wall"), ["arm=null"]),
                      store=ArtifactStore(tmp_path / "store"), use_prefect=False)
    assert res.error is None, res.error
    assert res.summary["frame"]["confidence"] >= 0.0


def test_a_request_for_a_tool_without_a_twin_exits_1_with_the_tool_and_the_known_ones(cli, tmp_path):
    r = cli("run", _config(tmp_path, "put the tray on the table"), "--json")
    assert r.returncode == 1 and "Traceback" not in r.stderr
    out = json.loads(r.stdout)
    assert [s["name"] for s in out["stages"]] == ["interpret"] and out["stages"][0]["status"] == "failed"
    details = out["error"]["details"]
    assert out["error"]["type"] == "RefusalError" and details["tool"] == "tray"
    assert "mug" in details["known_tools"] and "hammer" in details["known_tools"]
    assert "configs/knowledge/" in r.stderr and "'tray'" in r.stderr
