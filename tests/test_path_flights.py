"""Paths over MAVLink: the offboard process flies a trajectory through the position loop
(gvac.offboard.references) as the in-process sim does, on both outputs and both personalities;
and the join that takes a path over from where a flying vehicle is."""
import json

import pytest

import gvac.common.config as config
from flight_common.types import FlatReference, VehicleState
from gvac.common.metrics import LOG_COLUMNS, read_log_csv
from gvac.common.scenario import trajectory_of
from gvac.offboard.references import FlightReference, JoinedPath, _fade
from gvac.sim.flight import simulate
from sitl_helpers import gvac

COL = {n: i for i, n in enumerate(LOG_COLUMNS)}
SHORT = "extends: figure8\nduration_s: 14.0\nsettle_after_s: 8.0\n"


def test_the_fade_is_a_rest_to_rest_7th_order_step_with_exact_derivatives():
    h = 1e-4
    for s in (0.05, 0.3, 0.5, 0.77, 0.95):
        f, fm, fp = _fade(s), _fade(s - h), _fade(s + h)
        for n in range(4):                    # each derivative the central difference of the one before
            assert f[n + 1] == pytest.approx((fp[n] - fm[n]) / (2 * h), rel=1e-6, abs=1e-6), (s, n)
    assert _fade(0.0)[:4] == (1.0, 0.0, 0.0, 0.0) and _fade(1.0) == (0.0,) * 5


class Still:
    duration_s = 10.0

    def at(self, t):
        return FlatReference((1.0, 2.0, -3.0), yaw_rad=0.5)


def test_a_joined_path_starts_where_the_vehicle_is_and_is_the_path_from_join_s():
    j = JoinedPath(Still(), (0.4, -0.2, 0.1), -0.3, 2.0)
    f0, f1, f2 = j.at(0.0), j.at(1.0), j.at(2.0)
    assert f0.p_ned_m == pytest.approx((1.4, 1.8, -2.9)) and f0.yaw_rad == pytest.approx(0.2)
    assert f0.v_ned_mps == (0.0, 0.0, 0.0) and f0.a_ned_mps2 == (0.0, 0.0, 0.0) and f0.j_ned_mps3 == (0.0, 0.0, 0.0)
    assert f1.p_ned_m == pytest.approx((1.2, 1.9, -2.95))                # half way at half the time
    # the velocity mid-join: d · (−S'(½)) / join_s with S'(½) = 140/64
    assert f1.v_ned_mps[0] == pytest.approx(-0.4 * 140 / 64 / 2.0)
    assert f2 == Still().at(2.0)


def test_flight_reference_on_a_path_flies_the_position_loop_and_logs_the_path():
    scen = config.load("scenario", "figure8")
    vehicle = config.load("vehicle", "default")
    from gvac.law.params import vehicle_model
    ref = FlightReference(scen, config.load("controller", "tuned"), vehicle_model(vehicle))
    state = VehicleState(0.0, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    law = ref.law(state, 0.0)
    logged, path = ref.logged(0.0, law)
    assert logged is law and path == ref.path.at(0.0) and law.altitude_m == pytest.approx(2.0)
    article = FlightReference(config.load("scenario", "paper"), config.load("controller", "tuned"),
                              vehicle_model(vehicle))
    assert article.logged(1.0, None)[1] is None and article.law(state, 1.0) == article.ref_at(1.0)


def _flight_rmse(out) -> float:
    return json.loads((out / "metrics.json").read_text())["position"]["rmse_after_settle_m"]["3d"]


@pytest.mark.slow
@pytest.mark.parametrize("autopilot, output, controller", [
    ("px4", "torque", "tuned"), ("px4", "rates", "tuned-rates"), ("ardupilot", "rates", "tuned-ardupilot")])
def test_a_figure8_in_lockstep_is_the_in_process_flight(tmp_path, autopilot, output, controller):
    """The position figure of a lockstep flight is the in-process one within 10 % (issue 19);
    measured on the 30 s preset: 3.544e-3 / 3.540e-3 / 3.563e-3 m over the wire, the same to
    four digits in process."""
    scen = tmp_path / "f8.yaml"
    scen.write_text(SHORT)
    out = tmp_path / "o"
    r = gvac("fly", "--autopilot", autopilot, "--output", output, "--controller", controller, "--lockstep",
             "--scenario", str(scen), "--out", str(out), timeout=240)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    sc = config.load("scenario", str(scen))
    ref = simulate(config.load("vehicle", "default"), config.load("controller", controller), sc, output=output,
                   autopilot=autopilot).metrics["position"]["rmse_after_settle_m"]["3d"]
    wire = _flight_rmse(out)
    print(f"{autopilot} {output}: figure8 3-D RMSE over the wire {wire:.4e} m, in process {ref:.4e} m")
    assert abs(wire - ref) <= 0.1 * ref
    # the log's path columns are the path itself, evaluated here again at the log's times (after
    # the 3 s join: ArduPilot's take-off flow hands over in the hover, the path joined from there)
    log = read_log_csv(out / "log.csv")
    path = trajectory_of(sc)
    for row in log[log[:, COL["t"]] >= 3.0][::100]:
        p = path.at(row[COL["t"]]).p_ned_m
        assert [row[COL[c]] for c in ("ref_north_m", "ref_east_m", "ref_down_m")] == pytest.approx(p, abs=1e-8)


@pytest.mark.slow
@pytest.mark.parametrize("autopilot, output, controller, impair", [
    ("px4", "torque", "tuned", "loss=0.1,jitter=10ms,seed=3"),
    ("px4", "rates", "tuned-rates", "loss=0.1,jitter=10ms,seed=3"),
    ("ardupilot", "rates", "tuned-ardupilot", None)])
def test_a_figure8_in_real_time_is_within_twice_the_in_process_flight(tmp_path, autopilot, output, controller,
                                                                      impair):
    """In real time, PX4 through 10 % loss and 0–10 ms jitter each way; ArduPilot over its TCP
    link as it is (the impairment layer is a datagram proxy: TCP does not lose, it delays and
    resends, which the proxy does not model): the 3-D RMSE within 2 × the in-process twin's.
    Measured on a loaded 2-core machine: 3.79e-3 (torque), 3.79e-3 (rates), 3.46e-3 m
    (ArduPilot) against 3.41e-3, 3.40e-3, 3.43e-3 m in process (1.11 ×, 1.12 ×, 1.01 ×)."""
    scen = tmp_path / "f8.yaml"
    scen.write_text(SHORT)
    out = tmp_path / "o"
    link = ["--impair", impair] if impair else []
    r = gvac("fly", "--realtime", "--autopilot", autopilot, "--output", output, "--controller", controller,
             *link, "--scenario", str(scen), "--port", "0", "--out", str(out), timeout=300)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    ref = simulate(config.load("vehicle", "default"), config.load("controller", controller),
                   config.load("scenario", str(scen)), output=output,
                   autopilot=autopilot).metrics["position"]["rmse_after_settle_m"]["3d"]
    wire = _flight_rmse(out)
    print(f"{autopilot} {output} real time ({impair}): 3-D RMSE {wire:.4e} m, in process {ref:.4e} m")
    assert wire <= 2.0 * ref
