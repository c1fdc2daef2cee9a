"""GVAC: gain-varying adaptive asymptotic tracking control for quadrotors.

``gvac.law`` is the article's law as pure math (with the baselines); ``gvac.apps`` are the
applications around it (configuration, simulation, the offboard process, fly, bench,
metrics, plots, the command line). ``gvac.presets`` holds the YAML presets (package data).
"""
__version__ = "0.1.0"
