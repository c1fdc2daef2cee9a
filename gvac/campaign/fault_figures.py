"""Per-fault figures of a batch, accumulated as it flies (no log kept): the numbers
``gvac.common.fault_metrics`` computes from a run's log, for every flight at once.

For each fault event of a flight (its start, and its end inside the run: ``fault_events``) and
channel: the pre-fault band (max |e| over [max(settle, t − 5 s), t), else the last second before
t, floored), the peak |e| from max(t, settle) to the next event, and the recovery time: from
there to the first sample after which |e| stays within twice the band up to the next event.
Row columns, ``NAME`` the event's kind (``payload``, ``payload_end``; a second event of one
kind ``rotor_loe#2``):

    fault:NAME:t_s, fault:NAME:peak_CH, fault:NAME:band_CH, fault:NAME:recovery_CH

``recovery`` is 0 if |e| never left the band, ``inf`` if it was outside at the window's end (it
never recovered: fault_metrics' None), NaN where the window has no sample.
"""
from __future__ import annotations

import math

import numpy as np

from gvac.law.controller import CHANNELS
from gvac.common.fault_metrics import BAND_FLOOR, BAND_WINDOW_S, fault_events


def event_names(faults, duration_s: float) -> list[tuple[float, str]]:
    """(t, name) of a flight's events, a repeated kind numbered ``kind#2``, …"""
    seen: dict = {}
    out = []
    for t0, kind in fault_events(faults, duration_s):
        seen[kind] = seen.get(kind, 0) + 1
        out.append((t0, kind if seen[kind] == 1 else f"{kind}#{seen[kind]}"))
    return out


class FaultFigures:
    """``observe(t, errs)`` at every control sample of ``simulate_batch``; ``columns()`` after."""

    def __init__(self, flights, settle_after_s: float):
        n = len(flights)
        self.settle = settle_after_s
        per = [event_names(f.scenario.faults, f.scenario.duration_s) for f in flights]
        self.names = list(dict.fromkeys(name for ev in per for _, name in ev))
        e = len(self.names)
        self.t0 = np.full((e, n), math.inf)
        for i, ev in enumerate(per):
            for t0, name in ev:
                self.t0[self.names.index(name), i] = t0
        t1 = np.full((e, n), math.inf)          # each event's window ends at the flight's next event
        for i, ev in enumerate(per):
            for (_, name), (t_next, _) in zip(ev, ev[1:]):
                t1[self.names.index(name), i] = t_next
        self.t1 = t1[:, None, :]
        self.start = np.maximum(self.t0, settle_after_s)[:, None, :]
        self.floor = np.array([BAND_FLOOR[c] for c in CHANNELS])[None, :, None]
        shape = (e, 4, n)
        self.pre, self.pre_fb = np.full(shape, -math.inf), np.full(shape, -math.inf)
        self.n_pre, self.n_fb = np.zeros((e, n), dtype=int), np.zeros((e, n), dtype=int)
        self.peak = np.full(shape, -math.inf)
        self.n_win = np.zeros((e, n), dtype=int)
        self.pending = np.zeros(shape, dtype=bool)
        self.ever_out = np.zeros(shape, dtype=bool)
        self.rec_t = np.full(shape, math.nan)

    def band(self) -> np.ndarray:
        """(events, 4, N): the pre-fault band as it stands (complete once an event's window opens)."""
        b = np.where((self.n_pre > 0)[:, None, :], self.pre,
                     np.where((self.n_fb > 0)[:, None, :], self.pre_fb, 0.0))
        return np.where(np.isnan(b), b, np.maximum(b, self.floor))

    def observe(self, t: float, errs: np.ndarray) -> None:
        if not self.names:
            return
        a = np.abs(errs[0:4])[None, :, :]
        in_pre = (t >= np.maximum(self.settle, self.t0 - BAND_WINDOW_S)) & (t < self.t0)
        in_fb = (t >= self.t0 - 1.0) & (t < self.t0)
        self.pre = np.where(in_pre[:, None, :], np.maximum(self.pre, a), self.pre)
        self.pre_fb = np.where(in_fb[:, None, :], np.maximum(self.pre_fb, a), self.pre_fb)
        self.n_pre += in_pre
        self.n_fb += in_fb
        active = (t >= self.start) & (t < self.t1)
        if not active.any():
            return
        self.n_win += active[:, 0, :]
        self.peak = np.where(active, np.maximum(self.peak, a), self.peak)
        out = a > 2.0 * self.band()
        back = active & ~out & self.pending
        self.rec_t = np.where(back, t, self.rec_t)
        self.pending = np.where(active, out, self.pending)
        self.ever_out |= active & out

    def columns(self) -> dict:
        """Row columns (lists of N floats, None where a flight has no such event)."""
        cols = {}
        band = self.band()
        for j, name in enumerate(self.names):
            has = np.isfinite(self.t0[j])
            cols[f"fault:{name}:t_s"] = [float(x) if h else None for x, h in zip(self.t0[j], has)]
            sampled = self.n_win[j] > 0
            for c, ch in enumerate(CHANNELS):
                rec = np.where(self.pending[j, c], math.inf,
                               np.where(self.ever_out[j, c], self.rec_t[j, c] - self.start[j, 0], 0.0))
                rec = np.where(sampled, rec, math.nan)
                peak = np.where(sampled, self.peak[j, c], math.nan)
                for key, v in (("peak", peak), ("band", band[j, c]), ("recovery", rec)):
                    cols[f"fault:{name}:{key}_{ch}"] = [float(x) if h else None for x, h in zip(v, has)]
        return cols
