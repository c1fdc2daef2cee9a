"""``--instance I`` on the command line (gvac.apps.fleet_args): gvac sitl on instance I's ports,
system id and spawn point; gvac offboard on the link instance I sends to, locked on system I + 1;
a flag that contradicts the instance refused with one line, exit 2 (docs/fleet.md)."""
import math

import numpy as np

import pytest

from flight_common.frames import global_to_ned
from gvac.apps.fleet_args import offboard_instance, sitl_with_instance
from gvac.apps.parser import build_parser
from gvac.common.config import ConfigError
from sitl_plant.autopilot.instances import spawn_home, world_ned
from sitl_plant.autopilot.server import SitlOptions
from sitl_helpers import gvac

HOME = SitlOptions().home


def parse(*argv):
    return build_parser().parse_args(list(argv))


def sitl_options(args) -> SitlOptions:
    """As gvac sitl builds them (gvac.apps.cli.cmd_sitl): the flags, then the instance."""
    host, _, port = args.offboard.rpartition(":")
    gcs = None if args.gcs == "off" else (args.gcs.rpartition(":")[0], int(args.gcs.rpartition(":")[2]))
    opts = SitlOptions(offboard_remote=(host, int(port)), offboard_local_port=args.offboard_local_port,
                       gcs_remote=gcs, gcs_local_port=args.gcs_local_port, autopilot=args.autopilot,
                       serial0_port=args.serial0_port, serial1_port=args.serial1_port)
    return sitl_with_instance(args, opts)


@pytest.mark.parametrize("i", [0, 1, 9, 12])
def test_px4_sitl_instance_ports_id_and_spawn(i):
    o = sitl_options(parse("sitl", "--instance", str(i)))
    assert (o.system_id, o.offboard_remote, o.offboard_local_port, o.gcs_local_port, o.gcs_remote) == \
        (i + 1, ("127.0.0.1", 14540 + min(i, 9)), 14580 + i, 18570 + i, ("127.0.0.1", 14550))
    # its home is its spawn point, 2 m east per instance of instance 0's (PX4's projection both ways)
    north, east, down = global_to_ned(*o.home, HOME)
    assert abs(north) < 1e-6 and abs(east - 2.0 * i) < 1e-6 and down == 0.0


def test_ardupilot_sitl_instance_adds_ten_per_instance():
    o = sitl_options(parse("sitl", "--autopilot", "ardupilot", "--instance", "3"))
    assert (o.system_id, o.serial0_port, o.serial1_port, o.gcs_remote) == (4, 5790, 5792, ("127.0.0.1", 14580))


def test_without_instance_the_options_are_the_flags():
    args = parse("sitl", "--offboard-local-port", "0")
    assert sitl_options(args) == SitlOptions(offboard_local_port=0)


def test_a_flag_given_with_its_own_instance_value_is_taken():
    o = sitl_options(parse("sitl", "--instance", "2", "--offboard-local-port", "14582", "--gcs", "127.0.0.1:14550"))
    assert o.offboard_local_port == 14582 and o.system_id == 3


@pytest.mark.parametrize("argv, named", [
    (("--offboard-local-port", "14580"), "--offboard-local-port 14580 contradicts --instance 2 (px4: 14582)"),
    (("--offboard", "127.0.0.1:14540"), "--offboard 127.0.0.1:14540 contradicts --instance 2 (px4: 127.0.0.1:14542)"),
    (("--gcs-local-port", "0"), "--gcs-local-port 0 contradicts"),
    (("--autopilot", "ardupilot", "--serial1-port", "5762"), "--serial1-port 5762 contradicts --instance 2 (ardupilot: 5782)"),
    (("--autopilot", "ardupilot", "--gcs", "127.0.0.1:14550"), "--gcs 127.0.0.1:14550 contradicts --instance 2 (ardupilot: 127.0.0.1:14570)"),
])
def test_a_port_flag_that_contradicts_the_instance_is_refused(argv, named):
    with pytest.raises(ConfigError, match=named.replace("(", r"\(").replace(")", r"\)")):
        sitl_options(parse("sitl", "--instance", "2", *argv))


def test_local_frames_are_offset_by_the_spawn_in_the_world():
    """A vehicle's local NED position, about its own home, lands 2·I m east in the world's frame."""
    for i in (1, 7):
        w = world_ned((3.0, -1.0, -2.0), spawn_home(HOME, i), HOME)
        # the frames' north axes differ by the meridians' convergence, 2·I m / R · tan(47.4°):
        # 2.4e-6 rad for I = 7, 7e-6 m over the 3 m north here
        assert math.dist(w, (3.0, -1.0 + 2.0 * i, -2.0)) < 1e-5


@pytest.mark.parametrize("argv, url, sysid", [
    (("--instance", "0"), "udpin:0.0.0.0:14540", 1),
    (("--instance", "4"), "udpin:0.0.0.0:14544", 5),
    (("--instance", "9"), "udpin:0.0.0.0:14549", 10),
    (("--instance", "11"), "udpin:0.0.0.0:14549", 12),          # PX4 ≥ 10 share 14549: the id tells
    (("--instance", "11", "--connect", "udpout:127.0.0.1:14591"), "udpout:127.0.0.1:14591", 12),
    (("--instance", "2", "--autopilot", "ardupilot"), "tcp:127.0.0.1:5782", 3),
    (("--instance", "2", "--autopilot", "ardupilot", "--connect", "tcp:127.0.0.1:5780"), "tcp:127.0.0.1:5780", 3),
    (("--instance", "3", "--sysid", "4"), "udpin:0.0.0.0:14543", 4),
    (("--connect", "udpin:0.0.0.0:14540"), "udpin:0.0.0.0:14540", None),     # no instance: as given
    (("--sysid", "7"), "udpin:0.0.0.0:14540", 7),
])
def test_offboard_instance_link_and_system(argv, url, sysid):
    assert offboard_instance(parse("offboard", *argv)) == (url, sysid)


@pytest.mark.parametrize("argv, named", [
    (("--instance", "3", "--sysid", "3"), "--sysid 3 contradicts --instance 3 (px4: system 4)"),
    (("--instance", "3", "--connect", "udpin:0.0.0.0:14540"), "--connect udpin:0.0.0.0:14540 contradicts --instance 3 (px4: system 4, ports 14543 or 14583)"),
    (("--instance", "3", "--connect", "serial:/dev/ttyS0"), "--connect serial:/dev/ttyS0 contradicts"),
    (("--instance", "1", "--autopilot", "ardupilot", "--connect", "tcp:127.0.0.1:5762"), "ports 5770 or 5772"),
    (("--autopilot", "ardupilot"), "--autopilot ardupilot: only with --instance"),
    (("--instance", "255"), "--instance: instance 255: an integer from 0 to 254"),
])
def test_offboard_contradictions_are_refused(argv, named):
    with pytest.raises(ConfigError) as e:
        offboard_instance(parse("offboard", *argv))
    assert named in str(e.value)


def test_the_refusal_is_one_line_and_exit_2():
    for cmd in (("offboard", "--instance", "3", "--sysid", "9"), ("sitl", "--instance", "3", "--serial1-port", "1")):
        r = gvac(*cmd, "--no-realtime-priority", timeout=60)
        assert r.returncode == 2 and "[sitl] real time" not in r.stdout, r.stdout + r.stderr   # no port opened
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and "contradicts --instance 3" in lines[0], r.stderr


def test_a_fleet_is_on_consecutive_instances_and_refuses_port_flags():
    from gvac.apps.fleet_args import fleet_options
    opts = fleet_options(parse("sitl", "--vehicles", "3", "--instance", "8"), SitlOptions())
    assert [(o.system_id, o.offboard_remote[1], o.offboard_local_port) for o in opts] == \
        [(9, 14548, 14588), (10, 14549, 14589), (11, 14549, 14590)]
    assert all(o.stats_out is None for o in opts)           # the fleet writes one stats file
    for argv, named in ((("--vehicles", "0"), "--vehicles 0: 1 to 255 from instance 0"),
                        (("--vehicles", "3", "--instance", "253"), "--vehicles 3: 1 to 2 from instance 253"),
                        (("--vehicles", "2", "--offboard-local-port", "0"), "--offboard-local-port 0: with --vehicles")):
        with pytest.raises(ConfigError) as e:
            fleet_options(parse("sitl", *argv), SitlOptions())
        assert named in str(e.value)
    assert len(fleet_options(parse("sitl", "--vehicles", "2", "--gcs", "off"), SitlOptions(gcs_remote=None))) == 2


def _measured(plant, steps: int = 200) -> np.ndarray:
    """The measured attitude and position after ``steps`` physics steps at hover thrust."""
    hover = plant.vehicle.mass_kg * plant.vehicle.gravity_mps2
    out = []
    for _ in range(steps):
        plant.command_wrench(hover, (0.0, 0.0, 0.0))
        plant.step()
        m = plant.measure()
        out.append((*m.q_ned_frd, *m.p_ned_m))
    return np.array(out)


def test_instance_i_draws_from_the_scenarios_seed_plus_i():
    """A fleet's vehicles are not clones: instance I's plant is the scenario's with seed + I
    (noise and turbulence), so instance 0 flies the scenario's own draws and instance 3 the ones
    of the same scenario with seed + 3, alone or in a fleet."""
    import dataclasses

    import gvac.common.config as config
    from gvac.apps.fleet_args import instance_plant
    from gvac.sim.flight import make_plant
    vehicle, scen = config.load("vehicle", "default"), config.load("scenario", "gust")
    def plant_of(s):
        p = make_plant(vehicle, s, 1000.0)
        p.disturbance_t0 = float("inf")          # as the SITL's: the schedule starts at arming
        return p
    zero, three = (_measured(instance_plant(vehicle, scen, 1000.0, i)) for i in (0, 3))
    assert np.array_equal(zero, _measured(plant_of(scen)))
    assert np.array_equal(three, _measured(plant_of(dataclasses.replace(scen, seed=scen.seed + 3))))
    assert np.abs(zero - three).max() > 1e-4          # noise of 5e-4 rad and m: other draws
