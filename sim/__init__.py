"""Simulation layer (installed as ``hgm.sim``): missions, potential fields, motion,
the GA-RF expert, demonstrations and metrics. Imports nothing from the world model
or from :mod:`hgm.inference`.
"""
