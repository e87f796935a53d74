"""Recorded run_guarded outputs for tests/test_loop.py: ``python
tests/data/record_guarded_reference.py`` from the repository root (pos, risk and
estimated positions every 5th step).

Recorded on commit cb9d754 (before the one-loop refactor); the one loop, with its default
threshold word rule (``GuardConfig.word_rule``), held array-equal to it on the recording
machine until the take-off gate for the other UAVs (session 8) changed the flights after
about 9 s; tests/test_loop.py compares the first 8.75 s within 0.05 m (other CPUs drift by
~1 cm there) and the targets reached. Do not re-record: the file is the pre-refactor
witness.
"""

import numpy as np

from hgm.errors import InputError
from hgm.inference.control.guarded_motion import (
    GuardConfig,
    check_scenario,
    run_guarded,
    sector_routes,
)
from hgm.sim.mission import random_mission

out = {}
for seed in (1, 2, 3):
    j = 0
    while True:
        m = random_mission(seed + 1000 * j, n_targets=16, uavs=8, n_static_obstacles=10,
                           n_dynamic_obstacles=5)
        try:
            check_scenario(m)
            break
        except InputError:
            j += 1
    f = run_guarded(m, sector_routes(m), GuardConfig(max_time=150.0), seed=seed)
    pre = f"s{seed}_"
    out[pre + "mission_seed"] = np.asarray(seed + 1000 * j)
    out[pre + "pos"] = f.pos[:, ::5]
    out[pre + "est"] = f.est[:, ::5, :2]
    out[pre + "risk"] = f.risk[:, ::5]
    for k in ("t", "done", "reached", "arrival", "factors"):
        out[pre + k] = getattr(f, k)
    for k in ("detours", "filtered"):
        out[pre + k] = np.asarray(f.extra[k])
    out[pre + "failures"] = np.asarray(f.failures)
np.savez_compressed("tests/data/guarded_reference.npz", **out)
