"""Looking into the store: list, show, lineage, export, and garbage collection that keeps what runs use."""
from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Iterator

from twinframe.core.errors import ConfigError, StoreError
from twinframe.flows.engine.store import ArtifactStore, Tree


def list_artifacts(store: ArtifactStore, run_id: str | None = None) -> list[dict]:
    """One row per artifact that a stored run produced or used, newest run first."""
    rows = []
    if run_id:
        found = store.records.find(run_id)          # one record, from the run index: no scan of runs/
        if found is None:
            raise ConfigError(f"no stored run starts with {run_id!r}; list runs with `twinframe artifacts ls`")
        runs = [found]
    else:
        runs = list(reversed(store.iter_runs()))
    seen = set()
    for rec in runs:
        for stage in rec.get("stages", []):
            for name, digest in stage.get("outputs", {}).items():
                if (digest in seen and not run_id) or not store.has_blob(digest):
                    continue
                seen.add(digest)
                try:
                    tree = store.get_tree(digest)
                except StoreError:                  # a corrupt or forged tree: `show` and `gc` say more
                    continue
                size = sum(_size(store, d) for d in tree.parts.values())
                rows.append({"digest": digest, "stage": stage["name"], "output": name, "type": tree.type_name,
                             "parts": list(tree.parts), "bytes": size, "run_id": rec["run_id"],
                             "when": time.strftime("%Y-%m-%d %H:%M", time.localtime(rec.get("started", 0)))})
    return rows


def resolve(store: ArtifactStore, ref: str) -> str:
    """A digest, a unique digest prefix (with or without `sha256:`), or `RUN/stage.output`."""
    if "/" in ref:
        run_ref, _, out = ref.partition("/")
        stage, _, output = out.partition(".")
        rec = store.records.find(run_ref)
        if rec is None:
            raise ConfigError(f"no stored run matches {run_ref!r}")
        for s in rec.get("stages", []):
            if s["name"] == stage and (output or len(s["outputs"]) == 1):
                outs = s["outputs"]
                if output in outs:
                    return outs[output]
                if not output:
                    return next(iter(outs.values()))
        raise ConfigError(f"run {rec['run_id']} has no output {out!r}")
    hexpart = ref.split(":")[-1].lower()
    if len(hexpart) == 64:
        return "sha256:" + hexpart
    if len(hexpart) < 6:
        raise ConfigError(f"{ref!r} is too short to name an artifact; give at least 6 hex digits")
    matches = {p.parent.name + p.name for p in (store.objects / hexpart[:2]).glob(hexpart[2:] + "*")
               if not p.name.startswith(".") and ".corrupt" not in p.name}
    if len(matches) != 1:
        raise ConfigError(f"{ref!r} matches {len(matches)} blobs; give more digits"
                          if matches else f"no artifact {ref!r} in {store.root}")
    return "sha256:" + matches.pop()


def show(store: ArtifactStore, digest: str) -> dict:
    tree = store.get_tree(digest)
    out = {"digest": digest, "type": tree.type_name, "meta": tree.meta,
           "parts": {n: {"digest": d, "bytes": _size(store, d)} for n, d in tree.parts.items()}}
    for name, d in tree.parts.items():
        if name.endswith(".json"):
            out.setdefault("content", {})[name] = json.loads(store.get_blob(d))
    return out


def lineage(store: ArtifactStore, digest: str) -> list[dict]:
    """The chain of stages that made an artifact, back to the run's inputs."""
    return lineage_from(producers(store.iter_runs()), digest)


def lineage_in_run(rec: dict, digest: str) -> list[dict]:
    """`lineage` within one run record (every stage lists its inputs' digests), without reading other runs."""
    return lineage_from(producers([rec]), digest)


def lineage_from(producer: dict[str, dict], digest: str) -> list[dict]:
    """Walk back from `digest` through `producer` (digest -> the stage output that made it)."""
    chain, todo, seen = [], [digest], set()
    while todo:
        d = todo.pop()
        if d in seen or d not in producer:
            continue
        seen.add(d)
        entry = producer[d]
        chain.append(entry)
        todo += list(entry["inputs"].values())
    return chain


def export(store: ArtifactStore, digests: list[str], out_dir: Path) -> list[Path]:
    """Write each artifact's parts as `<stage>.<output>.<part>` files into out_dir, and nowhere else.

    The names come from tree blobs, which the store validates on read; each path is checked again to lie
    directly in out_dir (a symlink placed there cannot redirect a write). ConfigError when out_dir is a
    file or cannot be created.
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ConfigError(f"export --to {out_dir}: that is an existing file, expected a folder (it is created "
                          "when missing); give a folder path, e.g. --to out/")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ConfigError(f"export --to {out_dir}: the folder cannot be created ({e.strerror}: "
                          f"{e.filename or out_dir}); give a folder you can write to") from None
    base = out_dir.resolve()
    plan = []
    for digest in digests:
        tree = store.get_tree(digest)
        meta = tree.meta
        prefix = f"{meta.get('stage', 'artifact')}.{meta.get('output', tree.type_name)}"
        for name, d in tree.parts.items():
            path = out_dir / f"{prefix}.{name}"
            if path.resolve().parent != base:
                raise StoreError(f"export: artifact {digest[:19]} would write {path.resolve()}, outside {base}; "
                                 "nothing was written for it, check the store with `twinframe artifacts show`")
            plan.append((path, d))
    written = []
    for path, d in plan:
        try:
            path.write_bytes(store.get_blob(d))
        except OSError as e:
            raise ConfigError(f"export: cannot write {path} ({e.strerror}); give a folder you can write to "
                              "with --to") from None
        written.append(path)
    return written


def run_outputs(store: ArtifactStore, run_id: str) -> list[str]:
    rec = store.records.find(run_id)
    if rec is not None:
        return [d for s in rec["stages"] for d in s.get("outputs", {}).values()]
    raise ConfigError(f"no stored run matches {run_id!r}; list runs with `twinframe artifacts ls`")


def gc(store: ArtifactStore, dry_run: bool = False) -> dict:
    """Delete blobs that no run record and no index entry reaches, plus stale temp files.

    What a stored run references is never deleted: every output and input digest of every run
    record, and every index manifest, is a root, and roots keep the parts of their trees.
    """
    roots: set[str] = store.records.referenced_digests()    # every run's inputs and outputs, from the run index
    for key in list(store.index.iterkeys()):
        manifest = store.index.get(key) or {}
        roots |= set(manifest.get("outputs", {}).values())
    live = set()
    for d in roots:
        live.add(d)
        try:
            live |= set(store.get_tree(d).parts.values())
        except StoreError:
            pass
    removed, freed, stale = 0, 0, 0
    now = time.time()
    for path in _all_blobs(store):
        name = path.parent.name + path.name
        if path.name.startswith(".tmp-"):
            if now - path.stat().st_mtime > 3600:       # a writer died; a live one renames within seconds
                stale += 1
                freed += path.stat().st_size
                if not dry_run:
                    path.unlink(missing_ok=True)
            continue
        if ".corrupt" in path.name or "sha256:" + name not in live:
            removed += 1
            freed += path.stat().st_size
            if not dry_run:
                path.unlink(missing_ok=True)
    return {"removed_blobs": removed, "removed_temp_files": stale, "freed_bytes": freed,
            "kept_blobs": len(live), "dry_run": dry_run}


def producers(records) -> dict[str, dict]:
    """digest -> the stage output of these run records that made it (the first record to name it wins)."""
    out: dict[str, dict] = {}
    for rec in records:
        for s in rec.get("stages", []):
            inputs = (s.get("key_parts") or {}).get("inputs", {})
            for name, d in (s.get("outputs") or {}).items():
                out.setdefault(d, {"digest": d, "stage": s["name"], "output": name, "run_id": rec["run_id"],
                                   "inputs": inputs})
    return out


def _all_blobs(store: ArtifactStore) -> Iterator[Path]:
    for sub in store.objects.iterdir():
        if sub.is_dir():
            yield from (p for p in sub.iterdir() if p.is_file())


def _size(store: ArtifactStore, digest: str) -> int:
    try:
        return store.blob_path(digest).stat().st_size
    except FileNotFoundError:
        return 0


__all__ = ["list_artifacts", "resolve", "show", "lineage", "export", "run_outputs", "gc", "Tree"]
