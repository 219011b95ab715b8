"""Short content hashes (16 hex digits) of a file, a folder's files and modules' source, for cache keys."""
from __future__ import annotations

import hashlib
import importlib
import inspect
from pathlib import Path
from typing import Iterable, Optional

_HEAD_BYTES = 1 << 20        # a large file is hashed by its size, its first and its last MiB


def file_fingerprint(path: Optional[Path]) -> str:
    """Hash of a file's size and its first and last MiB (a multi-GB checkpoint is not read whole);
    "missing" when there is no such file."""
    if path is None or not Path(path).is_file():
        return "missing"
    p = Path(path)
    size = p.stat().st_size
    h = hashlib.sha256(str(size).encode())
    with p.open("rb") as f:
        h.update(f.read(_HEAD_BYTES))
        if size > 2 * _HEAD_BYTES:
            f.seek(-_HEAD_BYTES, 2)
            h.update(f.read(_HEAD_BYTES))
    return h.hexdigest()[:16]


def folder_fingerprint(folder: Path, pattern: str = "*.yaml") -> str:
    """Hash of the names and bytes of the files in `folder` matching `pattern`, in name order."""
    h = hashlib.sha256()
    for f in sorted(Path(folder).glob(pattern)):
        h.update(f.name.encode() + b"\0" + f.read_bytes())
    return h.hexdigest()[:16]


def source_fingerprint(modules: Iterable[str]) -> str:
    """Hash of the source of the modules named (dotted import names), in the order given."""
    h = hashlib.sha256()
    for name in modules:
        h.update(inspect.getsource(importlib.import_module(name)).encode())
    return h.hexdigest()[:16]
