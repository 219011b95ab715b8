"""A stage's code version, computed from the code it really runs, so no hand-kept list can fall behind.

The roots are the project modules a stage's adapter names (its globals, its function-local imports, the
modules of its config and output types) and the module of the backend chosen for its slot. From there
every project import is followed, statically (the source is parsed, never imported, so a cached run
stays light), and the hash covers the source of each module reached.
"""
from __future__ import annotations

import ast
import hashlib
import importlib.util
import inspect
import json
import os
import tempfile
import types
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable, Iterable

PROJECT = "twinframe"


def code_version(declared: str, roots: Iterable[str], adapter: Callable | None = None) -> str:
    """`declared` (a stage's own version string) + the hash of the closure of `roots` and of the adapter's own
    source (the function a pipeline module defines: its module as a whole would root every stage at once)."""
    h = source_hash(tuple(sorted(set(roots))))
    if adapter is not None:
        h = hashlib.sha256(h.encode() + _function_source(adapter)).hexdigest()[:12]
    return f"{declared}+{h}"


def roots_of(fn: Callable, *objects: Any) -> set[str]:
    """The project modules that function `fn` (with the functions and lambdas nested in it) names, and the
    modules that define `objects` (classes, functions)."""
    tops = {PROJECT, fn.__module__.split(".")[0]}
    roots = {fn.__module__} if fn.__module__.split(".")[0] != PROJECT else set()
    for name in _code_names(fn.__code__):
        value = fn.__globals__.get(name)
        module = value.__name__ if isinstance(value, types.ModuleType) else getattr(value, "__module__", None)
        for candidate in (module, name):   # a global's module; the dotted name of an import inside the function
            if isinstance(candidate, str) and candidate.split(".")[0] in tops and _origin(candidate):
                roots.add(candidate)
    roots |= {o.__module__ for o in objects if getattr(o, "__module__", None)}
    return {r for r in roots if r.split(".")[0] in tops}


@lru_cache(maxsize=None)
def source_hash(roots: tuple[str, ...]) -> str:
    h = hashlib.sha256()
    for name in closure(roots):
        h.update(name.encode() + b"\0" + _source(name) + b"\0")
    return h.hexdigest()[:12]


@lru_cache(maxsize=None)
def closure(roots: tuple[str, ...]) -> tuple[str, ...]:
    """Every module reachable from `roots` through imports within the roots' top-level packages, sorted."""
    tops = {r.split(".")[0] for r in roots} | {PROJECT}
    seen: set[str] = set()
    todo = [r for r in roots if _origin(r)]
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        todo += [m for m in _imports(name, frozenset(tops)) if m not in seen]
    save_import_cache()
    return tuple(sorted(seen))


def cache_clear() -> None:
    """Forget what was read (after a source file changed in the same process, as tests do)."""
    for f in (source_hash, closure, _imports, _spec, _source, _import_cache):
        f.cache_clear()


# ---------------------------------------------------------------- private

@lru_cache(maxsize=None)      # like the module hashes: read once per process (getsource tokenizes the whole file)
def _function_source(fn: Callable) -> bytes:
    try:
        return inspect.getsource(fn).encode()
    except (OSError, TypeError):     # no source (a builtin, a lambda made in exec): its bytecode stands in
        return getattr(fn, "__code__", None).co_code if hasattr(fn, "__code__") else repr(fn).encode()


def _code_names(code: types.CodeType) -> Iterable[str]:
    yield from code.co_names
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            yield from _code_names(const)


def _origin(name: str) -> str | None:
    """The source file of module `name`, or None when there is none."""
    spec = _spec(name)
    return spec.origin if spec is not None and spec.origin not in (None, "built-in", "frozen") else None


def _is_package(name: str) -> bool:
    spec = _spec(name)
    return spec is not None and spec.submodule_search_locations is not None


@lru_cache(maxsize=None)
def _spec(name: str):
    """find_spec, but only packages are ever imported to answer: a name under a plain module (`pkg.mod.Class`)
    is refused before find_spec would import `pkg.mod`."""
    parent = name.rpartition(".")[0]
    if parent and not _is_package(parent):
        return None
    try:
        return importlib.util.find_spec(name)
    except (ImportError, ValueError, AttributeError):
        return None


@lru_cache(maxsize=None)
def _source(name: str) -> bytes:
    with open(_origin(name), "rb") as f:
        return f.read()


@lru_cache(maxsize=None)
def _imports(name: str, tops: frozenset[str]) -> tuple[str, ...]:
    """The modules under `tops` that `name` imports anywhere in its source (also inside functions), and its
    parent packages. Modules of other packages are never looked up: finding one would import its parents."""
    ours = lambda m: m.split(".")[0] in tops and _origin(m) is not None   # noqa: E731
    found = {".".join(name.split(".")[:k]) for k in range(1, name.count(".") + 1)}
    for kind, module, names in _import_statements(_source(name)):
        if kind == "import":
            found |= set(names)
        else:
            found.add(module)
            found |= {f"{module}.{a}" for a in names if ours(f"{module}.{a}")}
    return tuple(sorted(m for m in found if ours(m)))


def _import_statements(source: bytes) -> list:
    """[("import", None, [names]) | ("from", module, [names])] of a source, absolute imports only.

    Parsing is most of a code version's cost (0.4 s for a stage's closure), so what a source imports is
    kept in the user's cache, by the source's hash: an edited file is a new entry, never a stale one.
    """
    digest = hashlib.sha256(source).hexdigest()
    cache = _import_cache()
    if digest in cache:
        return cache[digest]
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.append(("import", None, [a.name for a in node.names]))
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append(("from", node.module, [a.name for a in node.names]))
    cache[digest] = found
    _import_cache_dirty.append(digest)
    return found


_import_cache_dirty: list[str] = []


@lru_cache(maxsize=1)
def _import_cache() -> dict:
    try:
        data = json.loads(_import_cache_path().read_text())
        return data if isinstance(data, dict) else {}
    except (OSError, ValueError):
        return {}


def _import_cache_path() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "twinframe" / "imports-v1.json"


def save_import_cache() -> None:
    """Write what this process parsed to the user's cache (temp file and rename; a lost race loses nothing)."""
    if not _import_cache_dirty:
        return
    path = _import_cache_path()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        on_disk = {}
        try:
            on_disk = json.loads(path.read_text())
        except (OSError, ValueError):
            pass
        merged = {**(on_disk if isinstance(on_disk, dict) else {}), **_import_cache()}
        if len(merged) > 20_000:                       # old sources pile up over many edits: start over
            merged = {k: _import_cache()[k] for k in _import_cache_dirty if k in _import_cache()}
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".imports-")
        with os.fdopen(fd, "w") as f:
            json.dump(merged, f)
        os.replace(tmp, path)
        _import_cache_dirty.clear()
    except OSError:                                    # a read-only home: parse again next time
        pass
