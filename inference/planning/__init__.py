"""Planning: abnormality and free energy scoring, level planners (paper eqs. 4-11)."""
