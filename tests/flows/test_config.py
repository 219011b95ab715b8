"""Config: validation with YAML paths, did-you-mean, overrides, path resolution, every problem at once."""
from __future__ import annotations

from pathlib import Path

import pytest

from twinframe.core.errors import ConfigError
from twinframe.flows import api


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "run.yaml"
    p.write_text(text)
    return p


def test_minimal_config_gets_working_defaults(tmp_path):
    loaded = api.load(write(tmp_path, "flow: feature\ntask: please put a nail in the wall\n"))
    assert loaded.cfg.backends.interpret.kind == "knowledge"
    assert loaded.cfg.prefect.mode == "server"


def test_unknown_field_gets_did_you_mean_with_its_yaml_path(tmp_path):
    with pytest.raises(ConfigError) as e:
        api.load(write(tmp_path, "flow: feature\ntask: x\nprefcet: {mode: server}\n"))
    assert "prefcet: unknown field; did you mean 'prefect'?" in str(e.value)


def test_every_problem_is_reported_at_once(tmp_path):
    with pytest.raises(ConfigError) as e:
        api.load(write(tmp_path, "flow: feature\ntask: x\nprefect: {mode: serve, port: 1}\nstroe: {}\n"))
    msg = str(e.value)
    assert "3 problems" in msg
    assert "prefect.mode" in msg and "did you mean 'server'" in msg
    assert "prefect.port" in msg and "stroe" in msg


def test_unknown_backend_names_the_known_ones(tmp_path):
    with pytest.raises(ConfigError, match="backends.interpret"):
        api.load(write(tmp_path, "flow: feature\ntask: x\nbackends: {interpret: knowlege}\n"))


def test_unknown_flow_says_which_exist(tmp_path):
    with pytest.raises(ConfigError, match="'featur' is not a flow.*did you mean 'feature'"):
        api.load(write(tmp_path, "flow: featur\ntask: x\n"))


def test_bad_yaml_names_the_line(tmp_path):
    with pytest.raises(ConfigError, match="not valid YAML at line 3"):
        api.load(write(tmp_path, "flow: feature\ntask: x\n  bad: indent\n"))


def test_missing_config_file(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        api.load(tmp_path / "nope.yaml")


def test_set_overrides_any_field_with_yaml_values(tmp_path):
    loaded = api.load(write(tmp_path, "flow: feature\ntask: x\n"), ["prefect.port=4300", "task=hammer it"])
    assert loaded.cfg.prefect.port == 4300 and loaded.cfg.task == "hammer it"


def test_bad_set_syntax(tmp_path):
    with pytest.raises(ConfigError, match="expected key.path=value"):
        api.load(write(tmp_path, "flow: feature\ntask: x\n"), ["prefect.port"])


def test_relative_paths_resolve_against_the_config_folder(tmp_path):
    sub = tmp_path / "cfgs"
    sub.mkdir()
    p = sub / "run.yaml"
    p.write_text("flow: feature\ntask: x\nstore: {root: ../mystore}\n")
    loaded = api.load(p)
    assert loaded.cfg.store.root == (tmp_path / "mystore").resolve()
