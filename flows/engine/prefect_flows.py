"""Prefect wiring: a run is a Prefect flow, each stage a Prefect task; a batch is one flow of many runs.

Prefect's result caching and persistence are off: the artifact store is the cache. Import this
only after `twinframe.flows.engine.prefect_env.configure`, which chooses the API and silences the console.
"""
from __future__ import annotations

from typing import Callable

from prefect import flow, tags, task
from prefect.cache_policies import NO_CACHE

from twinframe.flows.engine import prefect_artifacts
from twinframe.flows.engine.runner import Run


def run_flow(run: Run, name: str) -> None:
    """Execute a Run's selected stages as tasks of one Prefect flow run (inputs already ingested)."""

    stage_task = task(run.execute_stage, cache_policy=NO_CACHE, persist_result=False, retries=0)

    @flow(name=f"twinframe-{run.flow.name}", flow_run_name=f"{name}-{run.run_id}", persist_result=False,
          validate_parameters=False, log_prints=False)
    def feature_flow(config: str, overrides: list[str]) -> None:
        try:
            for stage in run.selected():
                stage_task.with_options(name=stage.name, task_run_name=stage.name)(stage)
        finally:
            prefect_artifacts.publish_run(run)

    with tags(*prefect_artifacts.run_tags(run)):
        feature_flow(run.config_id, list(run.overrides))


def batch_flow(items: list, run_one: Callable, name: str = "batch") -> list:
    """Run each batch item as a subflow of one Prefect flow; one failure does not stop the others."""

    @flow(name="twinframe-batch", flow_run_name=name, persist_result=False, validate_parameters=False)
    def _batch() -> list:
        rows = [run_one(item) for item in items]
        prefect_artifacts.publish_batch(rows)
        return rows

    with tags("twinframe", "flow:batch"):
        return _batch()
