"""Prefect wiring: a run is a Prefect flow, each stage it computes a Prefect task; a batch is one flow of many runs.

Prefect's result caching and persistence are off: the artifact store is the cache. Import this
only after `twinframe.flows.engine.prefect_env.configure`, which chooses the API and silences the console.
"""
from __future__ import annotations

import contextlib
import contextvars
import dataclasses
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures import as_completed as threads_completed
from typing import Any, Callable, Optional

from prefect import flow, get_run_logger, tags, task
from prefect.cache_policies import NO_CACHE
from prefect.context import TagsContext
from prefect.futures import as_completed

from twinframe.flows.engine import prefect_artifacts
from twinframe.flows.engine.parallel import Plan, worker_died
from twinframe.flows.engine.runner import Run, StageReport


def run_flow(run: Run, name: str) -> None:
    """Execute a Run's selected stages as tasks of one Prefect flow run (inputs already ingested)."""

    stage_task = task(run.execute_stage, cache_policy=NO_CACHE, persist_result=False, retries=0)

    @flow(name=f"twinframe-{run.flow.name}", flow_run_name=f"{name}-{run.run_id}", persist_result=False,
          validate_parameters=False, log_prints=False)
    def feature_flow(config: str, overrides: list[str]) -> None:
        try:
            # Tags name the flow run, not its task runs: a tagged task run takes a tag concurrency slot, one
            # database write per task, which on the local SQLite server collides with the task-run recorder
            # and comes back as "database is locked" (HTTP 503, retried after 2-4 s).
            with TagsContext(current_tags=set()):
                hits: list[StageReport] = []
                for stage in run.selected():
                    if run.stored(stage):
                        # A cache hit is a lookup of a few milliseconds; as a task run of its own it cost the
                        # client and the server more than the lookup (a cached 16-item batch: a quarter of
                        # its time). Hits in a row are one line of the flow run's log (a fully cached run: one line,
                        # not nine records for Prefect's log handler to format and ship) and rows of its artifact.
                        hits.append(run.execute_stage(stage))
                    else:
                        _log_hits(hits)
                        stage_task.with_options(name=stage.name, task_run_name=stage.name)(stage)
                _log_hits(hits)
        finally:
            prefect_artifacts.publish_run(run)

    with tags(*prefect_artifacts.run_tags(run)):
        feature_flow(run.config_id, list(run.overrides))


def _log_hits(hits: list[StageReport]) -> None:
    """One log line for stages found in the store one after another, grouped by why; empties `hits`."""
    by_reason: dict[str, list[str]] = {}
    for report in hits:
        by_reason.setdefault(f"{report.status}, {report.reason}", []).append(report.name)
    for why, names in by_reason.items():
        get_run_logger().info("%s: %s", ", ".join(names), why)
    hits.clear()


def batch_flow(items: list, run_one: Callable, *, name: str = "batch", plan: Optional[Plan] = None,
               kwargs: Optional[dict] = None, progress: Callable[[dict], None] = lambda row: None,
               failed: Optional[Callable[[Any, str], dict]] = None, here: frozenset[int] = frozenset(),
               stored_at_once: int = 1) -> list[dict]:
    """Run each item (`run_one(item, **kwargs) -> row`) under one Prefect flow; rows come back in item order.

    Serially, an item's run is a subflow of the batch flow. In parallel, each item is a task of the
    batch flow submitted to the plan's task runner (processes here, or Dask), and its run is a flow
    run inside that task. One failure does not stop the others. An item whose worker process died
    is run again, at most `plan.retries` times: Dask re-runs it on another worker itself; a process
    pool breaks as a whole, so the items it lost go to a fresh pool. Then it is reported failed.

    The items numbered in `here` (those with nothing to compute) run in this process, as subflows,
    `stored_at_once` at a time in threads, while the workers start and take the others: shipping a run
    that only reads the store to another process costs more than the run. No worker is started when
    every item is `here`.
    """
    plan = plan or Plan("serial")
    kwargs = kwargs or {}
    failed = failed or (lambda item, reason: {"status": "failed", "error": reason})

    @flow(name="twinframe-batch", flow_run_name=name, persist_result=False, validate_parameters=False,
          log_prints=False)
    def _batch() -> list[dict]:
        rows = _rows()
        prefect_artifacts.publish_batch(rows)
        return rows

    def _rows() -> list[Optional[dict]]:
        if plan.kind == "serial":
            rows = []
            for item in items:
                rows.append(run_one(item, **kwargs))
                progress(rows[-1])
            return rows
        item_task = task(run_one, name="batch-item", cache_policy=NO_CACHE, persist_result=False, retries=0)
        rows: list[Optional[dict]] = [None] * len(items)
        lost = [0] * len(items)
        todo = [i for i in range(len(items)) if i not in here]
        local = [i for i in range(len(items)) if i in here]
        while todo or local:
            again = []
            pool = dataclasses.replace(plan, workers=min(plan.workers, len(todo))) if todo else None
            with pool.task_runner() if pool else contextlib.nullcontext() as runner:
                futures = {runner.submit(item_task.with_options(task_run_name=_run_name(items[i], i)),
                                         parameters={"item": items[i], **kwargs}): i for i in todo} if todo else {}
                for i, row in _run_stored(local):
                    rows[i] = row
                    progress(row)
                local = []
                for future in as_completed(list(futures)):
                    i = futures[future]
                    try:
                        rows[i] = future.result()
                    except Exception as e:                     # the item's process died, or a bug
                        died = worker_died(e)
                        if died and plan.kind == "processes" and lost[i] < plan.retries:
                            lost[i] += 1
                            again.append(i)
                            continue
                        rows[i] = failed(items[i], _why(e, died, plan))
                    progress(rows[i])
            todo = sorted(again)
        return rows

    def _run_stored(indices: list[int]):
        """(index, row) of the items in `indices`, as they finish, run `stored_at_once` at a time in threads here
        (such a run mostly waits for the Prefect API). Each thread runs in a copy of this context, so its run is
        a subflow of the batch's flow run, as it would be in sequence (what Prefect's thread pool task runner
        does for its tasks)."""
        if not indices:
            return
        with ThreadPoolExecutor(max_workers=max(1, min(len(indices), stored_at_once)),
                                thread_name_prefix="twinframe-stored") as pool:
            futures = {pool.submit(contextvars.copy_context().run, run_one, items[i], **kwargs): i for i in indices}
            for future in threads_completed(futures):
                yield futures[future], future.result()

    with tags("twinframe", "flow:batch"):
        return _batch()


def _run_name(item: Any, i: int) -> str:
    return f"{i + 1}: {getattr(item, 'label', item)}"[:120]


def _why(e: BaseException, died: bool, plan: Plan) -> str:
    if died:
        return (f"the worker process running it died ({type(e).__name__}) and it was retried {plan.retries} "
                "time(s) (batch.retries); the store keeps every stage that finished, so running the batch "
                "again resumes it")
    return f"{type(e).__name__}: {e} (this is a bug in twinframe; please report it)"
