"""Wind from a UAV's noisy fixes by the windowed GTSAM smoother (inference/control/fix_wind.py)."""

from __future__ import annotations

import numpy as np
import pytest

from hgm.errors import InputError
from hgm.inference.control.fix_wind import FixWind, FixWindConfig


def test_windowed_smoother_recovers_a_steady_wind_and_hands_each_interval_out_once():
    """Air (10, 0) m/s in a (3, -2) m/s wind, 3 m GNSS noise, fed 10 s at a time for 200 s:
    every interval up to lag_s before the end is handed out exactly once, the winds' mean is
    within 0.3 m/s of the truth and the marginal sd lies between 0.05 and 3 m/s."""
    rng = np.random.default_rng(3)
    t = np.arange(201.0)
    air = np.tile([10.0, 0.0], (t.size, 1))
    pos = np.outer(t, [13.0, -2.0])
    fixes = pos + 3.0 * rng.standard_normal(pos.shape)
    fw = FixWind(1, 3.0, 20.0, FixWindConfig(window_s=40.0, lag_s=5.0))
    out = [fw.add(0, t[i:i + 10], fixes[i:i + 10], air[i:i + 10]) for i in range(0, t.size, 10)]
    starts = np.concatenate([o.t for o in out])
    assert np.array_equal(starts, np.arange(0.0, t[-1] - 5.0))  # intervals [s, s+1], once each
    wind = np.concatenate([o.wind for o in out])
    np.testing.assert_allclose(wind.mean(0), [3.0, -2.0], atol=0.3)
    sd = np.sqrt(np.concatenate([o.variance for o in out]))
    assert 0.05 < sd.min() and sd.max() < 3.0


def test_fix_wind_settings_are_checked():
    """A window not longer than the lag, or a non-positive GNSS sigma, is refused in one line."""
    with pytest.raises(InputError, match="window_s"):
        FixWindConfig(window_s=5.0, lag_s=5.0)
    with pytest.raises(InputError, match="GNSS sigma"):
        FixWind(2, 0.0, 20.0)
