"""Content-addressed artifact store: immutable blobs by SHA-256, artifact trees, and a stage index.

Layout under the root (see artifacts/README.md): `objects/ab/cdef...` blobs, `index/` a diskcache
database from stage cache key to output manifest, `runs/` run records, `locks/` per-key lock files.
Blobs are written to a temp file and renamed, so a killed writer never leaves a half blob under a
real name; the index entry is written only after every blob it names is in place. Reads re-hash.
"""
from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import json
import os
import re
import sqlite3
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import diskcache

from twinframe.core import codec
from twinframe.core.artifacts import ARTIFACT_TYPES, Artifact
from twinframe.core.errors import StoreError
from twinframe.flows.engine.filesystems import is_network_filesystem
from twinframe.flows.engine.records import RunIndex

TREE_KIND = "twinframe.tree/1"
ALLOWED_SUFFIXES = (".json", ".png", ".npz", ".ply")
# What a name read back from the store may look like: a store is data, and data may have been tampered with.
_DIGEST = re.compile(r"sha256:[0-9a-f]{64}")
_PART_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,127}")
_META_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_-]{0,63}")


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

    def __init__(self, root: Path, writable: bool = True):
        """writable=False opens an existing store for reading only (listing, showing, exporting), which
        also works on a read-only file system; the index is then opened on first use."""
        self.root = Path(root).absolute()      # reported in records and JSON: meaningful from any folder
        self.objects = self.root / "objects"
        self.runs = self.root / "runs"
        self.locks = self.root / "locks"
        self._index = None
        self.records = RunIndex(self.root)      # what runs/ holds, without reading every record
        if not writable:
            if not self.objects.is_dir():
                raise StoreError(f"no store at {self.root} (it has no objects/ folder); give the store's folder "
                                 "with --store, or run a config first")
            return
        try:
            for d in (self.objects, self.runs, self.locks):
                d.mkdir(parents=True, exist_ok=True)
            for d in (self.objects, self.runs, self.locks):
                if not os.access(d, os.W_OK | os.X_OK):
                    read_only = bool(os.statvfs(d).f_flag & os.ST_RDONLY)
                    raise OSError(errno.EROFS if read_only else errno.EACCES,
                                  "Read-only file system" if read_only else "Permission denied", str(d))
            self._open_index()
        except (OSError, sqlite3.Error) as e:
            raise _unwritable(self.root, e) from None

    @property
    def index(self) -> diskcache.Cache:
        if self._index is None:
            try:
                self._open_index()
            except (OSError, sqlite3.Error) as e:
                raise StoreError(f"the index of the store at {self.root} cannot be opened ({e}); `artifacts ls`, "
                                 "`show` and `export` work without it, other commands need a writable store") from None
        return self._index

    def _open_index(self) -> None:
        # No eviction: an index entry is only dropped by `gc` or when its blobs are found bad. WAL on a
        # local disk; a rollback journal on a filesystem that machines share (see filesystems.py).
        journal = "delete" if is_network_filesystem(self.root) else "wal"
        self._index = diskcache.Cache(str(self.root / "index"), eviction_policy="none",
                                      size_limit=2**62, cull_limit=0, sqlite_journal_mode=journal)

    # ------------------------------------------------------------------ blobs
    def blob_path(self, digest: str) -> Path:
        hexd = _hex(_checked_digest(digest))
        return self.objects / hexd[:2] / hexd[2:]

    def put_blob(self, data: bytes) -> str:
        digest = sha256(data)
        path = self.blob_path(digest)
        if path.exists():
            return digest
        tmp = None
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-")
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)          # atomic: readers see the whole blob or none
        except BaseException as e:
            if tmp is not None:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(tmp)
            if isinstance(e, OSError):     # full disk, read-only or foreign-owned store: say which, keep nothing half
                raise _unwritable(self.root, e, len(data)) from None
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
            assert isinstance(tree, dict) and tree.get("kind") == TREE_KIND
        except (ValueError, AssertionError):
            raise StoreError(f"{digest[:19]} is a blob, not an artifact; show it with "
                             "`twinframe artifacts show` on the artifact that holds it") from None
        return Tree(digest, *_checked_tree(digest, tree))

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
        return not self.artifact_problem(digest)

    def artifact_problem(self, digest: str) -> str:
        """"" when the artifact's tree and parts are present and hash right, else "corrupt" (a blob hashes
        wrong; it is quarantined) or "missing" (a blob is gone, e.g. removed by gc)."""
        try:
            tree = self.get_tree(digest)
            for d in tree.parts.values():
                self.get_blob(d)
            return ""
        except StoreError:
            problem = "missing"
            for d in self._tree_blobs_quiet(digest):
                if self.has_blob(d):
                    try:
                        self.get_blob(d)
                    except StoreError:
                        self.quarantine(d)
                        problem = "corrupt"
            return problem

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
        tmp = None
        try:
            fd, tmp = tempfile.mkstemp(dir=self.runs, prefix=".tmp-")
            with os.fdopen(fd, "w") as f:
                json.dump(record, f, indent=1, sort_keys=True)
            os.replace(tmp, path)
        except OSError as e:
            if tmp is not None:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(tmp)
            raise _unwritable(self.root, e) from None
        self.records.add(record)
        return path

    def iter_runs(self) -> list[dict]:
        out = []
        for p in sorted(self.runs.glob("*.json")):
            with contextlib.suppress(ValueError, OSError):
                out.append(json.loads(p.read_text()))
        return sorted(out, key=lambda r: r.get("started", 0))

    def close(self) -> None:
        if self._index is not None:
            self._index.close()
        self.records.close()


def _hex(digest: str) -> str:
    return digest.split(":", 1)[-1]


def _checked_digest(digest) -> str:
    if not isinstance(digest, str) or not _DIGEST.fullmatch(digest):
        raise StoreError(f"the store names a blob {str(digest)[:80]!r}, expected sha256: and 64 hex digits; the "
                         "store was edited by hand or damaged, so check it with `twinframe artifacts gc --dry-run` "
                         "and re-run the stage that made it")
    return digest


def _checked_tree(digest: str, tree: dict) -> tuple[str, dict[str, str], dict]:
    """(type, parts, meta) of a tree blob, refusing names that could leave a folder when exported."""
    parts, meta, type_name = tree.get("parts"), tree.get("meta", {}), tree.get("type")
    bad = None
    if not isinstance(type_name, str) or not _META_NAME.fullmatch(type_name):
        bad = f"type {type_name!r}"
    elif not isinstance(parts, dict) or not isinstance(meta, dict):
        bad = "parts or meta that are not mappings"
    else:
        for name, d in parts.items():
            if not _PART_NAME.fullmatch(name) or ".." in name or not name.endswith(ALLOWED_SUFFIXES):
                bad = f"part name {name!r}"
                break
            _checked_digest(d)
        for k in ("stage", "output"):
            if bad is None and k in meta and not (isinstance(meta[k], str) and _META_NAME.fullmatch(meta[k])):
                bad = f"{k} name {meta[k]!r}"
    if bad:
        raise StoreError(f"artifact {digest[:19]} holds {bad[:120]}, expected a plain name (letters, digits, _ - "
                         f"and a suffix {', '.join(ALLOWED_SUFFIXES)} for parts); its tree was not written by "
                         "twinframe, so remove it with `twinframe artifacts gc` or re-run the stage that made it")
    return type_name, parts, meta


def _unwritable(root: Path, e: OSError | sqlite3.Error, n_bytes: int | None = None) -> StoreError:
    what = f"writing {n_bytes} bytes to the store" if n_bytes is not None else "opening the store"
    code = getattr(e, "errno", None)              # sqlite3 errors carry none
    if code == errno.ENOSPC or code == errno.EDQUOT:
        return StoreError(f"{what} at {root} failed: the disk is full (no space left on device); nothing was "
                          "half-written and the index is unchanged; free some space (`twinframe artifacts gc` "
                          "removes unused blobs) or point --store at another disk, then run again")
    if code in (errno.EACCES, errno.EPERM, errno.EROFS):
        return StoreError(f"{what} at {root} failed: the store is not writable ({e.strerror}: "
                          f"{e.filename or root}); runs need a writable store, so fix its permissions or give "
                          "another folder with --store or TWINFRAME_STORE")
    if isinstance(e, sqlite3.Error):
        return StoreError(f"{what} at {root} failed: its index database answered {e!s:.200}; if another "
                          "twinframe process is using the store, let it finish and run again; otherwise check the "
                          "disk, or give another folder with --store")
    return StoreError(f"{what} at {root} failed: {e.strerror or e}; check the folder and the disk, "
                      "or give another folder with --store")
