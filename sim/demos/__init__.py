"""Expert demonstrations ``tau_m = {D_m, A_m, P_m, M_m}`` (paper section 3.1).

:mod:`~hgm.sim.demos.generate` makes one mission's demonstration,
:mod:`~hgm.sim.demos.runner` runs many (process pool or Ray, chunks, resume, the
output's lock) and :mod:`~hgm.sim.demos.schema` defines the file (variables,
writing with checksums, loading and checks). The public names are re-exported here.
"""

from hgm.sim.demos.generate import DemoConfig, demonstrate, make_mission, mission_seeds
from hgm.sim.demos.runner import MAX_WORKERS, DemosSummary, generate_demos, parts_dir, run_id
from hgm.sim.demos.schema import (
    PAD_DIMS,
    SCHEMA,
    SCHEMA_VERSION,
    VARIABLES,
    Demonstration,
    check_demos,
    iter_demonstrations,
    load_demos,
    open_loaded,
    pad_dataset,
    stack_records,
    write_dataset,
)

#: Former private names, still used by experiments/ scripts.
_pad_dataset = pad_dataset
_write = write_dataset
_dataset = stack_records

__all__ = [
    "MAX_WORKERS", "PAD_DIMS", "SCHEMA", "SCHEMA_VERSION", "VARIABLES", "DemoConfig",
    "Demonstration", "DemosSummary", "check_demos", "demonstrate", "generate_demos",
    "iter_demonstrations", "load_demos", "make_mission", "mission_seeds", "open_loaded",
    "pad_dataset", "parts_dir", "run_id", "stack_records", "write_dataset",
]
