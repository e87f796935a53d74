"""``hgm site make`` and ``hgm site show`` in-process: outputs, refusals, exit codes."""

from __future__ import annotations

import numpy as np
import pytest

from hgm.cli import main
from hgm.sim.site import load_site, make_site


@pytest.mark.parametrize("kind", ["calm", "breezy", "valley", "gusty"])
def test_make_writes_the_library_site(tmp_path, kind):
    """`site make` writes exactly make_site(kind, seed, area) (exit 0)."""
    out = tmp_path / "s.nc"
    assert main(["site", "make", "--kind", kind, "--seed", "4", "--area", "800", "600",
                 "-o", str(out)]) == 0
    s, ref = load_site(out), make_site(kind, 4, area=(800, 600))
    assert np.array_equal(s.u, ref.u) and np.array_equal(s.hidden, ref.hidden)
    assert s.extent == (0.0, 800.0, 0.0, 600.0)


def test_make_refuses_to_overwrite(tmp_path, capsys):
    """An existing output is refused (exit 2, one line, file unchanged); --force rewrites it."""
    out = tmp_path / "s.nc"
    out.write_bytes(b"keep me")
    assert main(["site", "make", "--kind", "calm", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--force" in err and err.count("\n") == 1
    assert out.read_bytes() == b"keep me"
    assert main(["site", "make", "--kind", "calm", "-o", str(out), "--force"]) == 0
    assert load_site(out).is_calm


def test_make_bad_options_exit_2(tmp_path):
    """A bad kind, area or resolution exits 2 without writing."""
    out = tmp_path / "s.nc"
    for extra in (["--kind", "stormy"], ["--kind", "calm", "--area", "-5", "10"]):
        with pytest.raises(SystemExit) as exc:
            main(["site", "make", *extra, "-o", str(out)])
        assert exc.value.code == 2
    assert main(["site", "make", "--kind", "calm", "--resolution", "900", "-o", str(out)]) == 2
    assert not out.exists()


def test_show_draws_png(tmp_path):
    """`site show` writes a PNG of a gusty site (hidden obstacles drawn) and refuses to
    overwrite it without --force."""
    site, png = tmp_path / "s.nc", tmp_path / "s.png"
    assert main(["site", "make", "--kind", "gusty", "-o", str(site)]) == 0
    assert main(["site", "show", str(site), "-o", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    before = png.read_bytes()
    assert main(["site", "show", str(site), "-o", str(png)]) == 2
    assert png.read_bytes() == before


def test_show_bad_site_exit_2(tmp_path, capsys):
    """A file that is not a site (or missing) exits 2 with one line and writes nothing."""
    bad, png = tmp_path / "bad.nc", tmp_path / "s.png"
    bad.write_text("not netcdf")
    assert main(["site", "show", str(bad), "-o", str(png)]) == 2
    assert main(["site", "show", str(tmp_path / "none.nc"), "-o", str(png)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 2 and "Traceback" not in err
    assert not png.exists()


def test_show_refuses_output_equal_to_input(tmp_path):
    """`-o` naming the site file itself is refused with --force too (the site is kept)."""
    site = tmp_path / "s.nc"
    assert main(["site", "make", "--kind", "breezy", "-o", str(site)]) == 0
    before = site.read_bytes()
    assert main(["site", "show", str(site), "-o", str(site), "--force"]) == 2
    assert site.read_bytes() == before
