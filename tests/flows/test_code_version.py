"""A stage's code version follows the modules its adapter really imports, however deep, and only those."""
from __future__ import annotations

import importlib
import sys
import textwrap
from pathlib import Path

import pytest

from tests.flows.toyflow import Num
from twinframe.flows import api
from twinframe.flows.engine import code_version
from twinframe.flows.engine.code_version import roots_of
from twinframe.flows.engine.runner import FlowDef, Run
from twinframe.flows.engine.stage import Stage
from twinframe.flows.engine.store import ArtifactStore
from twinframe.flows.pipelines.catalog import FLOWS
from twinframe.flows.pipelines.config import build_run_model
from twinframe.flows.pipelines.slots import FEATURE_SLOTS


@pytest.fixture
def tmp_package(tmp_path, monkeypatch):
    """make(name, {relative path: source}) writes a package under tmp_path and puts it on sys.path; the
    package's modules and everything code_version read are forgotten afterwards."""
    made: list[str] = []
    monkeypatch.setattr(sys, "dont_write_bytecode", True)      # an edit within the same second is still seen
    monkeypatch.syspath_prepend(str(tmp_path))
    code_version.cache_clear()

    def make(name: str, files: dict[str, str]) -> Path:
        made.append(name)
        for rel, text in {"__init__.py": "", **files}.items():
            path = tmp_path / name / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(textwrap.dedent(text))
        importlib.invalidate_caches()
        return tmp_path / name

    yield make
    for mod in [m for m in sys.modules if m.split(".")[0] in made]:
        del sys.modules[mod]
    code_version.cache_clear()


def edit(path: Path, text: str) -> None:
    path.write_text(textwrap.dedent(text))
    code_version.cache_clear()


# ---------------------------------------------------------------- the real feature flow

def _score():
    stage = FLOWS["feature"].stage("score")
    backend_cls = next(iter(FEATURE_SLOTS["score"].values()))
    return stage, backend_cls


def test_score_closure_reaches_raycast_through_its_backend():
    """score -> geometric_quality -> depth_lift -> raycast: three imports deep, only through the backend
    (the hand-kept list once missed this path, when the raycasting helper still lived in procedural)."""
    stage, backend_cls = _score()
    roots = roots_of(stage.run, stage.config, backend_cls, *stage.outputs.values())
    reached = code_version.closure(tuple(sorted(roots)))
    for module in ("twinframe.tasks.score", backend_cls.__module__,
                   "twinframe.tasks.models.offline.geometric_quality",
                   "twinframe.tasks.models.offline.depth_lift",
                   "twinframe.tasks.raycast"):
        assert module in reached, f"{module} is not in the score stage's code closure {reached}"
    assert all(m.startswith("twinframe.") for m in reached)


def test_the_runner_keys_score_on_the_code_of_its_chosen_backend(tmp_path):
    stage, backend_cls = _score()
    loaded = api.load(None, data={"flow": "feature", "task": "please put a nail in the wall"})
    run = Run(loaded.flow, loaded.cfg, ArtifactStore(tmp_path / "store"), config_id="score.yaml")
    run.digests.update({name: "sha256:" + "0" * 64 for name in stage.inputs})   # key parts need no real inputs
    parts = run.key_parts(stage)
    assert parts.code == stage.code_version(backend_cls)
    assert parts.code.startswith(f"{stage.version}+")


def test_editing_the_adapter_of_a_project_stage_changes_its_version(tmp_path):
    """An edit to `_run_score` itself: feature.py with one comparison flipped, written to a file of its own and
    run as the same module (so both the source and the bytecode of the adapter differ from the real one)."""
    import inspect

    from twinframe.flows.pipelines import feature

    stage, backend_cls = _score()
    text = Path(feature.__file__).read_text()
    if text.count("chosen=(i == scores.chosen)") != 1:
        pytest.skip("the line this test edits is no longer in feature.py; pick another")
    copy = tmp_path / "feature.py"
    copy.write_text(text.replace("chosen=(i == scores.chosen)", "chosen=(i != scores.chosen)"))
    namespace = {"__name__": feature.__name__, "__file__": str(copy)}
    exec(compile(copy.read_text(), str(copy), "exec"), namespace)
    edited = namespace["SCORE"]
    assert edited.run.__module__ == stage.run.__module__ and "i != scores.chosen" in inspect.getsource(edited.run)
    assert edited.code_version(backend_cls) != stage.code_version(backend_cls)


# ---------------------------------------------------------------- behaviour on a package of our own

PKGX = {
    "stage.py": """
        import pkgx.mid

        def run(inputs, cfg, backend, run_cfg):
            return {"value": pkgx.mid.f()}
        """,
    "mid.py": """
        def f():
            from pkgx.deep import VALUE     # only inside the function: still followed
            return VALUE
        """,
    "deep.py": "VALUE = 1\n",
    "other.py": "UNUSED = 1\n",       # nothing imports it
}


def test_editing_a_module_deep_in_the_imports_changes_the_version(tmp_package):
    root = tmp_package("pkgx", PKGX)
    from pkgx.stage import run

    stage = Stage("s", run, outputs={})
    before = stage.code_version()
    reached = code_version.closure(tuple(sorted(roots_of(run))))
    assert {"pkgx", "pkgx.stage", "pkgx.mid", "pkgx.deep"} <= set(reached)
    assert "pkgx.other" not in reached
    assert "pkgx.deep" not in sys.modules           # found by reading the source: a plain module is never imported
    assert stage.code_version() == before            # stable while nothing changes

    edit(root / "other.py", "UNUSED = 2  # edited, but nothing the stage runs imports it\n")
    assert stage.code_version() == before

    edit(root / "deep.py", "VALUE = 2  # edited\n")
    after = stage.code_version()
    assert after != before and after.split("+")[0] == before.split("+")[0] == stage.version


# ---------------------------------------------------------------- end to end through the runner

CVFLOW = {
    "stage_a.py": """
        from cvflow import helper
        from tests.flows.toyflow import Num

        def run(inputs, cfg, backend, run_cfg):
            return {"num": Num(value=helper.value())}
        """,
    "helper.py": """
        import cvflow.mid

        def value():
            return cvflow.mid.value()
        """,
    "mid.py": """
        def value():
            import cvflow.deep
            return cvflow.deep.VALUE
        """,
    "deep.py": "VALUE = 1\n",
    "stage_b.py": """
        from tests.flows.toyflow import Num

        def run(inputs, cfg, backend, run_cfg):
            return {"num": Num(value=7)}
        """,
}


def test_a_stage_reruns_for_changed_code_deep_in_its_imports_and_only_it(tmp_package, tmp_path):
    root = tmp_package("cvflow", CVFLOW)
    import cvflow.stage_a
    import cvflow.stage_b

    flow = FlowDef(name="cvtoy",
                   stages=(Stage("a", cvflow.stage_a.run, {"num": Num}), Stage("b", cvflow.stage_b.run, {"num": Num})),
                   slots={}, ingest=lambda cfg, store: {}, summarize=lambda cfg, get: {})
    cfg = build_run_model("cvtoy", flow.stages, {}, {}).model_validate({"flow": "cvtoy", "task": "count"})
    store = ArtifactStore(tmp_path / "store")

    def run_all():
        run = Run(flow, cfg, store, config_id="cvtoy.yaml")
        run.ingest()
        for s in run.selected():
            run.execute_stage(s)
        run.record("ok")
        return {r.name: (r.status, r.reason) for r in run.reports}, run

    first, _ = run_all()
    assert {k: v[0] for k, v in first.items()} == {"a": "ran", "b": "ran"}
    assert {k: v[0] for k, v in run_all()[0].items()} == {"a": "cached", "b": "cached"}

    edit(root / "deep.py", "VALUE = 41  # edited three imports down from stage a\n")
    sys.modules.pop("cvflow.deep", None)             # what a new process would load
    statuses, run = run_all()
    assert statuses["a"] == ("ran", "changed code")
    assert statuses["b"][0] == "cached"
    assert run.get("a.num").value == 41
    assert {k: v[0] for k, v in run_all()[0].items()} == {"a": "cached", "b": "cached"}


def test_what_a_source_imports_is_kept_by_its_hash_and_a_bad_cache_file_is_ignored(tmp_path, monkeypatch):
    from twinframe.flows.engine import code_version as cv

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    cv.cache_clear()
    a, b = b"import os\nfrom json import dumps\n", b"import os\nimport twinframe.core.errors\n"
    assert cv._import_statements(a) == [("import", None, ["os"]), ("from", "json", ["dumps"])]
    cv.save_import_cache()
    cv.cache_clear()                                     # a new process: the answer comes from the file
    assert cv._import_statements(a) == [["import", None, ["os"]], ["from", "json", ["dumps"]]]
    assert cv._import_statements(b) == [("import", None, ["os"]), ("import", None, ["twinframe.core.errors"])]
    (tmp_path / "twinframe" / "imports-v1.json").write_text("{not json")
    cv.cache_clear()
    assert cv._import_statements(b)[1] == ("import", None, ["twinframe.core.errors"])
    cv.save_import_cache()                               # and the bad file is replaced by a good one
    cv.cache_clear()
    assert cv._import_statements(b)[1] == ["import", None, ["twinframe.core.errors"]]
    cv.cache_clear()
