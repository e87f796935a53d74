"""hgm.checks: the one rule table every config validates its fields with."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from hgm.checks import RULES, check_fields, check_integers
from hgm.errors import InputError

#: (rule, values it accepts, values it refuses)
CASES = [
    ("positive", [1, 0.5, np.float32(2.0), np.int64(3)], [0, -1.0, math.inf, math.nan, True, "1", None]),
    ("non-negative", [0, 0.0, 7.5], [-1e-9, math.inf, math.nan, False, "0"]),
    ("finite", [-3.0, 0, 1e300], [math.inf, -math.inf, math.nan, True, None]),
    ("unit", [0, 1, 0.5], [-0.1, 1.01, math.nan, True]),
    ("flag", [True, False, np.bool_(True)], [0, 1, "yes", None]),
]


@pytest.mark.parametrize(("rule", "good", "bad"), CASES)
def test_each_rule_accepts_and_refuses_its_values(rule, good, bad):
    """Each rule passes every value it should and refuses every other with one line
    naming the config, the field and the value."""
    for v in good:
        check_fields(SimpleNamespace(x=v), "demo config", rule, ("x",))
    for v in bad:
        with pytest.raises(InputError) as info:
            check_fields(SimpleNamespace(x=v), "demo config", rule, ("x",))
        msg = str(info.value)
        assert msg.startswith("demo config x must be ") and msg.endswith(f"got {v!r}"), msg
        assert RULES[rule][1] in msg and "\n" not in msg


def test_the_first_bad_field_is_named():
    """With several fields, the error names the first that breaks the rule, in order."""
    cfg = SimpleNamespace(a=1.0, b=-2.0, c=-3.0)
    with pytest.raises(InputError, match="^cfg b must be"):
        check_fields(cfg, "cfg", "positive", ("a", "b", "c"))


def test_integer_bounds_inclusive_and_bools_refused():
    """check_integers accepts both ends of its bounds, refuses one past either end, floats,
    bools and NaN, and says the bounds in the message."""
    cfg = SimpleNamespace(n=1, m=10)
    check_integers(cfg, "cfg", {"n": (1, None), "m": (1, 10)})
    check_integers(SimpleNamespace(n=np.int32(5)), "cfg", {"n": (1, 5)})
    for v, bounds, span in [(0, (1, None), ">= 1"), (11, (1, 10), "from 1 to 10"),
                            (2.0, (1, None), ">= 1"), (True, (0, None), ">= 0"),
                            (math.nan, (0, None), ">= 0")]:
        with pytest.raises(InputError) as info:
            check_integers(SimpleNamespace(n=v), "cfg", {"n": bounds})
        assert str(info.value) == f"cfg n must be an integer {span}, got {v!r}"


def test_configs_use_it():
    """A config ported to the table refuses through it (the planner's integer fields and
    the motion config's positive fields), with the same message shape."""
    from hgm.inference.planning.planner import PlannerConfig
    from hgm.sim.motion import MotionConfig

    with pytest.raises(InputError, match=r"^planner proposals must be an integer >= 1, got 0$"):
        PlannerConfig(proposals=0)
    with pytest.raises(InputError, match=r"^motion config dt must be a positive finite number"):
        MotionConfig(dt=float("nan"))


def test_numpy_scalars_are_stored_back_as_python_scalars_and_huge_ints_refused():
    """A NumPy integer or float that passes is stored as the Python scalar it equals (a
    config saved as JSON then serialises); an int too large for a float is refused, not an
    OverflowError."""
    import json

    from hgm.symbolizer import SymbolizerConfig

    cfg = SymbolizerConfig(n_sectors=np.int64(8), rep_ratio=np.float32(0.25))
    assert type(cfg.n_sectors) is int and cfg.n_sectors == 8
    assert type(cfg.rep_ratio) is float and cfg.rep_ratio == 0.25
    json.dumps({"n": cfg.n_sectors, "r": cfg.rep_ratio})
    with pytest.raises(InputError, match="must be a positive finite number"):
        check_fields(SimpleNamespace(x=10**400), "cfg", "positive", ("x",))
