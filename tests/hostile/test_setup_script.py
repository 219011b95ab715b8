"""scripts/setup.sh while another apt-get holds the package lock: it asks apt to wait for the lock."""
from __future__ import annotations

import hashlib
import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def _fake(bin_dir: Path, name: str, body: str) -> None:
    p = bin_dir / name
    p.write_text("#!/bin/sh\n" + body + "\n")
    p.chmod(0o755)


@pytest.mark.parametrize("as_root", [True, False])
def test_setup_waits_for_the_apt_lock(tmp_path, as_root):
    bin_dir, log = tmp_path / "bin", tmp_path / "apt.log"
    bin_dir.mkdir()
    _fake(bin_dir, "ldconfig", "exit 0")                                 # libusb is missing
    _fake(bin_dir, "apt-get", f'echo "$@" >> {log}')
    _fake(bin_dir, "id", f"echo {0 if as_root else 1000}")
    _fake(bin_dir, "sudo", 'exec "$@"')
    venv = tmp_path / "venv"                                             # already installed: no pip run
    (venv / "bin").mkdir(parents=True)
    _fake(venv / "bin", "python", "exit 0")
    want = hashlib.sha256((REPO / "pyproject.toml").read_bytes()).hexdigest()[:16]
    (venv / ".twinframe-installed").write_text(want + "\n")
    env = dict(os.environ, PATH=f"{bin_dir}:{os.environ['PATH']}", VENV=str(venv), APT_LOCK_TIMEOUT_S="321")
    r = subprocess.run(["bash", str(REPO / "scripts" / "setup.sh")], env=env, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    calls = log.read_text().splitlines()
    assert len(calls) == 2 and calls[0].endswith("update -qq") and calls[1].endswith("install -y -qq libusb-1.0-0")
    assert all(c.startswith("-o DPkg::Lock::Timeout=321 ") for c in calls), calls
    assert "waits up to 321 s for the apt lock" in r.stderr
