"""Running from another working directory with relative paths: the config's paths resolve against its own
folder, --store against the working directory, and a second working directory sees the same cache."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_relative_paths_from_another_working_directory(cli, tmp_path):
    project = tmp_path / "project" / "cfg"
    project.mkdir(parents=True)
    shutil.copy(REPO / "configs" / "data" / "hammer_nail_capture.ply", project / "capture.ply")
    (project / "run.yaml").write_text("flow: feature\ntask: please put a nail in the wall\n"
                                      "real_object:\n  point_cloud: capture.ply\n")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    r = cli("run", "../project/cfg/run.yaml", "--to", "interpret", "--store", "store", "--json", cwd=elsewhere,
            timeout=120)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert Path(out["store"]).resolve() == (elsewhere / "store").resolve()
    record = json.loads(next((elsewhere / "store" / "runs").glob("*.json")).read_text())
    assert record["config"] == str((project / "run.yaml").resolve())
    r = cli("status", "cfg/run.yaml", "--to", "interpret", "--store", "../elsewhere/store", "--json",
            cwd=project.parent, timeout=120)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["stages"][0]["status"] == "cached"
    r = cli("run", "run.yaml", "--to", "interpret", "--store", str(elsewhere / "store"),
            "--set", "real_object.point_cloud=missing.ply", cwd=project, timeout=120)
    assert r.returncode == 2 and str(project / "missing.ply") in r.stderr        # named as resolved
