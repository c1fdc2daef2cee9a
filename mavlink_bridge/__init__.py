"""The wire: pymavlink connections and signing (``link``), MAVLink messages ↔ the
dataclasses of ``flight_common.types`` (``messages``). The only package that imports
pymavlink; it builds on ``flight_common`` and imports neither ``gvac`` nor ``sitl_plant``.
"""
