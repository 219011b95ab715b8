"""The wheel: one `twinframe` namespace, its data inside it, and a console script that works from anywhere.

The wheel is built from a snapshot of the repository (so the build leaves no `build/` in the work tree)
and installed into a fresh virtual environment that does not see the editable install: its
dependencies come from the project venv's site-packages through a `.pth` path line, and Python does
not process the `.pth` files of a directory added that way, so the `__editable__` finder stays off.
"""
from __future__ import annotations

import importlib.metadata
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path
from types import SimpleNamespace

import pytest

tomllib = pytest.importorskip("tomllib" if sys.version_info >= (3, 11) else "tomli")

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[1]
PACKAGES = {"core", "flows", "tasks", "hardware", "configs"}       # the folders that install as twinframe.*
NOT_SOURCE = {".venv", ".git", "build", "dist", "artifacts", "out"}     # at the repository's top


def _snapshot_ignore(folder: str, names: list[str]) -> set[str]:
    top = Path(folder).resolve() == REPO.resolve()
    return {n for n in names
            if n == "__pycache__" or (top and (n in NOT_SOURCE or n.endswith((".egg-info", "_cache"))))}


def _unmet_build_requirements() -> list[str]:
    """`[build-system].requires` that this interpreter lacks (a --no-build-isolation build needs them all)."""
    from packaging.requirements import Requirement

    requires = tomllib.loads((REPO / "pyproject.toml").read_text())["build-system"]["requires"]
    unmet = []
    for req in map(Requirement, requires):
        try:
            have = importlib.metadata.version(req.name)
        except importlib.metadata.PackageNotFoundError:
            unmet.append(f"{req} (not installed)")
            continue
        if not req.specifier.contains(have, prereleases=True):
            unmet.append(f"{req} (installed: {have})")
    return unmet


def _run(cmd, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=kw.pop("timeout", 180), **kw)


def _isolated_env(fresh: Path) -> dict:
    """The environment for the fresh venv's processes: nothing that would point them back at the project."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    project_bin = str(Path(sys.executable).parent)
    env["PATH"] = os.pathsep.join([str(fresh / "bin"), *(p for p in env.get("PATH", "").split(os.pathsep)
                                                          if p and p != project_bin)])
    env["VIRTUAL_ENV"] = str(fresh)
    return env


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """The wheel built from a snapshot of the repository, installed with --no-deps into a fresh venv."""
    unmet = _unmet_build_requirements()
    if unmet:
        pytest.fail("the project venv cannot build the wheel without build isolation; it lacks "
                    f"{', '.join(unmet)}: add them to the `test` extra in pyproject.toml and reinstall "
                    "(pip install -e '.[test]')")
    root = tmp_path_factory.mktemp("packaging")
    src, dist, fresh = root / "src", root / "dist", root / "fresh"
    shutil.copytree(REPO, src, ignore=_snapshot_ignore)

    built = _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index",
                  "-w", dist, src])
    assert built.returncode == 0, f"pip wheel failed:\n{built.stdout}\n{built.stderr}"
    wheels = sorted(dist.glob("twinframe-*.whl"))
    assert len(wheels) == 1, f"expected one twinframe wheel in {dist}, got {os.listdir(dist)}"

    made = _run([sys.executable, "-m", "venv", "--without-pip", fresh])
    assert made.returncode == 0, made.stderr
    python = fresh / "bin" / "python"
    env = _isolated_env(fresh)
    site = Path(_run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                     env=env).stdout.strip())
    before = set(os.listdir(site))

    pip = _run([sys.executable, "-m", "pip", "--python", python, "install", "--no-deps", "--no-index",
                wheels[0]], env=env)
    assert pip.returncode == 0, f"installing the wheel failed:\n{pip.stdout}\n{pip.stderr}"
    added = set(os.listdir(site)) - before

    # The dependencies, without downloading: the project venv's site-packages as a plain path line.
    deps = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    (site / "zz_twinframe_test_deps.pth").write_text("".join(f"{p}\n" for p in sorted(deps)))

    version = tomllib.loads((src / "pyproject.toml").read_text())["project"]["version"]
    return SimpleNamespace(src=src, wheel=wheels[0], fresh=fresh, python=python, site=site, added=added,
                           env=env, version=version, script=fresh / "bin" / "twinframe", root=root)


def test_the_fresh_venv_runs_the_wheel_not_the_editable_install(installed, tmp_path):
    probe = ("import importlib.util, json, sys, twinframe, twinframe.flows, pydantic\n"
             "print(json.dumps({'flows': twinframe.flows.__file__, 'ns': list(twinframe.__path__),\n"
             "  'editable': [m for m in sys.modules if 'editable' in m],\n"
             "  'finders': [type(f).__name__ for f in sys.meta_path if 'ditable' in type(f).__name__],\n"
             "  'bare': {n: importlib.util.find_spec(n) is not None for n in %r},\n"
             "  'dep': pydantic.__file__, 'path': sys.path}))" % sorted(PACKAGES))
    r = _run([installed.python, "-c", probe], cwd=tmp_path, env=installed.env)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    site = installed.site.resolve()
    assert Path(out["flows"]).resolve().is_relative_to(site), out["flows"]
    assert [Path(p).resolve() for p in out["ns"]] == [site / "twinframe"]
    assert out["editable"] == [] and out["finders"] == []
    assert not any(out["bare"].values()), f"top-level modules that should not exist: {out['bare']}"
    project_venv = Path(sys.prefix).resolve()
    into_repo = [p for p in out["path"] if p and Path(p).resolve().is_relative_to(REPO.resolve())
                 and not Path(p).resolve().is_relative_to(project_venv)]
    assert not into_repo, f"the fresh venv's sys.path reaches into the repository: {into_repo}"
    # ... while the dependencies do come from the project venv, through the .pth path line.
    assert Path(out["dep"]).resolve().is_relative_to(Path(sysconfig.get_paths()["purelib"]).resolve())


def test_the_wheel_installs_one_twinframe_namespace(installed):
    dist_info = f"twinframe-{installed.version}.dist-info"
    assert installed.added == {"twinframe", dist_info}, \
        f"the wheel put more than twinframe/ and its dist-info at the top of site-packages: {installed.added}"
    assert not installed.added & PACKAGES
    with zipfile.ZipFile(installed.wheel) as z:
        assert {n.split("/")[0] for n in z.namelist()} == {"twinframe", dist_info}
    namespace = installed.site / "twinframe"
    assert {p.name for p in namespace.iterdir() if p.name != "__pycache__"} == PACKAGES
    # Every package of the source tree is in the wheel with all its modules (the packages list is kept by hand).
    missing = []
    for top in sorted(PACKAGES):
        for init in (installed.src / top).rglob("__init__.py"):
            rel = init.parent.relative_to(installed.src)
            missing += [f"{rel}/{py.name}" for py in init.parent.glob("*.py")
                        if not (namespace / rel / py.name).is_file()]
    assert not missing, f"modules of the source tree missing from the wheel: {missing}"
    scripts = (installed.site / dist_info / "entry_points.txt").read_text()
    assert "twinframe = twinframe.flows.cli.main:main" in scripts


def test_the_knowledge_base_and_arm_models_ship_inside_the_package(installed, tmp_path):
    data = installed.site / "twinframe" / "configs"
    knowledge = sorted(p.name for p in (installed.src / "configs" / "knowledge").glob("*.yaml"))
    assert knowledge and sorted(p.name for p in (data / "knowledge").glob("*.yaml")) == knowledge
    for rel in [f"knowledge/{k}" for k in knowledge] + ["arms/dofbot.yaml"]:
        assert (data / rel).read_bytes() == (installed.src / "configs" / rel).read_bytes(), rel
    probe = ("from twinframe.core.resources import data_path\n"
             "print(data_path('arms', 'dofbot.yaml')); print(data_path('knowledge'))")
    r = _run([installed.python, "-c", probe], cwd=tmp_path, env=installed.env)
    assert r.returncode == 0, r.stderr
    arm, kb = map(Path, r.stdout.split())
    assert arm.resolve() == (data / "arms" / "dofbot.yaml").resolve() and arm.is_file()
    assert kb.resolve() == (data / "knowledge").resolve()


def test_the_console_script_runs_the_demo_from_another_folder(installed, request, tmp_path):
    import numpy as np

    prefect_api = request.getfixturevalue("prefect_api")    # the CLI tests' server, started only once the wheel works

    work, store = tmp_path / "work", tmp_path / "store"
    (work / "data").mkdir(parents=True)
    shutil.copy(installed.src / "configs" / "hammer_nail.yaml", work / "hammer_nail.yaml")
    shutil.copy(installed.src / "configs" / "data" / "hammer_nail_capture.ply", work / "data")
    truth = json.loads((installed.src / "configs" / "data" / "hammer_nail_truth.json").read_text())["truth_frame"]

    env = dict(installed.env, TWINFRAME_STORE=str(store), PREFECT_API_URL=prefect_api)
    r = _run([installed.script, "run", "hammer_nail.yaml", "--json"], cwd=work, env=env, timeout=240)
    assert r.returncode == 0, f"stdout:\n{r.stdout}\nstderr:\n{r.stderr}"
    out = json.loads(r.stdout)
    assert "error" not in out, out["error"]
    assert all(s["status"] in ("ran", "cached") for s in out["stages"]), out["stages"]
    assert out["frame"]["feature_type"] == "plane" == truth["feature_type"]
    miss = np.linalg.norm(np.subtract(out["frame"]["origin"], truth["origin"]))
    assert miss <= 0.005, f"the frame's origin is {miss * 1000:.1f} mm from the truth"
    assert Path(out["store"]).resolve() == store.resolve() and store.is_dir()
    assert not (work / "artifacts").exists()            # the temporary store was used, not ./artifacts
