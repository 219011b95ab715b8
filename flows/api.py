"""The Python API behind the CLI: load a config, run it as a Prefect flow, ask its status."""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

from pydantic import BaseModel

from twinframe.core.errors import ConfigError, TwinframeError
from twinframe.flows.engine.runner import FlowDef, Run, StageReport
from twinframe.flows.engine.store import ArtifactStore
from twinframe.flows.pipelines import config as config_mod
from twinframe.flows.pipelines.catalog import FLOWS

_MODELS: dict[str, type[BaseModel]] = {}


@dataclass
class Loaded:
    flow: FlowDef
    cfg: BaseModel
    config_id: str
    path: Optional[Path]


def run_model(flow: FlowDef) -> type[BaseModel]:
    if flow.name not in _MODELS:
        _MODELS[flow.name] = config_mod.build_run_model(flow.name, flow.stages, flow.slots, flow.extra_fields)
    return _MODELS[flow.name]


def load(path: Path | str, overrides: list[str] = (), *, data: Optional[dict] = None) -> Loaded:
    """Read, override and validate a run config; every problem reported at once (ConfigError)."""
    path = Path(path) if path is not None else None
    raw = data if data is not None else config_mod.read_yaml(path)
    raw = config_mod.apply_overrides(raw, list(overrides))
    name = raw.get("flow")
    if name not in FLOWS:
        import difflib
        hint = difflib.get_close_matches(str(name), list(FLOWS), n=1)
        raise ConfigError(f"{path}: flow: {'missing' if name is None else repr(name) + ' is not a flow'}; "
                          f"use one of {', '.join(FLOWS)}" + (f" (did you mean {hint[0]!r}?)" if hint else ""))
    flow = FLOWS[name]
    base = path.resolve().parent if path else Path.cwd()
    cfg = config_mod.validate(run_model(flow), raw, str(path or "config"), base)
    config_id = str(path.resolve()) if path else (cfg.name or "inline")
    return Loaded(flow, cfg, config_id, path)


def open_store(cfg: Optional[BaseModel] = None, override: Optional[Path] = None) -> ArtifactStore:
    root = override or (cfg.store.root if cfg is not None and cfg.store.root else None) \
        or Path(os.environ.get("TWINFRAME_STORE", "artifacts"))
    try:
        return ArtifactStore(Path(root))
    except OSError as e:
        raise ConfigError(f"store root {root} cannot be used: {e.strerror}; pick another with --store "
                          "or store.root") from None


def check_stage_names(flow: FlowDef, *names: Optional[str]) -> None:
    for n in names:
        if n:
            flow.stage(n)       # raises ConfigError with the list of stages


@dataclass
class RunResult:
    run: Run
    summary: dict
    error: Optional[TwinframeError] = None

    def as_json(self) -> dict:
        out = {"flow": self.run.flow.name, "run_id": self.run.run_id, "store": str(self.run.store.root),
               "stages": [r.as_json() for r in self.run.reports]}
        out.update(self.summary)
        if self.error is not None:
            out["error"] = {"type": type(self.error).__name__, "message": str(self.error)}
            if getattr(self.error, "details", None):            # a refusal says why as data, too
                out["error"]["details"] = self.error.details
        return out


def execute(loaded: Loaded, *, store: Optional[ArtifactStore] = None, from_stage: Optional[str] = None,
            to_stage: Optional[str] = None, progress: Optional[Callable[[StageReport, bool], None]] = None,
            use_prefect: bool = True, notice: Callable[[str], None] = lambda m: None) -> RunResult:
    """Run a loaded config. Errors of the pipeline are returned in the result, never lost."""
    check_stage_names(loaded.flow, from_stage, to_stage)
    store = store or open_store(loaded.cfg)
    run = Run(loaded.flow, loaded.cfg, store, config_id=loaded.config_id, from_stage=from_stage,
              to_stage=to_stage, progress=progress)
    run.ingest()                     # input files are read and checked before any stage or Prefect starts
    run.check_inputs()
    error = None
    try:
        if use_prefect:
            from twinframe.flows.engine import prefect_env
            prefect_env.configure(loaded.cfg.prefect.mode, loaded.cfg.prefect.port, store.root / "logs", notice)
            from twinframe.flows.engine.prefect_flows import run_flow
            run_flow(run, name=Path(loaded.config_id).stem)
        else:
            for stage in run.selected():
                run.execute_stage(stage)
    except TwinframeError as e:
        error = e
    summary = loaded.flow.summarize(loaded.cfg, _getter(run))
    run.record("failed" if error else "ok", str(error) if error else "", summary)
    return RunResult(run, summary, error)


def status(loaded: Loaded, *, store: Optional[ArtifactStore] = None, from_stage: Optional[str] = None,
           to_stage: Optional[str] = None) -> list[StageReport]:
    check_stage_names(loaded.flow, from_stage, to_stage)
    store = store or open_store(loaded.cfg)
    return Run(loaded.flow, loaded.cfg, store, config_id=loaded.config_id, from_stage=from_stage,
               to_stage=to_stage).status()


def _getter(run: Run):
    def get(name: str):
        if name not in run.digests:
            return None
        try:
            return run.get(name)
        except TwinframeError:
            return None
    return get
