"""N vehicles in one process on one clock in one world (sitl_plant.autopilot.fleet), in
process: no socket is read, the fleet is stepped by hand (docs/fleet.md)."""
import math

import pytest

from flight_common.vehicle import VehicleParams
from sitl_plant.autopilot.commander import LAND, LOITER
from sitl_plant.autopilot.fleet import Fleet, World, rotor_tip_radius_m
from sitl_plant.autopilot.instances import spawn_home, spawn_offset_ned
from sitl_plant.autopilot.server import SitlOptions, SitlServer
from sitl_plant.physics.plant import Plant

HOME = SitlOptions().home
G = 9.80665


def fleet_of(n: int, said: list) -> Fleet:
    servers = [SitlServer(Plant(VehicleParams()), SitlOptions(offboard_local_port=0, offboard_remote=None, gcs_remote=None,
                                                              system_id=k + 1, home=spawn_home(HOME, k)),
                          log=said.append) for k in range(n)]
    return Fleet(servers, say=said.append)


def hold_in_the_air(srv, p_world) -> None:
    """Vehicle ``srv`` put at ``p_world`` [m, NED, instance 0's frame], armed, holding there."""
    east0 = spawn_offset_ned(srv.opt.system_id - 1)[1]
    srv.plant.x[0:3] = [p_world[0], p_world[1] - east0, p_world[2]]
    srv.plant.landed = False
    srv.commander.arm(1.0, 21196.0, landed=False)
    srv.commander.request_mode(1.0, *LAND)       # a mode change holds where it is (booted in LOITER)
    srv.commander.request_mode(1.0, *LOITER)


def test_the_rotor_tip_radius_is_the_arm_and_the_largest_propeller_that_fits():
    v = VehicleParams()
    # adjacent rotors of an X frame are arm·√2 apart: discs of radius arm/√2 just touch
    assert rotor_tip_radius_m(v) == pytest.approx(0.2 + 0.2 / math.sqrt(2.0), abs=1e-15)


def test_a_collision_makes_both_fall_and_the_third_flies_on():
    """Vehicles 1 and 2 at 10 m, 0.3 m apart (< 2 × 0.341 m), vehicle 3 4 m away: at the first
    step 1 and 2 collide (logged with time, pair and distance, told to both), their rotors stop
    and they fall; vehicle 3 flies on as it flies alone (PX4's hold). The minimum separation is that pair's 0.3 m."""
    said = []
    fleet = fleet_of(3, said)
    try:
        for srv, p in zip(fleet.servers, ((0.0, 0.0, -10.0), (0.0, 0.3, -10.0), (0.0, 4.3, -10.0))):
            hold_in_the_air(srv, p)
        for _ in range(800):
            fleet.step()
        (c,) = fleet.world.collisions
        assert c.t_s == pytest.approx(0.001) and c.pair == (1, 2) and c.distance_m == pytest.approx(0.3, abs=1e-6)
        assert fleet.fallen == {0, 1}
        assert any("collision: systems 1 and 2, centres 0.300 m apart: both fall" in s for s in said)
        assert sum("Collision with system" in s for s in said) == 2
        z = [s.plant.x[2] for s in fleet.servers]
        # free fall once the rotors have spun down (first order, τ = 20 ms): at 0.8 s at least
        # ½ g (0.8 − 5τ)² below, at most ½ g 0.8² (the rotors only ever hold it back)
        t, tau = 0.8, VehicleParams().motor_time_constant_s
        for k in (0, 1):
            fell = z[k] + 10.0
            assert 0.5 * G * (t - 5 * tau) ** 2 <= fell <= 0.5 * G * t ** 2 + 1e-9, fell
        # the third flies as the same vehicle flown alone by its own server: equal to the bit
        twin = fleet_of(3, [])
        try:
            hold_in_the_air(twin.servers[2], (0.0, 4.3, -10.0))
            for _ in range(800):
                twin.servers[2].physics_step()
            assert fleet.servers[2].plant.x == twin.servers[2].plant.x
            assert abs(z[2] + 10.0) < 0.1 * (z[0] + 10.0), z        # held: not a tenth of the fall
        finally:
            for srv in twin.servers:
                srv.close()
        d, t_min, pair = fleet.world.min_separation
        assert d == pytest.approx(0.3, abs=1e-3) and pair == (1, 2)
    finally:
        for srv in fleet.servers:
            srv.close()


def test_the_world_judges_each_pair_once_and_tracks_the_minimum():
    w = World([HOME, spawn_home(HOME, 1)], [0.3, 0.3], [1, 2])
    assert w.judge(0.0, [(0, 0, 0), (0, 0, 0)]) == []              # 2 m apart (the spawn)
    assert w.min_separation[0] == pytest.approx(2.0, abs=1e-9)
    (c,) = w.judge(1.0, [(0, 0, 0), (0.0, -1.5, 0.0)])             # 0.5 m < 0.6 m
    assert (c.t_s, c.pair) == (1.0, (1, 2)) and c.distance_m == pytest.approx(0.5, abs=1e-6)
    assert w.judge(1.1, [(0, 0, 0), (0.0, -1.9, 0.0)]) == []       # the same pair: once
    assert w.stats()["min_separation_m"] == pytest.approx(0.1, abs=1e-6)
    assert w.stats()["min_separation_t_s"] == 1.1 and len(w.stats()["collisions"]) == 1


def test_one_clock_needs_one_physics_rate():
    said = []
    servers = [SitlServer(Plant(VehicleParams(), dt=dt), SitlOptions(offboard_local_port=0, offboard_remote=None,
                                                                     gcs_remote=None), log=said.append)
               for dt in (1e-3, 2e-3)]
    try:
        with pytest.raises(ValueError, match=r"one physics rate, got \[500.0, 1000.0\]"):
            Fleet(servers)
    finally:
        for s in servers:
            s.close()
