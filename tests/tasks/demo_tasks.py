"""What every knowledge-base task owes the project: a procedural scene, a demo config and a demo capture whose
truth frame is a proper rotation of the task's feature type (the conventions of docs/design.md)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import yaml

from twinframe.tasks.models.offline.procedural_scenes import RELATIONS

REPO = Path(__file__).resolve().parents[2]


def knowledge_tasks(file: str) -> list[dict]:
    return yaml.safe_load((REPO / "configs" / "knowledge" / file).read_text())["tasks"]


def check_scene_config_and_truth(task: dict) -> None:
    assert (task["tool"], task["target"], task["feature_key"]) in RELATIONS
    config = yaml.safe_load((REPO / "configs" / "tasks" / f"{task['id']}.yaml").read_text())
    assert config["flow"] == "feature" and config["task"]
    truth = json.loads((REPO / "configs" / "data" / f"{task['id']}_truth.json").read_text())
    assert truth["category"] == task["tool"] and truth["feature"] == task["feature_key"]
    f = truth["truth_frame"]
    R = np.array([f["x_axis"], f["y_axis"], f["z_axis"]]).T
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-6) and np.isclose(np.linalg.det(R), 1.0)
    assert f["feature_type"] == task["feature_type"]
