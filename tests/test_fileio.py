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


def test_read_input_text_limits_size_and_kind(tmp_path):
    """A file of exactly the limit is read; one byte more, a FIFO or a directory is refused."""
    from hgm.fileio import read_input_text

    f = tmp_path / "a.txt"
    f.write_text("x" * 10)
    assert read_input_text(f, "input", limit=10) == "x" * 10
    with pytest.raises(InputError, match="too large"):
        read_input_text(f, "input", limit=9)
    os.mkfifo(tmp_path / "fifo")
    with pytest.raises(InputError, match="not a regular file"):
        read_input_text(tmp_path / "fifo", "input")
    with pytest.raises(InputError, match="is a directory"):
        read_input_text(tmp_path, "input")
    f.write_bytes(b"\xff\xfe")
    with pytest.raises(InputError, match="not UTF-8"):
        read_input_text(f, "input")


def test_nesting_depth_counts_levels():
    """Depth of n nested lists is n (iteratively, no recursion limit), of a scalar 0."""
    from hgm.fileio import nesting_depth

    deep: list = []
    for _ in range(50_000):
        deep = [deep]
    assert nesting_depth(deep) == 50_001
    assert nesting_depth(3) == 0
    assert nesting_depth({"a": [1, {"b": []}]}) == 4


def test_remove_stale_only_takes_dead_writers_of_that_output(tmp_path):
    """Temporaries of a dead pid for this output go; a live pid's, another output's and a
    user's hidden file stay."""
    import subprocess
    import sys

    from hgm.fileio import remove_stale

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True).stdout.strip()
    names = {f".a.nc.{dead}.hgmxyz.nc.tmp": False, f".a.nc.{os.getpid()}.hgmxyz.nc.tmp": True,
             f".a.nc.x.{dead}.hgmxyz.tmp": True, ".a.nc.notes": True, "a.nc": True}
    for name in names:
        (tmp_path / name).write_text("x")
    removed = remove_stale(tmp_path / "a.nc")
    assert [p.name for p in removed] == [f".a.nc.{dead}.hgmxyz.nc.tmp"]
    assert {p.name for p in tmp_path.iterdir()} == {n for n, keep in names.items() if keep}


def test_output_names_that_name_nothing_are_refused(tmp_path):
    """Empty, blank, '.' and '..' outputs are refused; a dangling symlink needs force."""
    from hgm.fileio import check_output_name

    for name in ("", "   ", ".", ".."):
        with pytest.raises(InputError):
            check_output_name(name)
    link = tmp_path / "l.json"
    link.symlink_to(tmp_path / "missing")
    with pytest.raises(InputError, match="symbolic link to nothing"):
        check_writable(link, force=False)
    assert check_writable(link, force=True) == link
