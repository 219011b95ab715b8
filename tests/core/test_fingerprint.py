"""Content fingerprints: stable for the same content, changed by an edit, "missing" for no file."""
from __future__ import annotations

import os

from twinframe.core.fingerprint import file_fingerprint, folder_fingerprint, source_fingerprint


def test_file_fingerprint_follows_content_and_size_and_reads_a_big_file_by_its_ends(tmp_path):
    a, b = tmp_path / "a.bin", tmp_path / "b.bin"
    a.write_bytes(b"weights" * 1000)
    b.write_bytes(b"weights" * 1000)
    assert file_fingerprint(a) == file_fingerprint(b) != file_fingerprint(tmp_path / "c.bin")
    assert len(file_fingerprint(a)) == 16
    b.write_bytes(b"weightz" * 1000)
    assert file_fingerprint(b) != file_fingerprint(a)
    assert file_fingerprint(None) == file_fingerprint(tmp_path / "none") == file_fingerprint(tmp_path) == "missing"
    big = bytearray(os.urandom(5 << 20))
    a.write_bytes(big)
    before = file_fingerprint(a)
    big[3 << 20] ^= 0xFF                  # the middle of a checkpoint is not read (size, first and last MiB are)
    a.write_bytes(big)
    assert file_fingerprint(a) == before
    big[-1] ^= 0xFF
    a.write_bytes(big)
    assert file_fingerprint(a) != before


def test_folder_fingerprint_follows_names_and_bytes_of_the_matching_files(tmp_path):
    (tmp_path / "b.yaml").write_text("tasks: []\n")
    (tmp_path / "a.yaml").write_text("synonyms: {}\n")
    first = folder_fingerprint(tmp_path)
    (tmp_path / "notes.txt").write_text("not part of it")
    assert folder_fingerprint(tmp_path) == first
    (tmp_path / "a.yaml").write_text("synonyms: {cup: [mug]}\n")
    assert folder_fingerprint(tmp_path) != first
    (tmp_path / "a.yaml").write_text("synonyms: {}\n")
    assert folder_fingerprint(tmp_path) == first
    (tmp_path / "a.yaml").rename(tmp_path / "c.yaml")
    assert folder_fingerprint(tmp_path) != first
    assert folder_fingerprint(tmp_path, "*.txt") != folder_fingerprint(tmp_path)


def test_source_fingerprint_follows_the_modules_source(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(tmp_path))
    (tmp_path / "fp_mod_a.py").write_text("X = 1\n")
    (tmp_path / "fp_mod_b.py").write_text("Y = 2\n")
    both = source_fingerprint(["fp_mod_a", "fp_mod_b"])
    assert source_fingerprint(("fp_mod_a", "fp_mod_b")) == both != source_fingerprint(["fp_mod_a"])
    assert source_fingerprint(["fp_mod_b", "fp_mod_a"]) != both
