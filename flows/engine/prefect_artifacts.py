"""What a Prefect user sees of a twinframe run where they already look: tags, and the result as artifacts.

A run's flow run gets the tags `twinframe`, `flow:<flow>` and `task:<request>`, a markdown artifact
(task, feature, frame, confidence, each stage's status and time, and a link to its page in
`twinframe ui`); a batch's flow run gets its summary table. Publishing never fails a run: a Prefect
API that refuses an artifact leaves the run and the store as they are.
"""
from __future__ import annotations

import contextlib
import logging

from twinframe.flows.engine.runner import artifact_getter

UI_URL = "http://127.0.0.1:8765"
_MAX_TAG = 100


def run_tags(run) -> list[str]:
    request = str(getattr(run.cfg, "task", "") or "")
    return ["twinframe", f"flow:{run.flow.name}"] + ([f"task:{request[:_MAX_TAG]}"] if request else [])


def run_markdown(run, summary: dict) -> str:
    """The markdown artifact of one run: its result first, then a table of its stages."""
    lines = [f"# twinframe {run.flow.name} run `{run.run_id}`", "", f"config: `{run.config_id}`"]
    if run.overrides:
        lines.append("--set: " + ", ".join(f"`{o}`" for o in run.overrides))
    lines.append("")
    task = summary.get("task")
    if task:
        lines += [f"**task**: {task.get('request', '')} -> {task.get('tool', '')} on {task.get('target', '')} "
                  f"({task.get('action', '')})", "",
                  f"**feature**: {task.get('feature', '')} ({task.get('feature_type', '')})", ""]
    frame = summary.get("frame")
    if frame:
        vec = lambda v: "[" + ", ".join(f"{x:+.4f}" for x in v) + "]"
        lines += [f"**frame**: origin {vec(frame['origin'])} m, z {vec(frame['z_axis'])}", "",
                  f"**confidence**: {frame['confidence']:.3f}", ""]
    if "quadrant" in summary:
        lines += [f"**quadrant**: {summary['quadrant']}", ""]
        if "target_base" in summary:
            lines += ["**target (base)**: [" + ", ".join(f"{x:+.4f}" for x in summary["target_base"]) + "] m", ""]
    lines += ["| stage | status | seconds | why |", "|---|---|---|---|"]
    for r in run.reports:
        reason = r.reason.replace("|", "\\|").replace("\n", " ")
        lines.append(f"| {r.name} | {r.status} | {r.seconds:.3f} | {reason[:200]} |")
    lines += ["", f"Report: `twinframe report {run.run_id} --store {run.store.root}`, "
              f"or [its page in twinframe ui]({UI_URL}/runs/{run.run_id}) while `twinframe ui` runs."]
    return "\n".join(lines)


def publish_run(run) -> None:
    """Attach the run's markdown summary (which links its report page) to the current Prefect flow run.

    One artifact, one API call: a batch pays for it once per item.
    """
    with _quiet():
        from prefect.artifacts import create_markdown_artifact

        summary = run.flow.summarize(run.cfg, artifact_getter(run))
        create_markdown_artifact(markdown=run_markdown(run, summary), description=f"twinframe run {run.run_id}")


def publish_batch(rows: list[dict]) -> None:
    """The batch's summary table (one row per run) on the batch's flow run."""
    with _quiet():
        from prefect.artifacts import create_table_artifact

        table = [{"label": r.get("label", ""), "status": r.get("status", ""), "run_id": r.get("run_id", ""),
                  "result": _result(r), "confidence": (r.get("frame") or {}).get("confidence", ""),
                  "seconds": r.get("seconds", ""), "error": r.get("error", "")[:300]} for r in rows]
        create_table_artifact(table=table, description=f"twinframe batch: {len(rows)} runs, "
                              f"{sum(r.get('status') != 'ok' for r in rows)} failed")


def _result(row: dict) -> str:
    if row.get("frame"):
        f = row["frame"]
        return f"{f['feature_type']} at [{', '.join(f'{v:+.3f}' for v in f['origin'])}]"
    return row.get("quadrant", "")



@contextlib.contextmanager
def _quiet():
    try:
        yield
    except Exception as e:     # an artifact is a courtesy to the Prefect UI: never the reason a run fails
        logging.getLogger("twinframe").warning("could not publish a Prefect artifact: %s: %s", type(e).__name__, e)
