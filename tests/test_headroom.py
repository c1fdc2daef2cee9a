"""Issue 12: the yaw headroom. The law's thrust stops short of the maximum by what leaves the
mixer the yaw torque the reference needs (`yaw_headroom: reference`, law.md); checked against
the SITL's own mixer (not the law's arithmetic), and on `aggressive`, where it matters."""
import dataclasses
import math

import pytest

from gvac.apps import config
from gvac.apps.sim import simulate
from gvac.law.params import thrust_ceiling, vehicle_model
from sitl_plant.mixer import Mixer


def yaw_delivered(vehicle, thrust_n, yaw_nm):
    """The yaw torque [N·m] the SITL's mixer makes of (thrust, (0, 0, yaw)), from its rotors."""
    from flight_common.vehicle import YAW_SIGN
    rotors = Mixer(vehicle).mix(thrust_n, (0.0, 0.0, yaw_nm)).rotor_thrust_n
    return vehicle.yaw_moment_coeff_m * sum(s * t for s, t in zip(YAW_SIGN, rotors))


def test_thrust_ceiling_leaves_the_mixer_the_yaw_asked(vehicle):
    """Default vehicle: 0.1 N·m of yaw needs 16 N · 0.1/0.256 = 6.25 N of collective headroom,
    a ceiling of 25.75 N; at it the mixer delivers the whole 0.1 N·m, 1 N above it it cuts the
    yaw (0.25 N·m of yaw per N · 1 N = what 4 rotors × 0.25 N of headroom lose)."""
    m = vehicle_model(vehicle)
    assert thrust_ceiling(m, 0.1) == pytest.approx(32.0 - 16.0 * 0.1 / 0.256, abs=1e-12)
    assert thrust_ceiling(m, 0.0) == m.thrust_max_n
    assert thrust_ceiling(m, 5.0) == pytest.approx(16.0)        # capped at τ_max: half the range
    for tau in (0.03, 0.1, 0.2):
        top = thrust_ceiling(m, tau)
        assert yaw_delivered(vehicle, top, tau) == pytest.approx(tau, rel=1e-9)
        assert yaw_delivered(vehicle, top + 1.0, tau) == pytest.approx(tau - vehicle.yaw_moment_coeff_m, rel=1e-6)


@pytest.mark.slow
def test_yaw_headroom_wins_yaw_on_aggressive_and_changes_nothing_where_thrust_is_free(vehicle):
    """`aggressive` (the collective at its limit at each tilt peak): `tuned`'s yaw RMSE after
    10 s at most PID's (0.85 rad; 1.40 without the headroom) with roll and pitch within 10 %
    of the law without it; on `paper` and `mismatch` (the collective at its limit only in the
    climb from the ground, before the settling time) every channel within 1 % of it."""
    tuned = config.load("controller", "tuned")
    off = dataclasses.replace(tuned, yaw_headroom="none")
    pid = simulate(vehicle, config.load("controller", "pid"), config.load("scenario", "aggressive"))
    for name in ("aggressive", "paper", "mismatch"):
        scen = config.load("scenario", name)
        on = simulate(vehicle, tuned, scen).metrics["channels"]
        was = simulate(vehicle, off, scen).metrics["channels"]
        if name == "aggressive":
            assert on["yaw"]["rmse_after_settle"] <= pid.metrics["channels"]["yaw"]["rmse_after_settle"]
            assert was["yaw"]["rmse_after_settle"] > pid.metrics["channels"]["yaw"]["rmse_after_settle"]
            for c in ("roll", "pitch"):
                assert on[c]["rmse_after_settle"] <= 1.1 * was[c]["rmse_after_settle"], c
        else:
            for c in ("z", "roll", "pitch", "yaw"):
                assert on[c]["rmse_after_settle"] == pytest.approx(was[c]["rmse_after_settle"], rel=1e-2), (name, c)


@pytest.mark.parametrize("tilt, yaw_error", [(0.0, 0.001), (0.3, 0.3), (0.5, 0.3)])
def test_command_headroom_leaves_the_mixer_the_yaw_commanded_above_the_hover_thrust_of_the_tilt(vehicle, tilt,
                                                                                                  yaw_error):
    """`yaw_headroom: command` (tuned-ff), the altitude 2 m low (its thrust wants the maximum)
    and a yaw error: level and a small error, the mixer delivers the whole yaw torque the law
    commands at the thrust it commands (checked with the SITL's mixer); tilted by φ = θ = tilt
    and a yaw torque at its limit (its headroom, 16 N, would take the thrust below the weight),
    the thrust is W/(cos φ cos θ): the thrust that holds the altitude."""
    from flight_common.frames import euler_to_quat
    from flight_common.types import VehicleState
    from gvac.law.controller import QuadrotorController, Reference
    params = config.load("controller", "tuned-ff")
    assert params.yaw_headroom == "command"
    m = vehicle_model(vehicle)
    law = QuadrotorController(params, m)
    q = euler_to_quat(tilt, tilt, 0.0)
    ref = Reference(1.0, 0.0, (tilt, tilt, yaw_error), (0.0, 0.0, 0.0))
    for k in range(3):
        state = VehicleState(0.004 * k, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), q, (0.0, 0.0, 0.0))
        cmd, _ = law.update(state, ref)
    tau_z = cmd.torque_frd_nm[2]
    hover = m.mass_kg * m.gravity_mps2 / (math.cos(tilt) ** 2)
    assert abs(tau_z) > 0.02                                  # the law asks for yaw
    if tilt == 0.0:
        assert abs(tau_z) < m.torque_max_nm[2] * (m.thrust_max_n - hover) / 16.0     # the floor is free
        assert cmd.thrust_n < m.thrust_max_n - 1.0            # it left headroom …
        assert cmd.thrust_n == pytest.approx(thrust_ceiling(m, abs(tau_z)), rel=1e-12)    # … no more
        assert yaw_delivered(vehicle, cmd.thrust_n, tau_z) == pytest.approx(tau_z, rel=1e-9)    # … enough
    else:
        assert abs(tau_z) == pytest.approx(m.torque_max_nm[2])
        assert thrust_ceiling(m, abs(tau_z)) < hover < m.thrust_max_n   # the floor binds
        assert cmd.thrust_n == pytest.approx(hover, rel=1e-12)
