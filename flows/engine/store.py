"""Content-addressed artifact store: immutable blobs by SHA-256, artifact trees, and a stage index.

Layout under the root (see artifacts/README.md): `objects/ab/cdef...` blobs, `index/` a diskcache
database from stage cache key to output manifest, `runs/` run records, `locks/` per-key lock files.
Blobs are written to a temp file and renamed, so a killed writer never leaves a half blob under a
real name; the index entry is written only after every blob it names is in place. Reads re-hash.
"""
from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import diskcache

from twinframe.core import codec
from twinframe.core.artifacts import ARTIFACT_TYPES, Artifact
from twinframe.core.errors import StoreError
from twinframe.flows.engine.records import RunIndex

TREE_KIND = "twinframe.tree/1"
ALLOWED_SUFFIXES = (".json", ".png", ".npz", ".ply")


def sha256(data: bytes) -> str:
    return "sha256:" + hashlib.sha256(data).hexdigest()


@dataclass(frozen=True)
class Tree:
    """An artifact as stored: its type and the digest of each named part."""

    digest: str
    type_name: str
    parts: dict[str, str]
    meta: dict


class ArtifactStore:
    """One store root shared safely by many processes on one filesystem."""

    def __init__(self, root: Path):
        self.root = Path(root)
        self.objects = self.root / "objects"
        self.runs = self.root / "runs"
        self.locks = self.root / "locks"
        for d in (self.objects, self.runs, self.locks):
            d.mkdir(parents=True, exist_ok=True)
        # No eviction: an index entry is only dropped by `gc` or when its blobs are found bad.
        self.index = diskcache.Cache(str(self.root / "index"), eviction_policy="none",
                                     size_limit=2**62, cull_limit=0)
        self.records = RunIndex(self.root)      # what runs/ holds, without reading every record

    # ------------------------------------------------------------------ blobs
    def blob_path(self, digest: str) -> Path:
        hexd = _hex(digest)
        return self.objects / hexd[:2] / hexd[2:]

    def put_blob(self, data: bytes) -> str:
        digest = sha256(data)
        path = self.blob_path(digest)
        if path.exists():
            return digest
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-")
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)          # atomic: readers see the whole blob or none
        except BaseException:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            raise
        return digest

    def get_blob(self, digest: str) -> bytes:
        path = self.blob_path(digest)
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            raise StoreError(f"blob {digest[:19]} is missing from the store at {self.root}; "
                             "re-run the stage that made it (twinframe run CONFIG --from STAGE)") from None
        if sha256(data) != digest:
            raise StoreError(f"blob {digest[:19]} is corrupt (its bytes hash to {sha256(data)[:19]}); "
                             "it will be recomputed on the next run, or remove it with `twinframe artifacts gc`")
        return data

    def has_blob(self, digest: str) -> bool:
        return self.blob_path(digest).exists()

    def quarantine(self, digest: str) -> None:
        """Move a bad blob aside so it is never returned and the next put writes a good copy."""
        path = self.blob_path(digest)
        if path.exists():
            os.replace(path, path.with_name(path.name + f".corrupt-{int(time.time())}"))

    # ------------------------------------------------------------------ artifacts
    def put_artifact(self, artifact: Artifact, meta: dict | None = None) -> str:
        parts = artifact.parts()
        for name in parts:
            if not name.endswith(ALLOWED_SUFFIXES):
                raise StoreError(f"artifact part {name!r} has a format the store does not keep; "
                                 f"allowed: {', '.join(ALLOWED_SUFFIXES)}")
        digests = {name: self.put_blob(data) for name, data in sorted(parts.items())}
        tree = {"kind": TREE_KIND, "type": artifact.type_name, "schema": artifact.schema_version,
                "parts": digests, "meta": meta or {}}
        return self.put_blob(codec.json_bytes(tree))

    def get_tree(self, digest: str) -> Tree:
        data = self.get_blob(digest)
        try:
            tree = json.loads(data)
            assert tree.get("kind") == TREE_KIND
        except (ValueError, AssertionError):
            raise StoreError(f"{digest[:19]} is a blob, not an artifact; show it with "
                             "`twinframe artifacts show` on the artifact that holds it") from None
        return Tree(digest, tree["type"], tree["parts"], tree.get("meta", {}))

    def get_parts(self, digest: str) -> dict[str, bytes]:
        tree = self.get_tree(digest)
        return {name: self.get_blob(d) for name, d in tree.parts.items()}

    def get_artifact(self, digest: str):
        tree = self.get_tree(digest)
        cls = ARTIFACT_TYPES.get(tree.type_name)
        if cls is None:
            raise StoreError(f"artifact {digest[:19]} has type {tree.type_name!r}, which this version of "
                             "twinframe does not know; upgrade twinframe or re-run the stage")
        return cls.from_parts({name: self.get_blob(d) for name, d in tree.parts.items()})

    def verify_artifact(self, digest: str) -> bool:
        """True when the tree and every part are present and hash right; bad blobs are quarantined."""
        try:
            tree = self.get_tree(digest)
            for d in tree.parts.values():
                self.get_blob(d)
            return True
        except StoreError:
            for d in self._tree_blobs_quiet(digest):
                if self.has_blob(d):
                    try:
                        self.get_blob(d)
                    except StoreError:
                        self.quarantine(d)
            return False

    def _tree_blobs_quiet(self, digest: str) -> list[str]:
        try:
            return [digest, *self.get_tree(digest).parts.values()]
        except StoreError:
            return [digest]

    # ------------------------------------------------------------------ index and locks
    def lookup(self, key: str) -> dict | None:
        return self.index.get(key)

    def commit(self, key: str, manifest: dict) -> None:
        for digest in manifest["outputs"].values():
            if not self.has_blob(digest):
                raise StoreError(f"refusing to index {key[:12]}: output {digest[:19]} is not in the store")
        self.index.set(key, manifest)

    def forget(self, key: str) -> None:
        self.index.delete(key)

    @contextlib.contextmanager
    def lock(self, key: str) -> Iterator[None]:
        """Exclusive per-key lock across processes; the OS releases it if the holder dies."""
        path = self.locks / (_hex(key)[:32] + ".lock")
        with open(path, "a+b") as f:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(f.fileno(), fcntl.LOCK_UN)

    # ------------------------------------------------------------------ run records
    def save_run(self, record: dict) -> Path:
        path = self.runs / f"{record['run_id']}.json"
        fd, tmp = tempfile.mkstemp(dir=self.runs, prefix=".tmp-")
        with os.fdopen(fd, "w") as f:
            json.dump(record, f, indent=1, sort_keys=True)
        os.replace(tmp, path)
        self.records.add(record)
        return path

    def iter_runs(self) -> list[dict]:
        out = []
        for p in sorted(self.runs.glob("*.json")):
            with contextlib.suppress(ValueError, OSError):
                out.append(json.loads(p.read_text()))
        return sorted(out, key=lambda r: r.get("started", 0))

    def close(self) -> None:
        self.index.close()
        self.records.close()


def _hex(digest: str) -> str:
    return digest.split(":", 1)[-1]
