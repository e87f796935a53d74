"""The wind-of-the-day bench's days (hgm.inference.bench.wind_of_day)."""

from __future__ import annotations

import numpy as np
import pytest

from hgm.errors import InputError
from hgm.inference.bench.wind_of_day import day_multiplier, day_of
from hgm.sim.site import make_site, wind_of_day


def test_day_multiplier_is_the_one_wind_of_day_applies():
    """The day's field equals the site's field times day_multiplier (complex), for 5 day seeds."""
    site = make_site("breezy", 3)
    for s in range(5):
        day = wind_of_day(site, s)
        np.testing.assert_allclose(day.u + 1j * day.v,
                                   day_multiplier(site, s) * (site.u + 1j * site.v), atol=1e-12)


def test_days_differ_from_the_mean_strength_by_the_asked_share():
    """day_of picks days with |strength - 1| >= 0.2, deterministic in (seed, mission)."""
    site = make_site("breezy", 3)
    picks = [day_of(site, 0, i, 0.2) for i in range(20)]
    assert all(abs(abs(m) - 1.0) >= 0.2 for _, m in picks)
    assert picks == [day_of(site, 0, i, 0.2) for i in range(20)]
    assert len({s for s, _ in picks}) == 20
    with pytest.raises(InputError, match="no daily variation"):
        day_of(make_site("calm", 0), 0, 0, 0.2)
