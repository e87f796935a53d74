"""Structure: dependencies flow sim -> model -> inference -> CLI; inside inference, planning
and estimation stand alone; the planner reads the model through its interface; short functions;
packaging lists every package."""

from __future__ import annotations

import ast
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def _hgm_imports(path: Path) -> set[str]:
    return {n for n in _imports(path) if n == "hgm" or n.startswith("hgm.")}


@pytest.mark.parametrize("path", sorted((ROOT / "sim").rglob("*.py")), ids=lambda p: p.name)
def test_sim_knows_nothing_of_the_model(path):
    """sim/ imports only the base utilities (hgm.errors, hgm.checks, hgm.fileio,
    hgm.worker_pool) and hgm.sim.*."""
    allowed = ("hgm.errors", "hgm.checks", "hgm.fileio", "hgm.worker_pool", "hgm.sim")
    bad = [n for n in _hgm_imports(path) if not n.startswith(allowed)]
    assert not bad, f"{path.name} imports {bad}"


@pytest.mark.parametrize(
    "path", sorted(p for p in (ROOT / "hgm").glob("*.py")), ids=lambda p: p.name
)
def test_model_does_not_import_inference_or_cli(path):
    """The world model (hgm/*.py outside cli/) imports neither hgm.inference nor hgm.cli."""
    if path.name == "__main__.py":  # `python -m hgm` is the command line itself
        return
    bad = [n for n in _hgm_imports(path) if n.startswith(("hgm.inference", "hgm.cli"))]
    assert not bad, f"{path.name} imports {bad}"


@pytest.mark.parametrize("path", sorted((ROOT / "inference").rglob("*.py")), ids=lambda p: p.name)
def test_inference_does_not_import_cli(path):
    """inference/ never imports the command line."""
    bad = [n for n in _hgm_imports(path) if n.startswith("hgm.cli")]
    assert not bad, f"{path.name} imports {bad}"


def test_every_package_directory_is_installed():
    """Each directory holding an __init__.py is listed in pyproject's packages."""
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(cfg["packages"])
    mapping = {v: k for k, v in cfg["package-dir"].items()}
    found = set()
    for init in ROOT.glob("*/**/__init__.py"):
        rel = init.parent.relative_to(ROOT)
        top = rel.parts[0]
        if top not in mapping:
            continue
        found.add(".".join([mapping[top], *rel.parts[1:]]))
    assert found == listed


def _subpackage_imports(folder: str) -> list[tuple[str, str]]:
    """(file, imported hgm.inference.* module) of every file below ``inference/<folder>``."""
    return [(p.name, n) for p in sorted((ROOT / "inference" / folder).rglob("*.py"))
            for n in _hgm_imports(p) if n.startswith("hgm.inference.")]


def test_planning_imports_neither_control_nor_estimation():
    """inference/planning decides from the world model alone: it imports no closed loop
    (control), no estimator, no benchmark and no baseline."""
    bad = [(f, n) for f, n in _subpackage_imports("planning")
           if not n.startswith("hgm.inference.planning")]
    assert not bad, bad


def test_estimation_imports_neither_planning_nor_control():
    """inference/estimation (filters, smoother, sensing) knows nothing of the planner or
    the closed loops that use it."""
    bad = [(f, n) for f, n in _subpackage_imports("estimation")
           if not n.startswith("hgm.inference.estimation")]
    assert not bad, bad


def _attribute_uses(path: Path, name: str) -> list[int]:
    return [node.lineno for node in ast.walk(ast.parse(path.read_text()))
            if isinstance(node, ast.Attribute) and node.attr == name]


@pytest.mark.parametrize("path", sorted((ROOT / "inference").rglob("*.py")), ids=lambda p: p.name)
def test_inference_reads_the_world_model_through_its_interface(path):
    """No module of inference/ reaches into the world model's symbolizer or private
    attributes: what it reads is inference.planning.model_view.PlannerModel."""
    lines = _attribute_uses(path, "symbolizer")
    private = [node.lineno for node in ast.walk(ast.parse(path.read_text()))
               if isinstance(node, ast.Attribute) and node.attr.startswith("_")
               and not node.attr.startswith("__") and node.attr not in ("_replace", "_asdict")
               and not (isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"))]
    assert not lines and not private, f"{path.name}: symbolizer at {lines}, private at {private}"


def _id_calls(path: Path) -> list[int]:
    return [node.lineno for node in ast.walk(ast.parse(path.read_text()))
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
            and node.func.id == "id"]


def test_no_caches_keyed_on_object_ids():
    """No code in hgm/, sim/ or inference/ keys anything on id() (a cache keyed on an
    object's id outlives the object and can answer for another one)."""
    bad = {f"{p.relative_to(ROOT)}:{line}" for d in ("hgm", "sim", "inference")
           for p in (ROOT / d).rglob("*.py") for line in _id_calls(p)}
    assert not bad, sorted(bad)


#: Longest function allowed (lines, decorators excluded) outside numba kernels.
MAX_FUNCTION_LINES = 80
#: Functions still over the limit, in files other work owns. This list must only
#: shrink: remove an entry when its function is split; never add one.
LONG_FUNCTIONS_ALLOWED: set[str] = set()


def _long_functions() -> dict[str, int]:
    out = {}
    for d in ("hgm", "sim", "inference"):
        for p in sorted((ROOT / d).rglob("*.py")):
            for node in ast.walk(ast.parse(p.read_text())):
                if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                    continue
                if any("jit" in ast.unparse(dec) for dec in node.decorator_list):
                    continue  # numba kernels: one loop nest, kept whole for the compiler
                n = node.end_lineno - node.lineno + 1  # type: ignore[operator]
                if n > MAX_FUNCTION_LINES:
                    out[f"{p.relative_to(ROOT)}:{node.name}"] = n
    return out


def test_no_function_over_80_lines():
    """Outside numba kernels no function of hgm/, sim/ or inference/ is longer than 80
    lines, apart from the listed ones (which must shrink, and an entry goes once its
    function is short: the list names no function that no longer needs it)."""
    long = _long_functions()
    assert set(long) <= LONG_FUNCTIONS_ALLOWED, {k: v for k, v in long.items()
                                                 if k not in LONG_FUNCTIONS_ALLOWED}
    stale = LONG_FUNCTIONS_ALLOWED - set(long)
    assert not stale, f"split already, remove from LONG_FUNCTIONS_ALLOWED: {sorted(stale)}"


#: The only files outside sim/ that may import the site's truth (hgm.sim.site): commands that
#: make or show a site, the oracle expert and evaluation against a flight in the true site,
#: and the diagnostics' display of the truth beside the learned map. inference/bench/site_bench.py:
#: the site benchmark flies every plan in the true site and runs the oracle and OR-Tools on the
#: true leg times (anchors); its planners get the mission and the world model only.
TRUTH_READERS = {"hgm/cli/site.py", "hgm/cli/expert.py", "hgm/cli/evaluate.py", "hgm/cli/diagnose.py",
                 "hgm/cli/demos.py", "hgm/diagnose.py", "hgm/site_diagnose.py",
                 "inference/bench/site_bench.py",
                 # the wind-of-the-day bench draws each mission's day from the site, flies every
                 # arm in it and runs the day's oracle (anchor); its planners and the in-flight
                 # monitor get the mission, the world model and the UAVs' logs only
                 "inference/bench/wind_of_day.py",
                 # hgm campaign flies each plan in the true site on its day and runs the
                 # oracle; its plans and refits (inference/bench/campaign_model.py) do not
                 "inference/bench/campaign.py",
                 # hgm quickstart makes the site, draws its wind beside the learned map and
                 # flies the plans in it; its fit and planner get only the demos and the model
                 "hgm/cli/quickstart.py", "hgm/cli/quickstart_aif.py",
                 # the closed loop's truth side (sense, act); its controller
                 # (inference/control/loop.py) receives observations only
                 "inference/control/world.py",
                 # builds a gust-free Site from the learned field (a container for the
                 # model's own wind, to fly a plan in it); it opens no site file
                 "hgm/tour_simulation.py"}


@pytest.mark.parametrize("path", sorted([*(ROOT / "hgm").rglob("*.py"), *(ROOT / "inference").rglob("*.py")]),
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_nothing_that_plans_fits_or_controls_reads_the_truth(path):
    """Outside sim/, only the listed evaluation and display files import hgm.sim.site."""
    rel = str(path.relative_to(ROOT))
    reads = any(n == "hgm.sim.site" or n.startswith("hgm.sim.site.") for n in _imports(path))
    text = path.read_text()
    reads = reads or "from hgm.sim import site" in text
    assert not reads or rel in TRUTH_READERS, f"{rel} imports the site's truth (hgm.sim.site)"
