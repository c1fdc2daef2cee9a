"""``gvac sitl --vehicles N --offboard-ports …`` (the port plan of ``gvac fly --formation``:
no instance port, every vehicle's own ports free ones), the command line's refusals, and the
formation metrics against analytic values (no sockets)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from flight_common import frames
from gvac.apps.fleet_args import fleet_options
from gvac.apps.parser import build_parser
from gvac.common.config import ConfigError
from gvac.common.formation_metrics import COL, follower_errors, summary
from gvac.common.metrics import LOG_COLUMNS
from sitl_plant.autopilot.instances import spawn_home
from sitl_plant.autopilot.server import SitlOptions

from sitl_helpers import gvac
from test_fleet_args import sitl_options


def parse(*argv):
    return build_parser().parse_args(list(argv))


def test_offboard_ports_give_each_vehicle_its_port_and_free_ports_of_its_own():
    args = parse("sitl", "--vehicles", "3", "--offboard-ports", "40001,40002,40003", "--gcs", "127.0.0.1:40010")
    opts = fleet_options(args, sitl_options(args))
    assert [o.system_id for o in opts] == [1, 2, 3]
    assert [o.offboard_remote for o in opts] == [("127.0.0.1", p) for p in (40001, 40002, 40003)]
    assert {o.offboard_local_port for o in opts} == {0} and {o.gcs_local_port for o in opts} == {0}
    assert {o.gcs_remote for o in opts} == {("127.0.0.1", 40010)}
    assert [o.home for o in opts] == [spawn_home(SitlOptions().home, k) for k in range(3)]


@pytest.mark.parametrize("argv, match", [
    (("--offboard-ports", "40001,40002"), r"--offboard-ports 40001,40002: expected 3 ports"),
    (("--offboard-ports", "40001,x,3"), r"expected N ports, comma-separated"),
    (("--offboard-ports", "1,2,70000"), r"expected 3 ports \(one per vehicle\), 1 to 65535"),
    (("--offboard-ports", "1,2,3", "--offboard-local-port", "5"), r"--offboard-local-port: with --offboard-ports"),
])
def test_bad_port_plans_are_refused(argv, match):
    args = parse("sitl", "--vehicles", "3", *argv)
    with pytest.raises(ConfigError, match=match):
        fleet_options(args, sitl_options(args))


def test_the_command_line_refuses_before_any_port():
    r = gvac("sitl", "--offboard-ports", "40001", "--max-time", "0.1", timeout=60)
    assert r.returncode == 2 and "--offboard-ports: only with --vehicles N" in r.stderr
    r = gvac("fly", "--vehicles", "3", timeout=60)
    assert r.returncode == 2 and "only with --formation FILE" in r.stderr
    r = gvac("fly", "--formation", "formation-3", "--vehicles", "4", timeout=60)
    assert r.returncode == 2 and "--vehicles 4 contradicts" in r.stderr


def _log(t, local_p, yaw):
    log = np.zeros((len(t), len(LOG_COLUMNS)))
    log[:, 0] = t
    log[:, [COL["north_m"], COL["east_m"], COL["down_m"]]] = local_p
    log[:, COL["state_yaw"]] = yaw
    return log


def test_follower_errors_in_the_world_frame_against_analytic_values():
    home0 = SitlOptions().home
    home2 = spawn_home(home0, 2)                      # 4 m east
    t = np.arange(0.0, 10.0, 0.004)
    lead_p = np.column_stack([2 * np.sin(0.7 * t), np.sin(1.4 * t), np.full(len(t), -2.0)])
    yaw = 0.3 * np.sin(0.5 * t)
    off = (-1.5, 1.5, 0.0)
    want = lead_p + np.column_stack([np.cos(yaw) * off[0] - np.sin(yaw) * off[1],
                                     np.sin(yaw) * off[0] + np.cos(yaw) * off[1], np.zeros(len(t))])
    shift = 0.37                                      # the follower's clock 0.37 s ahead in the world
    tf = t - shift
    f_local = np.array([frames.global_to_ned(*frames.ned_to_global(tuple(p), home0), home2) for p in want])
    f_local[:, 0] += 0.03                             # 3 cm north of its place
    leader = {"log": _log(t, lead_p, yaw), "t0": 0.0, "home": home0, "world_home": home0}
    follower = {"log": _log(tf, f_local, 0.0), "t0": shift, "home": home2, "world_home": home0}
    e = follower_errors(leader, follower, off, "leader", (2.0, 8.0))
    s = summary(e)
    assert s["samples"] == pytest.approx(6.0 / 0.004, abs=2)
    assert s["rmse_m"] == pytest.approx(0.03, abs=2e-5) and s["max_m"] == pytest.approx(0.03, abs=2e-5)
    # the same offset taken as a world one: off by |R(yaw)·o − o| on top, never below 3 cm − that
    e_w = follower_errors(leader, follower, off, "world", (2.0, 8.0))
    assert e_w.max() > 0.1 and summary(np.zeros(0))["rmse_m"] is None
    assert math.isfinite(e_w.mean())
