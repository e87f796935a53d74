"""Expert demonstrations ``tau_m = {D_m, A_m, P_m, M_m}`` (paper section 3.1).

:mod:`~hgm.sim.demos.generate` makes one mission's demonstration,
:mod:`~hgm.sim.demos.runner` runs many (process pool or Ray, chunks, resume, the
output's lock) and :mod:`~hgm.sim.demos.schema` defines the file (variables,
writing with checksums, loading and checks); :mod:`~hgm.sim.demos.flight_log` makes the
flight logs of a run in a site. The public names are re-exported here.
"""

from hgm.sim.demos.flight_log import DemoSite
from hgm.sim.demos.generate import (
    EXPERTS,
    DemoConfig,
    demonstrate,
    make_mission,
    mission_seeds,
    mission_streams,
)
from hgm.sim.demos.runner import MAX_WORKERS, DemosSummary, generate_demos, parts_dir, run_id
from hgm.sim.demos.schema import (
    LOG_VARIABLES,
    PAD_DIMS,
    READ_VERSIONS,
    SCHEMA,
    SCHEMA_VERSION,
    VARIABLES,
    Demonstration,
    FlightLogArrays,
    check_demos,
    has_flight_logs,
    iter_demonstrations,
    iter_flight_logs,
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
    "EXPERTS", "LOG_VARIABLES", "MAX_WORKERS", "PAD_DIMS", "READ_VERSIONS", "SCHEMA",
    "SCHEMA_VERSION", "VARIABLES", "DemoConfig", "DemoSite", "Demonstration", "DemosSummary",
    "FlightLogArrays", "check_demos", "demonstrate", "generate_demos", "has_flight_logs",
    "iter_demonstrations", "iter_flight_logs", "load_demos", "make_mission", "mission_seeds",
    "mission_streams", "open_loaded", "pad_dataset", "parts_dir", "run_id", "stack_records",
    "write_dataset",
]
