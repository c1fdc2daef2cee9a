"""SITL quadrotor: 6-DOF rigid body, motors, mixer, ground, disturbances, sensors; no sockets
in the physics (``plant``), the MAVLink server in its own module."""
