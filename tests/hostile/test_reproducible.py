"""Bit-reproducible outputs: equal inputs give equal artifact digests whatever the BLAS thread count,
the OMP_NUM_THREADS a user sets, or the load on the machine."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from twinframe.core.artifacts import JsonArtifact, register_type
from twinframe.flows.engine.runner import FlowDef, Run
from twinframe.flows.engine.stage import Stage
from twinframe.flows.engine.store import ArtifactStore
from twinframe.flows.pipelines.config import build_run_model

REPO = Path(__file__).resolve().parents[2]


@register_type
class Sum(JsonArtifact):
    type_name: ClassVar[str] = "hostile_sum"
    value: float


def _dot(inputs, cfg, backend, run_cfg):
    """A BLAS reduction whose last bits depend on how many threads share it."""
    x = np.random.default_rng(0).normal(size=2_000_003)
    return {"sum": Sum(value=float(x @ x))}


DOT = FlowDef(name="dot", stages=(Stage("dot", _dot, {"sum": Sum}, code=("tests.hostile.test_reproducible",)),),
              slots={}, ingest=lambda cfg, store: {}, summarize=lambda cfg, get: {})


def _digest_with_outer_threads(tmp_path: Path, n_threads: int) -> str:
    cfg = build_run_model("dot", DOT.stages, {}, {}).model_validate({"flow": "dot", "task": "sum"})
    store = ArtifactStore(tmp_path / f"store-{n_threads}")
    run = Run(DOT, cfg, store, config_id="dot")
    with threadpool_limits(limits=n_threads, user_api="blas"):     # what OMP_NUM_THREADS=n would set
        report = run.execute_stage(DOT.stages[0])
    store.close()
    return report.outputs["sum"]


def test_a_stage_gives_the_same_bytes_whatever_blas_threads_the_process_has(tmp_path):
    digests = {n: _digest_with_outer_threads(tmp_path, n) for n in (1, 2, 3, 4)}
    assert len(set(digests.values())) == 1, digests


@pytest.mark.slow
def test_the_demo_gives_the_same_digests_under_load_and_any_thread_setting(prefect_api, tmp_path):
    """Four demo runs at once, each with its own store and thread variables, beside a CPU burner."""
    burner = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    settings = [{}, {"OMP_NUM_THREADS": "1"}, {"OMP_NUM_THREADS": "3"}, {"OPENBLAS_NUM_THREADS": "4"}]
    try:
        procs = []
        for i, extra in enumerate(settings):
            env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")}
            env.update(extra, TWINFRAME_STORE=str(tmp_path / f"store-{i}"))
            procs.append(subprocess.Popen([sys.executable, "-m", "twinframe.flows.cli.main", "run",
                                           "configs/hammer_nail.yaml", "--json", "--quiet"], cwd=REPO, env=env,
                                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
        outs = [p.communicate(timeout=600) for p in procs]
    finally:
        burner.kill()
        burner.wait()
    digests = []
    for (stdout, stderr), p in zip(outs, procs):
        assert p.returncode == 0, stderr
        digests.append({f"{s['name']}.{k}": v for s in json.loads(stdout)["stages"] for k, v in s["outputs"].items()})
    assert len(digests[0]) >= 15                     # every artifact of every stage, pictures and logs included
    for d in digests[1:]:
        assert d == digests[0], {k: (digests[0][k], d.get(k)) for k in digests[0] if d.get(k) != digests[0][k]}
