"""The Python API behind the CLI: load a config, run it as a Prefect flow, ask its status."""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

from pydantic import BaseModel

from twinframe.core.errors import ConfigError, StoreError, TwinframeError
from twinframe.flows.engine.runner import FlowDef, Run, StageReport, artifact_getter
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
    overrides: tuple[str, ...] = ()          # the --set values, as given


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
    return Loaded(flow, cfg, config_id, path, tuple(overrides))


def open_store(cfg: Optional[BaseModel] = None, override: Optional[Path] = None,
               writable: bool = True) -> ArtifactStore:
    root = override or (cfg.store.root if cfg is not None and cfg.store.root else None) \
        or Path(os.environ.get("TWINFRAME_STORE", "artifacts"))
    try:
        return ArtifactStore(Path(root), writable=writable)
    except StoreError as e:          # a read-only folder, a file, a full disk: the --store given cannot serve
        raise ConfigError(str(e)) from None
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
    prefect_lost: bool = False        # the Prefect server stopped answering during the run

    def as_json(self) -> dict:
        out = {"flow": self.run.flow.name, "run_id": self.run.run_id, "store": str(self.run.store.root),
               "stages": [r.as_json() for r in self.run.reports]}
        out.update(self.summary)
        if self.run.notes:
            out["notes"] = list(self.run.notes)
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
    run.overrides = list(loaded.overrides)
    run.ingest()                     # input files are read and checked before any stage or Prefect starts
    for note in run.notes:
        notice(note)
    run.check_inputs()
    error, prefect_lost = None, False
    try:
        if use_prefect:
            from twinframe.flows.engine import prefect_env
            where = prefect_env.configure(loaded.cfg.prefect.mode, loaded.cfg.prefect.port, store.root / "logs",
                                          notice)
            from twinframe.flows.engine.prefect_flows import run_flow
            try:
                run_flow(run, name=Path(loaded.config_id).stem)
            except TwinframeError:
                raise
            except Exception as e:              # Prefect itself failed, most often its server went away
                prefect_lost = _note_prefect_failure(run, e, where, notice)
                done = {r.name for r in run.reports if r.status in ("ran", "cached")}
                for stage in run.selected():    # the stages Prefect did not get to run without it
                    if stage.name not in done:
                        run.execute_stage(stage)
            else:
                prefect_lost = _server_gone(run, where, notice)
        else:
            for stage in run.selected():
                run.execute_stage(stage)
    except TwinframeError as e:
        error = e
    summary = loaded.flow.summarize(loaded.cfg, artifact_getter(run))
    run.record("failed" if error else "ok", str(error) if error else "", summary)
    return RunResult(run, summary, error, prefect_lost)


def status(loaded: Loaded, *, store: Optional[ArtifactStore] = None, from_stage: Optional[str] = None,
           to_stage: Optional[str] = None) -> list[StageReport]:
    check_stage_names(loaded.flow, from_stage, to_stage)
    store = store or open_store(loaded.cfg)
    return Run(loaded.flow, loaded.cfg, store, config_id=loaded.config_id, from_stage=from_stage,
               to_stage=to_stage).status()


def _note_prefect_failure(run: Run, e: Exception, where: str, notice: Callable[[str], None]) -> bool:
    """Say (and note in the run's record) that Prefect failed around the stages, which then go on without
    it; only a stage's own error fails the run. True when the Prefect server no longer answers."""
    from twinframe.flows.engine import prefect_env

    url = os.environ.get("PREFECT_API_URL", "")
    lost = not url or not prefect_env.api_answers(url)
    why = f"{type(e).__name__}: {str(e)[:200]}"
    note = (f"the Prefect server ({where}) stopped answering during the run ({why}); the run went on without it "
            f"and its record is in the store (`twinframe artifacts ls --run {run.run_id}`); Prefect's UI shows it unfinished. "
            "Restart the server with `twinframe prefect start`" if lost else
            f"Prefect failed around the stages ({why}); the run went on without it and its record is in the "
            "store; run with --debug for Prefect's traceback")
    run.notes.append(note)
    notice(note)
    return lost


def _server_gone(run: Run, where: str, notice: Callable[[str], None]) -> bool:
    """After a flow Prefect did not fail: True (and a note) when its server no longer answers, since
    Prefect then gives up on recording the run's end without an error."""
    from twinframe.flows.engine import prefect_env

    url = os.environ.get("PREFECT_API_URL", "")
    if not url.startswith("http://127.0.0.1:") or prefect_env.api_answers(url):
        return False
    note = (f"the Prefect server ({where}) stopped answering during the run; the run finished and its record is "
            "in the store, but Prefect's UI shows it unfinished. Restart the server with `twinframe prefect start`")
    run.notes.append(note)
    notice(note)
    return True

