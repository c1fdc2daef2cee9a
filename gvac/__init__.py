"""GVAC: gain-varying adaptive asymptotic tracking control for quadrotors.

The control law (``gains``, ``law``, ``channel``, ``controller``) is pure math with no I/O;
``config``, ``sim``, ``metrics``, ``plot`` and ``cli`` are the tooling around it.
"""
__version__ = "0.1.0"
