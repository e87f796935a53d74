"""Atomic writes: complete files only, existing data never damaged."""

from __future__ import annotations

import os
import stat

import pytest

from hgm.errors import InputError
from hgm.fileio import atomic_path, check_writable, read_json, write_json_atomic


def test_failed_write_leaves_existing_file_untouched(tmp_path):
    """An exception inside atomic_path keeps the old file and leaves no temporary behind."""
    target = tmp_path / "out.json"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("partial")
        raise RuntimeError("interrupted")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.json"]


def test_written_file_has_the_usual_mode(tmp_path):
    """Files come out with the umask's mode (not mkstemp's 0600)."""
    write_json_atomic(tmp_path / "a.json", {"x": 1})
    mask = os.umask(0)
    os.umask(mask)
    mode = stat.S_IMODE((tmp_path / "a.json").stat().st_mode)
    assert mode == 0o666 & ~mask
    assert read_json(tmp_path / "a.json") == {"x": 1}


def test_check_writable_refuses_existing_without_force(tmp_path):
    """An existing output needs force; a missing directory is reported."""
    (tmp_path / "a").write_text("x")
    with pytest.raises(InputError, match="--force"):
        check_writable(tmp_path / "a", force=False)
    assert check_writable(tmp_path / "a", force=True) == tmp_path / "a"
    with pytest.raises(InputError, match="does not exist"):
        check_writable(tmp_path / "nodir" / "a", force=False)
    (tmp_path / "d").mkdir()
    with pytest.raises(InputError, match="is a directory"):
        check_writable(tmp_path / "d", force=True)


def test_check_output_dir(tmp_path):
    """An output directory: a file in the way, a missing parent, and existing outputs need force."""
    from hgm.fileio import check_output_dir

    (tmp_path / "f").write_text("x")
    with pytest.raises(InputError, match="not a directory"):
        check_output_dir(tmp_path / "f", ["a"], force=True)
    with pytest.raises(InputError, match="does not exist"):
        check_output_dir(tmp_path / "no" / "out", ["a"], force=False)
    out = tmp_path / "out"
    assert check_output_dir(out, ["a"], force=False) == out  # may be made later
    out.mkdir()
    assert check_output_dir(out, ["a"], force=False) == out  # exists, but no output inside
    (out / "a").write_text("old")
    with pytest.raises(InputError, match="--force"):
        check_output_dir(out, ["a"], force=False)
    with pytest.raises(InputError, match="--force"):
        check_output_dir(out, None, force=False)
    assert check_output_dir(out, ["a"], force=True) == out
