"""The stage runner: cache keys, index hits, locks, early cutoff, and the record of a run.

Prefect-free on purpose: `twinframe.flows.engine.prefect_flows` wraps `Run.execute_stage` as Prefect tasks, and
`status` uses the same key logic without running anything.
"""
from __future__ import annotations

import secrets
import time
import traceback
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Optional

from pydantic import BaseModel

from twinframe.core.errors import ConfigError, InputNotice, PipelineError, TwinframeError
from twinframe.flows.engine.numeric import fixed_numeric_threads
from twinframe.flows.engine.stage import KeyParts, Stage, StageFailed, explain_change, flat_settings
from twinframe.flows.engine.store import ArtifactStore

# How patiently a backend waits or retries never changes its answer: a new timeout must not re-ask a paid model.
NOT_IN_CACHE_KEY = frozenset({"timeout_s", "max_retries", "backoff_s", "max_backoff_s"})


@dataclass
class StageReport:
    name: str
    status: str                    # "ran" | "cached" | "failed" | "would run" | "not run"
    seconds: float = 0.0
    outputs: dict[str, str] = field(default_factory=dict)
    key: Optional[str] = None
    reason: str = ""
    key_parts: dict = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)   # what numeric libraries warned while it ran (record only)

    def as_json(self) -> dict:
        return {"name": self.name, "status": self.status, "seconds": round(self.seconds, 4),
                "outputs": self.outputs, "reason": self.reason}


@dataclass(frozen=True)
class FlowDef:
    """A flow: its DAG (stages in topological order), backend slots, inputs and JSON summary."""

    name: str
    stages: tuple[Stage, ...]
    slots: dict[str, dict[str, type]]
    ingest: Callable[[Any, ArtifactStore], dict[str, str]]      # cfg -> {"input.x": digest}
    summarize: Callable[[Any, Callable[[str], Any]], dict]      # cfg, get(artifact name) -> JSON keys
    extra_fields: dict = field(default_factory=dict)
    input_hints: dict = field(default_factory=dict)           # "input.x" -> the config field that gives it

    def stage(self, name: str) -> Stage:
        for s in self.stages:
            if s.name == name:
                return s
        raise ConfigError(f"unknown stage {name!r} for the {self.name} flow; its stages are "
                          f"{', '.join(s.name for s in self.stages)}")

    def index(self, name: str) -> int:
        return [s.name for s in self.stages].index(self.stage(name).name)


class Run:
    """One execution of a flow over a store: stage by stage, each a cache hit or a computation."""

    def __init__(self, flow: FlowDef, cfg: BaseModel, store: ArtifactStore, *, config_id: str,
                 from_stage: Optional[str] = None, to_stage: Optional[str] = None,
                 progress: Optional[Callable[[StageReport, bool], None]] = None):
        self.flow, self.cfg, self.store, self.config_id = flow, cfg, store, config_id
        self.from_i = flow.index(from_stage) if from_stage else len(flow.stages)
        self.to_i = flow.index(to_stage) if to_stage else len(flow.stages) - 1
        if self.from_i <= len(flow.stages) - 1 and self.from_i > self.to_i:
            raise ConfigError(f"--from {from_stage} comes after --to {to_stage}; the order is "
                              f"{' -> '.join(s.name for s in flow.stages)}")
        self.progress = progress or (lambda report, done: None)
        self.digests: dict[str, str] = {}          # "stage.output" or "input.x" -> artifact digest
        self._loaded: dict[str, Any] = {}
        self._backends: dict[str, Any] = {}
        self.reports: list[StageReport] = []
        self.notes: list[str] = []                  # InputNotice messages from reading the inputs
        self._dropped: dict[str, tuple[str, str]] = {}  # key -> (output digest, "corrupt" | "missing") found on a hit
        self.run_id = time.strftime("%Y%m%d-%H%M%S") + "-" + secrets.token_hex(3)
        self.started = time.time()
        self.overrides: list[str] = []             # the --set values the config was loaded with
        self._previous = _previous_key_parts(store, config_id)

    # ------------------------------------------------------------------ planning
    def selected(self) -> list[Stage]:
        return [s for s in self.flow.stages[: self.to_i + 1]
                if s.when is None or _get_path(self.cfg, s.when) is not None]

    def ingest(self) -> None:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            self.digests.update(self.flow.ingest(self.cfg, self.store))
        self.notes += [str(w.message) for w in caught if issubclass(w.category, InputNotice)]

    def check_inputs(self) -> None:
        """Every input file a selected stage needs is given (ConfigError before anything runs)."""
        for stage in self.selected():
            for name in stage.inputs:
                if name.startswith("input.") and name not in self.digests:
                    hint = self.flow.input_hints.get(name, name)
                    raise ConfigError(f"{stage.name} needs {hint}, which the config does not give; add it, "
                                      f"or stop before {stage.name} with --to")

    def key_parts(self, stage: Stage) -> KeyParts:
        stage_cfg = getattr(self.cfg.stages, stage.name, None) if stage.config else None
        backend_settings = getattr(self.cfg.backends, stage.slot) if stage.slot else None
        backend = {k: v for k, v in flat_settings(backend_settings).items() if k not in NOT_IN_CACHE_KEY}
        cls = None
        if backend_settings is not None:
            cls = self.flow.slots[stage.slot][backend_settings.kind]
            if hasattr(cls, "fingerprint_settings"):
                backend["fingerprint"] = cls.fingerprint_settings(backend_settings)
        reads = {path: _json_value(_get_path(self.cfg, path)) for path in stage.reads}
        missing = [i for i in stage.inputs if i not in self.digests]
        if missing:
            raise PipelineError(f"{stage.name}: its input {missing[0]} was not produced; run the stages "
                                "before it first (twinframe run CONFIG without --from)")
        return KeyParts(stage.name, stage.code_version(cls), flat_settings(stage_cfg), backend, reads,
                        {i: self.digests[i] for i in self._input_names(stage)})

    def _input_names(self, stage: Stage) -> tuple[str, ...]:
        """The stage's inputs, then those of its optional inputs that the config gave."""
        return stage.inputs + tuple(i for i in stage.optional_inputs if i in self.digests)

    def forced(self, stage: Stage) -> bool:
        return self.flow.index(stage.name) >= self.from_i or not stage.cached

    # ------------------------------------------------------------------ execution
    def execute_stage(self, stage: Stage) -> StageReport:
        t0 = time.perf_counter()
        caught: list = []
        report = StageReport(stage.name, "running")
        self.progress(report, False)
        try:
            parts = self.key_parts(stage)
            key = parts.key()
            report.key, report.key_parts = key, parts.as_dict()
            outputs = None if self.forced(stage) else self._hit(key)
            if outputs is not None:
                report.status, report.reason = "cached", "inputs, settings and code unchanged"
            else:
                with self.store.lock(key):                     # one computation per key across processes
                    outputs = None if self.forced(stage) else self._hit(key)
                    if outputs is not None:
                        report.status, report.reason = "cached", "computed meanwhile by another run"
                    else:
                        report.reason = self._why(stage, parts)
                        # numpy's RuntimeWarnings (an all-NaN slice of a noise image) are kept in the run
                        # record, not printed over the display: a stage reports trouble by raising
                        with warnings.catch_warnings(record=True) as caught:
                            warnings.simplefilter("always")
                            outputs = self._compute(stage, parts, key)
                        report.status = "ran"
            report.outputs = outputs
            for name, digest in outputs.items():
                self.digests[f"{stage.name}.{name}"] = digest
        except TwinframeError as e:
            report.status, report.reason = "failed", str(e)
            raise
        except Exception as e:                                  # a bug: keep the traceback for --debug
            report.status = "failed"
            report.reason = f"{type(e).__name__}: {e}"
            raise PipelineError(f"{stage.name} failed unexpectedly: {type(e).__name__}: {e} "
                                "(run again with --debug for the traceback, and please report it)") from e
        finally:
            report.warnings = _warning_lines(caught)
            report.seconds = time.perf_counter() - t0
            self.reports.append(report)
            self.progress(report, True)
        return report

    def stored(self, stage: Stage) -> bool:
        """Whether executing the stage now would be a cache hit (its key indexed, its outputs' blobs present)."""
        if self.forced(stage):
            return False
        try:
            manifest = self.store.lookup(self.key_parts(stage).key())
        except PipelineError:                   # an input is missing: executing it says so
            return False
        return manifest is not None and all(self.store.has_blob(d) for d in manifest["outputs"].values())

    def _hit(self, key: str) -> Optional[dict[str, str]]:
        manifest = self.store.lookup(key)
        if manifest is None:
            return None
        problems = {d: self.store.artifact_problem(d) for d in manifest["outputs"].values()}
        if not any(problems.values()):
            return dict(manifest["outputs"])
        self.store.forget(key)          # a blob went bad: recompute, never return it
        self._dropped[key] = next((d, p) for d, p in problems.items() if p)
        return None

    def _compute(self, stage: Stage, parts: KeyParts, key: str) -> dict[str, str]:
        inputs = {name: self.get(name) for name in self._input_names(stage)}
        stage_cfg = getattr(self.cfg.stages, stage.name) if stage.config else None
        backend = self._backend(stage.slot) if stage.slot else None
        try:
            with fixed_numeric_threads():          # equal inputs give equal bytes, whatever the thread settings
                produced = stage.run(inputs=inputs, cfg=stage_cfg, backend=backend, run_cfg=self.cfg)
        except StageFailed as failed:              # keep what it has (e.g. what reached the arm), unindexed
            for name, artifact in failed.outputs.items():
                self.digests[f"{stage.name}.{name}"] = self.store.put_artifact(
                    artifact, meta={"stage": stage.name, "output": name})
                self._loaded[f"{stage.name}.{name}"] = artifact
            raise failed.error from None
        except TwinframeError:
            self._keep_model_log(stage, backend)   # what a paid model was asked and said is never lost
            raise
        unexpected = set(produced) ^ set(stage.outputs)
        if unexpected:
            raise PipelineError(f"{stage.name} produced outputs {sorted(produced)} but declares "
                                f"{sorted(stage.outputs)}; this is a bug in the stage")
        outputs = {}
        for name, artifact in produced.items():
            # The tree holds content only (no run id or time), so equal outputs get equal digests.
            digest = self.store.put_artifact(artifact, meta={"stage": stage.name, "output": name})
            outputs[name] = digest
            self._loaded[f"{stage.name}.{name}"] = artifact
        if stage.cached:
            self.store.commit(key, {"outputs": outputs, "stage": stage.name, "key_parts": parts.as_dict(),
                                    "created": time.time(), "run_id": self.run_id})
        return outputs

    def _keep_model_log(self, stage: Stage, backend) -> None:
        exchanges = list(getattr(backend, "exchanges", None) or [])
        if exchanges and "modellog" in stage.outputs:
            from twinframe.core.artifacts import ModelLog
            log = ModelLog(backend=getattr(backend.settings, "kind", ""), exchanges=exchanges)
            self.digests[f"{stage.name}.modellog"] = self.store.put_artifact(
                log, meta={"stage": stage.name, "output": "modellog"})
            backend.exchanges.clear()

    def _backend(self, slot: str):
        if slot not in self._backends:
            settings = getattr(self.cfg.backends, slot)
            cls = self.flow.slots[slot][settings.kind]
            self._backends[slot] = cls(settings)
        return self._backends[slot]

    def get(self, name: str):
        """The artifact called `stage.output` (or `input.x`) of this run, decoded and verified."""
        if name not in self._loaded:
            try:
                self._loaded[name] = self.store.get_artifact(self.digests[name])
            except KeyError:
                raise PipelineError(f"{name} is not available in this run") from None
        return self._loaded[name]

    def _why(self, stage: Stage, parts: KeyParts) -> str:
        if self.flow.index(stage.name) >= self.from_i:
            return "forced (--from)"
        if not stage.cached:
            return "never cached"
        dropped = self._dropped.get(parts.key())
        if dropped:
            digest, problem = dropped
            return (f"output {digest[7:19]} found corrupt in the store (moved aside)" if problem == "corrupt"
                    else f"output {digest[7:19]} missing from the store (removed by gc or by hand)")
        old = self._previous.get(stage.name)
        return explain_change(old, parts) if old else "first run"

    # ------------------------------------------------------------------ status (no execution)
    def status(self) -> list[StageReport]:
        out = []
        self.ingest()
        blocked = ""
        for stage in self.selected():
            try:
                parts = self.key_parts(stage)
            except PipelineError:
                out.append(StageReport(stage.name, "would run", reason=f"after {blocked} re-runs "
                                       "(stops there if it gives the same bytes)"))
                continue
            key = parts.key()
            manifest = None if self.forced(stage) else self.store.lookup(key)
            if manifest is not None and all(self.store.has_blob(d) for d in manifest["outputs"].values()):
                for name, digest in manifest["outputs"].items():
                    self.digests[f"{stage.name}.{name}"] = digest
                out.append(StageReport(stage.name, "cached", outputs=dict(manifest["outputs"]), key=key,
                                       reason="inputs, settings and code unchanged"))
            else:
                blocked = blocked or stage.name
                out.append(StageReport(stage.name, "would run", key=key, reason=self._why(stage, parts)))
        return out

    # ------------------------------------------------------------------ the record
    def record(self, status: str, error: str = "", summary: Optional[dict] = None) -> dict:
        rec = {"run_id": self.run_id, "flow": self.flow.name, "config": self.config_id,
               "started": self.started, "finished": time.time(), "status": status, "error": error,
               "overrides": list(self.overrides),
               "inputs": {k: v for k, v in self.digests.items() if k.startswith("input.")},
               "stages": [{**r.as_json(), "key": r.key, "key_parts": r.key_parts,
                           **({"warnings": r.warnings} if r.warnings else {})} for r in self.reports],
               "summary": summary or {}, **({"notes": self.notes} if self.notes else {})}
        self.store.save_run(rec)
        return rec


def _warning_lines(caught: list, limit: int = 20) -> list[str]:
    lines = []
    for w in caught:
        line = f"{w.category.__name__}: {w.message} ({Path(w.filename).name}:{w.lineno})"
        if line not in lines:
            lines.append(line)
    return lines[:limit]


def _previous_key_parts(store: ArtifactStore, config_id: str) -> dict[str, dict]:
    """Key parts of each stage's latest run for this config, to explain what changed since (from the run index)."""
    return store.records.latest_key_parts(config_id)


def _get_path(model: Any, path: str):
    cur = model
    for p in path.split("."):
        cur = getattr(cur, p, None) if not isinstance(cur, dict) else cur.get(p)
    return cur


def _json_value(v):
    if isinstance(v, BaseModel):
        return v.model_dump(mode="json")
    if isinstance(v, Path):
        return str(v)
    return v


def format_exception(e: BaseException) -> str:
    return "".join(traceback.format_exception(e))


def artifact_getter(run: "Run"):
    """`get(name)` for a flow's summarize: the artifact the run holds under `name`, or None when it has none
    or it cannot be read (a summary reports what is there, never fails for what is not)."""
    def get(name: str):
        if name not in run.digests:
            return None
        try:
            return run.get(name)
        except TwinframeError:
            return None
    return get
