"""One-shot latency set-up: a light command-line parser, persistent JIT caches.

No timing is asserted (a busy machine would make it flaky): what makes the commands
start fast is checked structurally (which modules load, which caches are on).
"""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from hgm.jit_cache import cache_dir, configure

ROOT = Path(__file__).resolve().parents[1]

#: Libraries that take 0.1-2 s to import; building the parser (``hgm --help``) loads none.
HEAVY = ("jax", "numpyro", "gtsam", "arviz", "xarray", "numba", "matplotlib", "scipy",
         "ortools", "h5netcdf", "pandas", "ray")


def _python(code: str, env: dict[str, str] | None = None) -> str:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env=env, timeout=300)
    return out.stdout


def test_parser_imports_no_heavy_library():
    """A fresh interpreter that builds the full ``hgm`` parser (every subcommand's options,
    as ``hgm --help`` does) has imported none of the heavy libraries."""
    code = ("import sys, json; from hgm.cli import build_parser; build_parser().format_help();"
            f"print(json.dumps(sorted(m for m in {HEAVY!r} if m in sys.modules)))")
    assert json.loads(_python(code)) == []


def test_load_model_imports_no_xarray(aif_model_file):
    """A fresh interpreter that loads a model file (what ``hgm plan`` does) has imported
    none of xarray, pandas, h5netcdf, arviz or JAX: h5py reads the file."""
    code = (f"import sys, json; from hgm import load_model; load_model({str(aif_model_file)!r});"
            "print(json.dumps(sorted(m for m in ('xarray', 'pandas', 'h5netcdf', 'arviz', 'jax')"
            " if m in sys.modules)))")
    assert json.loads(_python(code)) == []


def test_plan_imports_no_scipy_special(aif_model_file, tmp_path):
    """``hgm plan`` in a fresh interpreter never imports scipy.special (0.3-0.4 s: its
    vendored array_api_compat): the planner's digamma is hgm.dirichlet's own and the fit's
    gammaln is imported inside the fit."""
    from hgm.sim.mission import random_mission, save_mission

    mission = tmp_path / "mission.json"
    save_mission(random_mission(5, 10, 3), mission)
    code = ("import sys, json; from hgm.cli import main;"
            f"rc = main(['plan', {str(mission)!r}, '--model', {str(aif_model_file)!r},"
            f" '-o', {str(tmp_path / 'plan.json')!r}]);"
            "print(json.dumps([rc, 'scipy.special' in sys.modules]))")
    assert json.loads(_python(code).splitlines()[-1]) == [0, False]


def test_console_run_freezes_the_collector_and_library_calls_do_not(monkeypatch, capsys):
    """main() on the process's own command line (argv None, as the console script runs it)
    ends with gc.freeze, so the exit skips the final collections; main(argv) called as a
    library leaves the collector unfrozen."""
    import gc

    from hgm.cli import main

    gc.unfreeze()
    assert main([]) == 2 and gc.get_freeze_count() == 0
    monkeypatch.setattr(sys, "argv", ["hgm"])
    try:
        assert main() == 2
        assert gc.get_freeze_count() > 0
    finally:
        gc.unfreeze()
    assert "usage: hgm" in capsys.readouterr().out


def test_configure_sets_jax_cache_defaults_and_keeps_the_users():
    """configure() puts the cache in $XDG_CACHE_HOME/hgm/jax (~/.cache without it), caches
    every compilation, and never overrides a variable the user set."""
    env = {"XDG_CACHE_HOME": "/x/cache"}
    configure(env)
    assert env == {"XDG_CACHE_HOME": "/x/cache", "JAX_COMPILATION_CACHE_DIR": "/x/cache/hgm/jax",
                   "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
                   "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES": "-1"}
    assert cache_dir({"XDG_CACHE_HOME": ""}) == Path.home() / ".cache" / "hgm" / "jax"
    mine = {"JAX_COMPILATION_CACHE_DIR": "/mine", "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "2"}
    configure(mine)
    assert mine["JAX_COMPILATION_CACHE_DIR"] == "/mine"
    assert mine["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] == "2"


def test_jax_reads_the_configured_cache(tmp_path):
    """JAX itself, imported after configure() in a fresh process, reports the cache folder
    and thresholds configure() chose (the environment variables' names are JAX's)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_PERSISTENT_CACHE")}
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    env["XDG_CACHE_HOME"] = str(tmp_path)
    code = ("import json; from hgm.jit_cache import configure; configure(); import jax;"
            "c = jax.config; print(json.dumps([c.jax_compilation_cache_dir,"
            " c.jax_persistent_cache_min_compile_time_secs,"
            " c.jax_persistent_cache_min_entry_size_bytes]))")
    assert json.loads(_python(code, env)) == [str(tmp_path / "hgm" / "jax"), 0.0, -1]


def test_cli_entry_turns_the_jax_cache_on(tmp_path):
    """``hgm.cli.main`` configures the cache before any subcommand runs (checked through
    the environment it leaves, with no JAX variable set beforehand)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_PERSISTENT_CACHE")}
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    env["XDG_CACHE_HOME"] = str(tmp_path)
    code = ("import os, contextlib; from hgm.cli import main\n"
            "with contextlib.suppress(SystemExit): main(['--version'])\n"
            "print(os.environ.get('JAX_COMPILATION_CACHE_DIR'))")
    assert _python(code, env).splitlines()[-1] == str(tmp_path / "hgm" / "jax")


def _jit_calls(path: Path) -> list[tuple[int, bool]]:
    """(line, has cache=True) of every numba ``njit``/``jit``/``vectorize`` call or
    bare decorator in ``path``."""
    names = {"njit", "jit", "vectorize", "guvectorize"}
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        decorators = getattr(node, "decorator_list", [])
        for d in decorators:
            f = d.func if isinstance(d, ast.Call) else d
            name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", None)
            if name in names:
                cached = isinstance(d, ast.Call) and any(
                    k.arg == "cache" and isinstance(k.value, ast.Constant) and k.value.value is True
                    for k in d.keywords)
                out.append((d.lineno, cached))
    return out


def _imports_numba(path: Path) -> bool:
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import) and any(a.name.split(".")[0] == "numba" for a in node.names):
            return True
        if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "numba":
            return True
    return False


NUMBA_FILES = sorted(p for d in ("sim", "hgm", "inference") for p in (ROOT / d).rglob("*.py")
                     if _imports_numba(p))


def test_the_numba_kernel_files_are_found():
    """The scan below sees the known kernel modules (else it would check nothing)."""
    assert {"localsearch.py", "route_kernel.py"} <= {p.name for p in NUMBA_FILES}


@pytest.mark.parametrize("path", NUMBA_FILES, ids=lambda p: p.name)
def test_numba_kernels_are_cached_on_disk(path):
    """Every numba kernel is compiled with cache=True (a second process loads it from disk)."""
    calls = _jit_calls(path)
    assert calls, f"{path.name} imports numba but defines no kernel the check can see"
    assert [line for line, cached in calls if not cached] == []
