"""The article's scenario on the 6-DOF plant (issue 2 §6), in process."""
import dataclasses

import numpy as np
import pytest

from gvac.apps import config
from gvac.apps.metrics import LOG_COLUMNS
from gvac.law.params import ControllerParams
from gvac.apps.sim import simulate

COL = {n: i for i, n in enumerate(LOG_COLUMNS)}
CHANNELS = ("z", "roll", "pitch", "yaw")
Z_BOUND_M, ANGLE_BOUND_RAD = 1e-3, 5e-3
GUST_BOUND = 2e-2


@pytest.fixture(scope="module")
def paper_tuned(vehicle, tuned):
    return simulate(vehicle, tuned, config.load("scenario", "paper"))


def max_err_after(res, c, t0=10.0):
    t = res.log[:, COL["t"]]
    return float(np.max(np.abs(res.log[t >= t0, COL[f"err_{c}"]])))


def test_tuned_tracks_the_article_scenario_within_bounds(paper_tuned):
    assert max_err_after(paper_tuned, "z") <= Z_BOUND_M
    for c in ("roll", "pitch", "yaw"):
        assert max_err_after(paper_tuned, c) <= ANGLE_BOUND_RAD
    for c in CHANNELS:
        m = paper_tuned.metrics["channels"][c]
        assert m["rmse_last_third"] <= m["rmse_middle_third"], c
        assert m["max_abs_after_settle"] == pytest.approx(max_err_after(paper_tuned, c))


def test_metrics_have_the_documented_shape(paper_tuned):
    m = paper_tuned.metrics
    assert m["settle_after_s"] == 10 and m["sim_time_s"] == 30.0
    assert set(m["channels"]) == set(CHANNELS)
    for c in CHANNELS:
        assert set(m["channels"][c]) == {"rmse", "max_abs_after_settle", "rmse_after_settle",
                                         "rmse_middle_third", "rmse_last_third"}
        e = paper_tuned.log[paper_tuned.log[:, 0] >= 10.0, LOG_COLUMNS.index(f"err_{c}")]
        assert m["channels"][c]["rmse_after_settle"] == pytest.approx(float(np.sqrt(np.mean(e * e))))
    assert set(m["control"]) == {"thrust_max_N", "torque_max_Nm", "saturated_fraction"}
    assert 0.0 <= m["control"]["saturated_fraction"] < 0.05
    assert m["control"]["thrust_max_N"] <= 32.0 + 1e-9


def test_tuned_rejects_the_gusts(vehicle, tuned):
    scen = config.load("scenario", "gust")
    res = simulate(vehicle, tuned, scen)
    t = res.log[:, COL["t"]]
    quiet = t >= scen.settle_after_s
    for a, b in res.gust_windows:
        quiet &= ~((t >= a) & (t < b + scen.gust_margin_s))
    assert len(res.gust_windows) == 3 and quiet.sum() > 0.5 * (t >= 10).sum()
    for c in CHANNELS:
        assert np.max(np.abs(res.log[quiet, COL[f"err_{c}"]])) <= GUST_BOUND, c
    # and through the gusts themselves the vehicle stays under control
    for c in CHANNELS:
        assert np.max(np.abs(res.log[t >= 10, COL[f"err_{c}"]])) <= 0.05, c


def static_version(p: ControllerParams) -> ControllerParams:
    def chan(ch):
        return dataclasses.replace(ch, **{g: dataclasses.replace(getattr(ch, g), p1=0.0)
                                          for g in ("gain_v1", "gain_zeta1", "gain_v2", "gain_zeta2")})
    return dataclasses.replace(p, altitude=chan(p.altitude), roll=chan(p.roll), pitch=chan(p.pitch),
                               yaw=chan(p.yaw))


def test_static_gains_p1_zero_run_through_the_same_code(vehicle, tuned):
    static = static_version(tuned)
    assert static.roll.gain_v1.p1 == 0.0 and static.roll.gain_v1.k0 == tuned.roll.gain_v1.k0
    res = simulate(vehicle, static, config.load("scenario", "paper"))
    assert max_err_after(res, "z") <= Z_BOUND_M
    for c in ("roll", "pitch", "yaw"):
        assert max_err_after(res, c) <= ANGLE_BOUND_RAD


def test_paper_preset_does_not_track(vehicle):
    """Recorded behaviour (README, "The paper preset"): with the article's ω_n = 1 the
    filter lags α far beyond l1, the compensation cannot absorb it, and the attitude
    errors stay as large as the reference itself (0.5 rad) instead of converging. The
    flight stays finite: the thrust and torque limits hold it."""
    res = simulate(vehicle, config.load("controller", "paper"), config.load("scenario", "paper"))
    for c in ("roll", "pitch", "yaw"):
        assert max_err_after(res, c) > 0.3
    assert max_err_after(res, "z") > 0.1
    assert np.all(np.isfinite(res.log))
