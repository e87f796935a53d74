"""Baselines the expert and the planner are compared with."""
