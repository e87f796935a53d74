"""Compatibility name: the closed forms moved to :mod:`hgm.dirichlet`.

Only :func:`count_matrix` is re-exported, for ``hgm/fit.py``; remove this module
once its import reads ``from hgm.dirichlet import count_matrix``.
"""

from hgm.dirichlet import count_matrix

__all__ = ["count_matrix"]
