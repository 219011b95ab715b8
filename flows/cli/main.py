"""The `twinframe` command: run, status, dag, batch, artifacts, and the arm and capture tools."""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Optional

from twinframe.core.errors import ConfigError, TwinframeError

EPILOG = "Exit codes: 0 done, 1 a pipeline error, 2 bad usage or config. Docs: README.md and docs/."


def main(argv: Optional[list[str]] = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return 2
    try:
        return args.func(args) or 0
    except TwinframeError as e:
        if getattr(args, "debug", False):
            import traceback
            traceback.print_exc()
        print(f"twinframe: {e}", file=sys.stderr)
        return e.exit_code
    except BrokenPipeError:                  # `twinframe ... | head`: the reader left, nothing to report
        sys.stderr.close()
        return 0
    except KeyboardInterrupt:
        print("twinframe: interrupted; the store keeps every stage that finished", file=sys.stderr)
        return 130


# ---------------------------------------------------------------------- run / status / dag

def cmd_run(args) -> int:
    from twinframe.flows import api
    from twinframe.flows.cli.progress import StageProgress

    overrides = [*args.set, *(["arm.execute=true"] if args.execute else [])]
    loaded = api.load(args.config, overrides)
    store = api.open_store(loaded.cfg, args.store)
    progress = StageProgress(enabled=not args.quiet)
    result = api.execute(loaded, store=store, from_stage=args.from_stage, to_stage=args.to_stage,
                         progress=progress, notice=progress.note)
    if args.json:
        print(json.dumps(result.as_json(), indent=1))
    elif not args.quiet:
        _print_summary(result)
    code = 0
    if result.error is not None:
        if args.debug and result.error.__cause__ is not None:
            from twinframe.flows.engine.runner import format_exception
            print(format_exception(result.error.__cause__), file=sys.stderr)
        print(f"twinframe: {result.error}", file=sys.stderr)
        code = result.error.exit_code
    if result.prefect_lost:        # Prefect's exit hooks would retry sending to the dead server for minutes
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


def cmd_status(args) -> int:
    from twinframe.flows import api
    from twinframe.flows.cli.progress import format_stage

    loaded = api.load(args.config, args.set)
    reports = api.status(loaded, store=api.open_store(loaded.cfg, args.store), from_stage=args.from_stage,
                         to_stage=args.to_stage)
    if args.json:
        print(json.dumps({"flow": loaded.flow.name, "stages": [r.as_json() for r in reports]}, indent=1))
    else:
        for r in reports:
            print(format_stage(r))
    return 0


def cmd_dag(args) -> int:
    from twinframe.flows.pipelines.catalog import FLOWS

    flows = [FLOWS[args.flow]] if args.flow else list(FLOWS.values())
    for flow in flows:
        print(f"{flow.name} flow")
        for s in flow.stages:
            ins = ", ".join([*s.inputs, *(f"[{i}]" for i in s.optional_inputs)]) or "(config)"
            outs = ", ".join(f"{n}: {t.__name__}" for n, t in s.outputs.items())
            slot = f" [backend: {s.slot}]" if s.slot else ""
            cache = "" if s.cached else " (never cached)"
            print(f"  {s.name:<12} {ins}  ->  {outs}{slot}{cache}")
        print()
    return 0


def _print_summary(result) -> None:
    s = result.summary
    if "task" in s:
        t = s["task"]
        print(f"task: {t['tool']} -> {t['target']} ({t['action']}); feature: {t['feature']} ({t['feature_type']})",
              file=sys.stderr)
    if "frame" in s:
        f = s["frame"]
        print("frame: origin " + _vec(f["origin"]) + " m, z " + _vec(f["z_axis"]) +
              f", confidence {f['confidence']:.2f}", file=sys.stderr)
    if "dispatch" in s:
        d = s["dispatch"]
        verb = "sent" if d.get("executed") else "planned (dry run; --execute to move)"
        print(f"arm: {len(d.get('commands', []))} commands {verb} to {d.get('link')}", file=sys.stderr)
    print(f"run {result.run.run_id}: inspect with `twinframe artifacts ls --run {result.run.run_id}`",
          file=sys.stderr)


def _vec(v) -> str:
    return "[" + ", ".join(f"{x:+.4f}" for x in v) + "]"


# ---------------------------------------------------------------------- batch

def cmd_batch(args) -> int:
    from twinframe.flows import batch
    return batch.run_batch(Path(args.file), json_out=args.json, store_override=args.store, quiet=args.quiet,
                           workers=args.workers, cluster=args.cluster, retries=args.retries)


# ---------------------------------------------------------------------- artifacts

def cmd_artifacts(args) -> int:
    from twinframe.flows import api, inspect

    store = api.open_store(None, args.store, writable=args.action == "gc")   # reading works on a read-only store
    if args.action == "ls":
        rows = inspect.list_artifacts(store, args.run)
        if args.json:
            print(json.dumps(rows, indent=1))
            return 0
        if not rows:
            print(f"no artifacts in {store.root}; run a config first (twinframe run configs/hammer_nail.yaml)")
        for r in rows:
            print(f"{r['digest'][7:19]}  {r['when']}  {r['run_id']}  {r['stage'] + '.' + r['output']:<28} "
                  f"{r['type']:<12} {r['bytes']:>9} B  {', '.join(r['parts'])}")
        return 0
    if args.action == "gc":
        out = inspect.gc(store, dry_run=args.dry_run)
        print(json.dumps(out) if args.json else
              f"{'would remove' if args.dry_run else 'removed'} {out['removed_blobs']} blobs and "
              f"{out['removed_temp_files']} stale temp files ({out['freed_bytes']} bytes); kept {out['kept_blobs']}")
        return 0
    if not args.ref:
        raise ConfigError(f"artifacts {args.action} needs an artifact: a digest prefix from `twinframe artifacts ls`, "
                          "or RUN_ID/stage.output (RUN_ID may be `latest`)")
    if args.action == "export":
        if args.ref == "latest" or (len(args.ref) > 15 and args.ref[8] == "-" and "/" not in args.ref):
            digests = inspect.run_outputs(store, args.ref)
        else:
            digests = [inspect.resolve(store, args.ref)]
        out_dir = Path(args.to)
        for p in inspect.export(store, digests, out_dir):
            print(p)
        return 0
    digest = inspect.resolve(store, args.ref)
    if args.action == "show":
        print(json.dumps(inspect.show(store, digest), indent=1))
    elif args.action == "lineage":
        chain = inspect.lineage(store, digest)
        if args.json:
            print(json.dumps(chain, indent=1))
        for e in chain:
            ins = ", ".join(f"{k}={v[7:17]}" for k, v in e["inputs"].items()) or "(config only)"
            print(f"{e['digest'][7:19]}  {e['stage']}.{e['output']}  <- {ins}   (run {e['run_id']})")
    return 0


# ---------------------------------------------------------------------- prefect

def cmd_prefect(args) -> int:
    from twinframe.flows.engine import prefect_env
    if args.action == "status":
        up = prefect_env.server_healthy(args.port)
        print(f"local Prefect server on 127.0.0.1:{args.port}: {'running' if up else 'not running'}"
              + (f"; UI at http://127.0.0.1:{args.port}" if up else ""))
    elif args.action == "start":
        prefect_env.ensure_server(args.port, lambda m: print(m, file=sys.stderr))
        print(f"local Prefect server running; UI at http://127.0.0.1:{args.port}")
    else:
        print("stopped" if prefect_env.stop_server() else "no server started by twinframe is running")
    return 0


# ---------------------------------------------------------------------- the parser

def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="twinframe", epilog=EPILOG,
                                description="From a task said in plain words to a task frame on a real object, and to a 5-DOF arm.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    def common(sp, config=True):
        if config:
            sp.add_argument("config", help="a run config YAML (see configs/)")
            sp.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE",
                            help="override any config field, e.g. --set stages.twin.seed=3")
            sp.add_argument("--from", dest="from_stage", metavar="STAGE", help="recompute STAGE and all after it")
            sp.add_argument("--to", dest="to_stage", metavar="STAGE", help="stop after STAGE")
        sp.add_argument("--store", type=Path, help="artifact store root (default: store.root, $TWINFRAME_STORE, ./artifacts)")
        sp.add_argument("--json", action="store_true", help="print one JSON object on stdout")
        sp.add_argument("--debug", action="store_true", help="show tracebacks")

    r = sub.add_parser("run", help="run a config (cached stages are reused)")
    common(r)
    r.add_argument("--execute", action="store_true", help="really move the arm (default: dry run)")
    r.add_argument("--quiet", action="store_true", help="no progress display")
    r.set_defaults(func=cmd_run)

    s = sub.add_parser("status", help="which stages are cached, which would run, and why")
    common(s)
    s.set_defaults(func=cmd_status)

    d = sub.add_parser("dag", help="show the stages of each flow and what feeds what")
    d.add_argument("--flow", choices=["feature", "pointing"])
    d.set_defaults(func=cmd_dag)

    b = sub.add_parser("batch", help="run a list of configs and/or a sweep over --set values")
    b.add_argument("file", help="a batch YAML (see configs/batch_example.yaml)")
    where = b.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="N",
                       help="run up to N items at once in worker processes here (default: batch.workers, else the cores here)")
    where.add_argument("--cluster", metavar="tcp://HOST:PORT|local:N",
                       help="run the items on a Dask cluster (default: batch.cluster, else $TWINFRAME_DASK_SCHEDULER)")
    b.add_argument("--retries", type=int, metavar="N", help="re-runs of an item whose worker died (default: batch.retries, 1)")
    b.add_argument("--store", type=Path)
    b.add_argument("--json", action="store_true")
    b.add_argument("--quiet", action="store_true")
    b.add_argument("--debug", action="store_true")
    b.set_defaults(func=cmd_batch)

    a = sub.add_parser("artifacts", help="inspect the store: ls, show, lineage, export, gc")
    a.add_argument("action", choices=["ls", "show", "lineage", "export", "gc"])
    a.add_argument("ref", nargs="?", help="digest prefix, RUN_ID/stage.output, or (export) a RUN_ID or `latest`")
    a.add_argument("--run", help="ls: only this run's artifacts")
    a.add_argument("--to", default="out", help="export: folder to write into (default ./out)")
    a.add_argument("--dry-run", action="store_true", help="gc: say what would go, delete nothing")
    a.add_argument("--store", type=Path)
    a.add_argument("--json", action="store_true")
    a.add_argument("--debug", action="store_true")
    a.set_defaults(func=cmd_artifacts)

    pf = sub.add_parser("prefect", help="the local Prefect server twinframe reports runs to")
    pf.add_argument("action", choices=["status", "start", "stop"])
    pf.add_argument("--port", type=int, default=4200)
    pf.set_defaults(func=cmd_prefect)

    for extra in _EXTRA_COMMANDS:
        extra(sub)
    return p


def _extra_commands() -> list:
    """Subcommands that live in their own modules, each exposing add_command(subparsers)."""
    from twinframe.flows.cli import arm as cli_arm
    from twinframe.flows.cli import capture as cli_capture
    from twinframe.flows.cli import doctor
    from twinframe.flows.cli import report as cli_report
    return [cli_capture.add_command, cli_arm.add_commands, doctor.add_command, cli_report.add_commands]


_EXTRA_COMMANDS = _extra_commands()


if __name__ == "__main__":
    sys.exit(main())
