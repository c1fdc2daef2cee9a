"""MAVLink bridge: connections, messages ↔ dataclasses, frame and unit conversions, signing.

``frames`` and ``types`` are pure and import no pymavlink, so the controller and the
plant can use them; ``link`` and ``messages`` hold everything that touches pymavlink.
"""
