"""N flights in one process, vectorized: ``sim.simulate`` for a batch of vehicles.

Each flight has its own vehicle, controller parameters, disturbances, noise, seed, mismatch
and latency (a ``Flight``); the batch shares the reference, the duration and the physics and
control rates. Step order at each physics step k (t = k·dt), as ``sim.simulate``: on a
control sample the sensors measure, the controllers compute from that sample and the
reference at t, the command is mixed (a pure function of it) and queued for t + latency;
rotor commands due by t go to the motors; the plant steps. Per-flight figures are
accumulated on the fly (no log is kept, except for the flights named in ``record``, whose
log has ``metrics.LOG_COLUMNS``).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from flight_common.vehicle import VehicleParams
from sitl_plant.physics.batch import BatchPlant

from gvac.law.batch import BatchCommand, BatchGvac, BatchStatus, quat_to_euler, wrap_pi
from gvac.law.batch_geometric import BatchGeometric
from gvac.law.batch_pid import BatchPid
from gvac.law.batch_predictor import BatchDelayPredictor
from gvac.law.baselines import GeometricParams, PidParams
from gvac.law.controller import CHANNELS
from gvac.law.params import ControllerParams, vehicle_model
from gvac.law.predictor import delay_setting
from gvac.common.scenario import ScenarioParams, reference_at
from gvac.sim.flight import steps_per_control

DIVERGED_M, DIVERGED_RAD = 1.0, 1.0


@dataclass(frozen=True)
class Flight:
    """One flight of a batch: ``vehicle`` is what the controller is told; the plant flies
    ``true_vehicle`` (default: ``vehicle`` scaled by the scenario's mismatch, as ``make_plant``)."""
    vehicle: VehicleParams
    controller: ControllerParams | PidParams | GeometricParams
    scenario: ScenarioParams
    true_vehicle: VehicleParams | None = None

    def plant_vehicle(self) -> VehicleParams:
        if self.true_vehicle is not None:
            return self.true_vehicle
        mm = self.scenario.mismatch
        return self.vehicle.scaled(mm.mass_scale, mm.inertia_scale)


@dataclass
class BatchResult:
    metrics: dict            # name → (N,) array (see ``METRIC_NAMES``)
    logs: dict               # flight index → log (rows × LOG_COLUMNS), for ``record``
    wall_time_s: float
    physics_steps: int


def metric_names() -> list[str]:
    out = []
    for c in CHANNELS:
        out += [f"rmse_{c}", f"rmse_full_{c}", f"max_abs_after_settle_{c}", f"peak_disturbed_{c}",
                f"saturated_fraction_{c}"]
    return out + ["saturated_fraction", "diverged"]


def _shared(flights: Sequence[Flight]) -> ScenarioParams:
    s0 = flights[0].scenario
    for f in flights:
        s = f.scenario
        if (s.duration_s, s.physics_rate_hz, s.control_rate_hz, s.reference, s.settle_after_s) != \
                (s0.duration_s, s0.physics_rate_hz, s0.control_rate_hz, s0.reference, s0.settle_after_s):
            raise ValueError("the flights of a batch share duration, rates, reference and settling time")
    return s0


def latency_steps(latency_s: float, dt: float) -> int:
    """Physics steps from a control sample to its command applied: the first d with
    d·dt ≥ latency − dt/2 (``sim.simulate``'s queue test)."""
    d = 0
    while d * dt < latency_s - 0.5 * dt:
        d += 1
    return d


def make_controller_batch(flights: Sequence[Flight], exact: bool = False):
    params = [f.controller for f in flights]
    models = [vehicle_model(f.vehicle) for f in flights]
    kinds = {type(p) for p in params}
    if len(kinds) != 1:
        raise ValueError("the flights of a batch fly one kind of controller")
    kind = kinds.pop()
    if kind is ControllerParams:
        return BatchGvac(params, models, exact=exact)
    if kind is PidParams:
        return BatchPid(params, models)
    if kind is GeometricParams:
        return BatchGeometric(params, models)
    raise ValueError(f"no batch version of the {kind.__name__} controller")


def horizon_of(f: Flight) -> float:
    """The delay-compensation horizon [s] ``sim.simulate`` uses for this flight."""
    setting = delay_setting(f.controller.delay_compensation)
    return f.scenario.latency_s if setting is None else setting


class _Group:
    """The flights of a batch that share one delay-compensation horizon: one batch controller
    (the state stamps it sees are shifted by the horizon) and, if the horizon is > 0, one
    batch predictor, as ``sim.simulate`` has per flight."""

    def __init__(self, flights, idx, horizon, exact):
        self.idx, self.horizon = idx, horizon
        self.ctrl = make_controller_batch([flights[i] for i in idx], exact)
        self.pred = (BatchDelayPredictor([vehicle_model(flights[i].vehicle) for i in idx])
                     if horizon > 0.0 else None)
        if self.pred is not None:          # sim.simulate: one horizon, capped, for all three uses
            self.horizon = self.pred.horizon(horizon)

    def update(self, stamp, t, p, v, q, w, ref, ref_params, rates_out, delivered):
        """As ``sim.simulate``'s control step; ``delivered`` (4, N of the batch): what the mixer
        made of each flight's previous command (GVAC is told it; the baselines are not)."""
        if len(self.idx) != p.shape[1]:
            p, v, q, w = (a[:, self.idx] for a in (p, v, q, w))
        kw = {}
        if isinstance(self.ctrl, BatchGvac):
            kw["delivered"] = None if delivered is None else delivered[:, self.idx]
        if self.pred is None:
            return self.ctrl.update(stamp, p, v, q, w, ref, rates_out=rates_out, **kw)
        stamp, p, v, q, w = self.pred.predict(stamp, p, v, q, w, self.horizon)
        cmd, st = self.ctrl.update(stamp, p, v, q, w, reference_at(ref_params, t + self.horizon),
                                   rates_out=rates_out, **kw)
        self.pred.record(t + self.horizon, cmd.thrust_n, cmd.torque_frd_nm)
        return cmd, st


def _merge(groups, parts, n):
    """One (BatchCommand, BatchStatus) over all flights from the groups' parts."""
    if len(parts) == 1:
        return parts[0]
    cmds = [c for c, _ in parts]
    sts = [s for _, s in parts]

    def scatter(arrays, lead):
        out = np.empty(lead + (n,), dtype=arrays[0].dtype)
        for g, a in zip(groups, arrays):
            out[..., g.idx] = a
        return out
    rates = None if cmds[0].rates_frd_radps is None else scatter([c.rates_frd_radps for c in cmds], (3,))
    cmd = BatchCommand(scatter([c.thrust_n for c in cmds], ()), scatter([c.torque_frd_nm for c in cmds], (3,)),
                       rates)
    fields = {f: scatter([getattr(s, f) for s in sts], (4,)) for f in BatchStatus._fields[2:-2]}
    cut = scatter([np.zeros((4, len(g.idx)), dtype=bool) if s.cut is None else s.cut
                   for g, s in zip(groups, sts)], (4,))
    return cmd, BatchStatus(sts[0].time_s, scatter([s.delta for s in sts], ()), **fields, cut=cut,
                            gaps_clamped=max(s.gaps_clamped for s in sts))


def _plant_of(flights: Sequence[Flight], dt: float) -> BatchPlant:
    """The flights' vehicles, each with its scenario's disturbances, noise, seed and faults."""
    return BatchPlant([f.plant_vehicle() for f in flights], dt=dt,
                      disturbances=[f.scenario.disturbances for f in flights],
                      noise=[f.scenario.noise for f in flights], seeds=[f.scenario.seed for f in flights],
                      faults=[f.scenario.faults for f in flights])


def simulate_batch(flights: Sequence[Flight], *, record: Sequence[int] = (),
                   exact: bool = False, observe=None) -> BatchResult:
    """Fly every flight to the end (torque output); figures per flight as ``bench`` names them.
    ``exact``: see ``BatchGvac``. ``observe(t, errs)``, if given, sees every control sample's
    tracking errors on the true state (errs[0:4]: z, roll, pitch, yaw; (8, N), as the log's)."""
    flights = list(flights)
    scen = _shared(flights)
    n = len(flights)
    phys_hz, ctrl_hz = scen.physics_rate_hz, scen.control_rate_hz
    ratio = steps_per_control(phys_hz, ctrl_hz)
    dt = 1.0 / phys_hz
    plant = _plant_of(flights, dt)
    horizons = np.array([horizon_of(f) for f in flights])
    groups = [_Group(flights, np.nonzero(horizons == h)[0], float(h), exact) for h in np.unique(horizons)]
    delay = np.array([latency_steps(f.scenario.latency_s, dt) for f in flights])
    same_delay = bool((delay == delay[0]).all())
    depth = int(delay.max()) // ratio + 2
    queue = np.zeros((depth, 5, n))          # rotor thrusts (4) and the saturated flag
    cols = np.arange(n)
    acc = _Accumulator(flights, plant, scen)
    record = list(record)
    logs: dict = {i: [] for i in record}
    n_steps = int(round(scen.duration_s * phys_hz))
    delivered = None
    wall0 = time.perf_counter()
    with np.errstate(all="ignore"):
        for k in range(n_steps):
            t = k * dt
            if k % ratio == 0:
                p, v, q, w = plant.measure()
                ref = reference_at(scen.reference, t)
                parts = [g.update(plant.t, t, p, v, q, w, ref, scen.reference, bool(record), delivered)
                         for g in groups]
                cmd, st = _merge(groups, parts, n)
                rotors, sat = plant.mix_rotors(cmd.thrust_n, cmd.torque_frd_nm)
                delivered = plant.rotor_wrench(rotors)           # sim.py: Plant.mix
                j = k // ratio                  # queued as mixed: mixing is a pure function
                queue[j % depth, :4] = rotors
                queue[j % depth, 4] = sat
                errs = acc.observe(t, ref, plant, st)
                if observe is not None:
                    observe(t, errs)
                for i in record:
                    logs[i].append(_log_row(i, t, ref, errs, cmd, st, plant.x))
            if same_delay:
                kd = k - int(delay[0])
                if kd >= 0 and kd % ratio == 0:
                    c = queue[(kd // ratio) % depth]
                    plant.command_rotors(c[:4].copy(), c[4] != 0.0)
            else:
                kd = k - delay
                due = (kd >= 0) & (kd % ratio == 0)
                if due.any():
                    c = queue[(np.maximum(kd, 0) // ratio) % depth, :, cols].T
                    plant.command_rotors(c[:4], c[4] != 0.0, mask=due)
            plant.step()
    wall = time.perf_counter() - wall0
    return BatchResult(acc.result(), {i: np.asarray(r, dtype=float) for i, r in logs.items()}, wall,
                       n_steps)


def _log_row(i, t, ref, errs, cmd, st, x) -> list[float]:
    refs = (ref.altitude_m, *ref.euler_rad)
    e = [float(errs[c, i]) for c in range(4)]
    states = [float(s) for s in errs[4:8, i]]
    row = [t, *refs, *states, *e, float(cmd.thrust_n[i]), *(float(x) for x in cmd.torque_frd_nm[:, i]),
           *(float(x) for x in cmd.rates_frd_radps[:, i])]
    for c in range(4):
        row += [float(a[c, i]) for a in (st.v1, st.v2, st.zeta1, st.zeta2, st.theta_hat, st.eps_hat)]
    row += [float(st.delta[i]), 1.0 if st.saturated[:, i].any() else 0.0]
    row += [1.0 if st.saturated[c, i] else 0.0 for c in range(4)]
    row += [1.0 if st.cut is not None and st.cut[c, i] else 0.0 for c in range(4)]
    row.append(float(st.gaps_clamped))
    row += [float(v) for v in x[0:6, i]]             # p_ned, v_ned: as metrics.log_row
    row += [math.nan] * 6                            # no path reference (as metrics.log_row)
    return row


class _Accumulator:
    """Per-flight figures from each control sample, on the true state (as the scalar log)."""

    def __init__(self, flights, plant, scen):
        n = len(flights)
        self.settle = scen.settle_after_s
        self.windows = []
        for f in flights:
            steps = [d for d in f.scenario.disturbances if d.kind == "step"]
            self.windows.append([(d.start_s, d.start_s + d.duration_s + f.scenario.gust_margin_s)
                                 for d in steps])
        n_win = max((len(w) for w in self.windows), default=0)
        self.win = [(np.array([w[j][0] if j < len(w) else math.inf for w in self.windows]),
                     np.array([w[j][1] if j < len(w) else -math.inf for w in self.windows]))
                    for j in range(n_win)]
        z = np.zeros((4, n))
        self.sq_settled, self.sq_full, self.max_settled = z.copy(), z.copy(), z.copy()
        self.peak = np.full((4, n), -math.inf)
        self.any_disturbed = np.zeros(n, dtype=bool)
        self.sat = z.copy()
        self.sat_any = np.zeros(n)
        self.n_settled = 0
        self.n_samples = 0
        self.diverged = np.zeros(n, dtype=bool)

    def observe(self, t, ref, plant, st) -> np.ndarray:
        x = plant.x
        r, p, y = quat_to_euler(x[6:10])
        alt = -x[2]
        e = np.stack((alt - ref.altitude_m, r - ref.euler_rad[0], p - ref.euler_rad[1],
                      wrap_pi(y - ref.euler_rad[2])))
        a = np.abs(e)
        self.n_samples += 1
        self.sq_full += e * e
        if t >= self.settle:
            self.n_settled += 1
            self.sq_settled += e * e
            self.max_settled = np.maximum(self.max_settled, a)
        if self.win:
            dist = np.zeros(plant.n, dtype=bool)
            for lo, hi in self.win:
                dist |= (t >= lo) & (t < hi)
            self.peak = np.where(dist, np.maximum(self.peak, a), self.peak)
            self.any_disturbed |= dist
        self.sat += st.saturated
        self.sat_any += st.saturated.any(axis=0)
        self.diverged |= ~np.isfinite(x).all(axis=0) | ~(a <= DIVERGED_RAD).all(axis=0)
        return np.vstack((e, alt, r, p, y))

    def result(self) -> dict:
        out = {}
        ns = max(self.n_settled, 1)
        for c, name in enumerate(CHANNELS):
            out[f"rmse_{name}"] = np.sqrt(self.sq_settled[c] / ns) if self.n_settled else np.full_like(self.sat_any, np.nan)
            out[f"rmse_full_{name}"] = np.sqrt(self.sq_full[c] / self.n_samples)
            out[f"max_abs_after_settle_{name}"] = (self.max_settled[c] if self.n_settled
                                                   else np.full_like(self.sat_any, np.nan))
            out[f"peak_disturbed_{name}"] = np.where(self.any_disturbed, self.peak[c], np.nan)
            out[f"saturated_fraction_{name}"] = self.sat[c] / self.n_samples
        out["saturated_fraction"] = self.sat_any / self.n_samples
        out["diverged"] = self.diverged.copy()
        return out
