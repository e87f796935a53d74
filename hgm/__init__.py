"""hgm: adaptive UAV-swarm trajectory design by active inference.

Subpackages:

- :mod:`hgm.sim` (``sim/``): missions, potential-field motion, the GA-RF expert,
  demonstrations, metrics. Knows nothing of the world model.
- :mod:`hgm` (``hgm/``): the hierarchical world model learned from demonstrations.
- :mod:`hgm.inference` (``inference/``): abnormality scoring, level planners and
  GTSAM state estimation, using both of the above.

Importing :mod:`hgm` is cheap; heavy modules (JAX, NumPyro, GTSAM) load on use.
"""

from __future__ import annotations

from typing import Any

__version__ = "0.1.0"

_LAZY = {"load_model": "hgm.model_file", "WorldModel": "hgm.world_model"}


def __getattr__(name: str) -> Any:
    """Load public names from their heavy modules on first use."""
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'hgm' has no attribute {name!r}")
