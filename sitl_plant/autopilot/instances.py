"""Where instance I of a multi-vehicle SITL meets the world, as each autopilot's SITL numbers it.

PX4 (v1.14/v1.15, ROMFS/px4fmu_common/init.d-posix/px4-rc.mavlink, ``px4 -i I``): MAV_SYS_ID
I + 1; the offboard link listens on UDP 14580 + I and sends to 14540 + I for I ≤ 9, to 14549
for I ≥ 10 (all of those share one port); the ground link sends from 18570 + I to 14550.
ArduPilot (``sim_vehicle.py -I I --auto-sysid``): every port + 10·I (TCP SERIAL0 5760, SERIAL1
5762), MAV_SYSID I + 1; the UDP ground output 14550 + 10·I (decision: sim_vehicle.py's MAVProxy
output per instance; the SITL itself has none).

One world, each vehicle at its own place (decision; docs/fleet.md): instance I is spawned
``SPAWN_SPACING_M`` · I east of instance 0's home, as PX4's Gazebo multi-vehicle script
(Tools/simulation/gazebo-classic/sitl_multiple_run.sh) spawns its vehicles along a line. Its
home (GPS_GLOBAL_ORIGIN, HOME_POSITION, the origin of GLOBAL_POSITION_INT's projection) is its
spawn point, ``flight_common.frames.ned_to_global`` of that offset; its LOCAL_POSITION_NED is
relative to its own home, as each PX4 instance's EKF origin is its own.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

from flight_common.frames import global_to_ned, ned_to_global

PX4_OFFBOARD_REMOTE, PX4_OFFBOARD_LOCAL, PX4_GCS_LOCAL, GCS_REMOTE = 14540, 14580, 18570, 14550
PX4_SHARED_FROM = 10                 # instances from here send to 14549
ARDU_SERIAL0, ARDU_SERIAL1, ARDU_STEP = 5760, 5762, 10
MAX_INSTANCE = 254                   # system ids 1..255
SPAWN_SPACING_M = 2.0                # east, per instance, in the shared world's frame


@dataclass(frozen=True)
class InstancePorts:
    system_id: int
    offboard_remote_port: int        # PX4: where the offboard link sends
    offboard_local_port: int         # PX4: where it listens
    gcs_local_port: int
    gcs_remote_port: int
    serial0_port: int                # ArduPilot: TCP SERIAL0 (ground station)
    serial1_port: int                # ArduPilot: TCP SERIAL1 (companion computer)


def instance_ports(autopilot: str, instance: int) -> InstancePorts:
    """The ports and system id of ``instance`` (0-based) of ``autopilot`` ("px4" or "ardupilot")."""
    if not isinstance(instance, int) or not 0 <= instance <= MAX_INSTANCE:
        raise ValueError(f"instance {instance!r}: an integer from 0 to {MAX_INSTANCE} (system id = instance + 1)")
    if autopilot == "px4":
        remote = PX4_OFFBOARD_REMOTE + min(instance, PX4_SHARED_FROM - 1)
        return InstancePorts(instance + 1, remote, PX4_OFFBOARD_LOCAL + instance, PX4_GCS_LOCAL + instance,
                             GCS_REMOTE, ARDU_SERIAL0, ARDU_SERIAL1)
    if autopilot == "ardupilot":
        k = ARDU_STEP * instance
        return InstancePorts(instance + 1, PX4_OFFBOARD_REMOTE, PX4_OFFBOARD_LOCAL, PX4_GCS_LOCAL,
                             GCS_REMOTE + k, ARDU_SERIAL0 + k, ARDU_SERIAL1 + k)
    raise ValueError(f"autopilot {autopilot!r}: px4 or ardupilot")


def spawn_offset_ned(instance: int) -> tuple[float, float, float]:
    """Where instance ``instance`` stands [m, NED] from instance 0's home."""
    return (0.0, SPAWN_SPACING_M * instance, 0.0)


def spawn_home(home, instance: int) -> tuple[float, float, float]:
    """Instance ``instance``'s home (lat, lon [deg], alt AMSL [m]): its spawn point, given
    instance 0's ``home``."""
    return ned_to_global(spawn_offset_ned(instance), home) if instance else tuple(home)


def world_ned(p_ned, home, world_home) -> tuple[float, float, float]:
    """A vehicle's local NED position ``p_ned`` [m] (about its ``home``) in the world's frame
    (about ``world_home``, instance 0's home)."""
    lat, lon, alt = ned_to_global(p_ned, home)
    return global_to_ned(lat, lon, alt, world_home)


def with_instance(options, instance: int):
    """``options`` (a SitlOptions) on ``instance``'s ports and system id, at its spawn point
    (``options.home`` is instance 0's)."""
    p = instance_ports(options.autopilot, instance)
    host = options.offboard_remote[0]
    gcs = None if options.gcs_remote is None else (options.gcs_remote[0], p.gcs_remote_port)
    return replace(options, system_id=p.system_id, offboard_remote=(host, p.offboard_remote_port),
                   offboard_local_port=p.offboard_local_port, gcs_local_port=p.gcs_local_port,
                   gcs_remote=gcs, serial0_port=p.serial0_port, serial1_port=p.serial1_port,
                   home=spawn_home(options.home, instance))
