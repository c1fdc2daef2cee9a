"""SITL quadrotor: the vehicle (``plant``: rigid body, motors, mixer, ground, disturbances,
sensors; no sockets, no clock) and the PX4-like autopilot and MAVLink server around it
(``server``, composed of ``commander``, ``onboard``, ``streams``, ``intake``, ``clock`` and
``endpoint``). Builds on ``flight_common`` and ``mavlink_bridge``; never imports ``gvac``."""
