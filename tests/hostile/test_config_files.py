"""Hostile config files: an alias bomb, a binary file, self-referring aliases, deep nesting, a huge file."""
from __future__ import annotations

import time
import tracemalloc

import pytest

from twinframe.core.errors import ConfigError
from twinframe.flows.pipelines import config

HEAD = 'flow: feature\ntask: "please put a nail in the wall"\n'


def alias_bomb(levels: int = 9, width: int = 10) -> str:
    """About width**levels nodes once expanded (1e9 for the defaults), a few hundred bytes on disk."""
    lines = [HEAD.rstrip("\n"), "a0: &a0 [" + ", ".join(['"lol"'] * width) + "]"]
    for i in range(1, levels + 1):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * width) + "]")
    return "\n".join(lines) + "\n"


def merge_bomb(levels: int = 9, width: int = 10) -> str:
    """The same growth through merge keys (`<<: [*m, *m, ...]`), which PyYAML flattens while constructing."""
    lines = [HEAD.rstrip("\n"), "m0: &m0 {k: 1}"]
    for i in range(1, levels + 1):
        lines.append(f"m{i}: &m{i} {{<<: [" + ", ".join([f"*m{i - 1}"] * width) + "]}")
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("make", [alias_bomb, merge_bomb])
def test_an_alias_bomb_is_refused_quickly_and_small(tmp_path, make):
    p = tmp_path / "bomb.yaml"
    p.write_text(make())
    tracemalloc.start()
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match="expands to more than 100000 values") as err:
        config.read_yaml(p)
    elapsed = time.perf_counter() - t0
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert err.value.exit_code == 2
    assert "remove the repeated aliases" in str(err.value)
    assert peak < 100 * 2**20 and elapsed < 1.0, (peak, elapsed)


def test_a_bomb_in_a_set_value_is_refused_too():
    value = "[" + ", ".join(["&a [" + ",".join(["1"] * 10) + "]"] + ["*a"] * 9) + "]"
    assert config.apply_overrides({}, [f"x={value}"])["x"][1] == [1] * 10      # small aliases are fine
    bomb = alias_bomb(7).replace(HEAD, "").replace("\n", ", ").rstrip(", ")
    with pytest.raises(ConfigError, match="expands to more than"):
        config.apply_overrides({}, ["x={" + bomb + "}"])


def test_ordinary_aliases_still_load_and_set_changes_one_place(tmp_path):
    p = tmp_path / "run.yaml"
    p.write_text(HEAD + "base: &b {voxel_size_m: 0.003}\nstages:\n  register: *b\n")
    data = config.read_yaml(p)
    assert data["stages"]["register"] == {"voxel_size_m": 0.003}
    out = config.apply_overrides(data, ["stages.register.voxel_size_m=0.004"])
    assert out["stages"]["register"]["voxel_size_m"] == 0.004 and out["base"]["voxel_size_m"] == 0.003


def test_a_binary_file_is_not_a_text_yaml_file(tmp_path):
    p = tmp_path / "capture.yaml"
    p.write_bytes(bytes(range(256)) * 8)
    with pytest.raises(ConfigError, match="not a text YAML file") as err:
        config.read_yaml(p)
    assert "byte 0x80 at offset 128" in str(err.value) and err.value.exit_code == 2


def test_nul_bytes_in_utf8_are_not_text_either(tmp_path):
    p = tmp_path / "run.yaml"
    p.write_bytes(HEAD.encode() + b"\x00\x00")
    with pytest.raises(ConfigError, match="not a text YAML file"):
        config.read_yaml(p)


def test_a_utf8_bom_is_accepted(tmp_path):
    p = tmp_path / "run.yaml"
    p.write_bytes(b"\xef\xbb\xbf" + HEAD.encode())
    assert config.read_yaml(p)["flow"] == "feature"


def test_a_self_referring_alias_is_refused(tmp_path):
    p = tmp_path / "run.yaml"
    p.write_text(HEAD + "loop: &l [1, *l]\n")
    with pytest.raises(ConfigError, match="refers to a node that contains it"):
        config.read_yaml(p)


@pytest.mark.parametrize("depth", [100, 50_000])
def test_deep_nesting_is_refused(tmp_path, depth):
    p = tmp_path / "run.yaml"
    p.write_text(HEAD + "deep: " + "[" * depth + "]" * depth + "\n")
    with pytest.raises(ConfigError, match="nests deeper than 64 levels"):
        config.read_yaml(p)


def test_a_huge_file_is_refused_before_it_is_read(tmp_path):
    p = tmp_path / "run.yaml"
    with open(p, "wb") as f:
        f.write(HEAD.encode())
        f.truncate(config.MAX_CONFIG_BYTES + 1)
    with pytest.raises(ConfigError, match="larger than the 4 MiB"):
        config.read_yaml(p)


def test_a_folder_given_as_config(tmp_path):
    with pytest.raises(ConfigError, match="is a folder"):
        config.read_yaml(tmp_path)


def test_the_cli_exits_2_with_one_paragraph(cli, tmp_path):
    p = tmp_path / "bomb.yaml"
    p.write_text(alias_bomb())
    r = cli("run", p, timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "expands to more than 100000 values" in r.stderr
    b = tmp_path / "binary.yaml"
    b.write_bytes(bytes(range(256)))
    r = cli("run", b, timeout=60)
    assert r.returncode == 2 and "not a text YAML file" in r.stderr and "Traceback" not in r.stderr
