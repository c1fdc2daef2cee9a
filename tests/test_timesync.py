"""TIMESYNC estimates on made-up exchanges with known clocks and legs."""
import random

import pytest

from mavlink_bridge.timesync import TimeSync

MS = 1_000_000


class Clock:
    def __init__(self):
        self.ns = 10_000 * MS

    def __call__(self):
        return self.ns


def exchange(ts: TimeSync, clock: Clock, offset_ns: int, up_ns: int, down_ns: int, rate: float = 1.0):
    """One request: ``up_ns`` to the autopilot, whose clock reads ours·rate + offset, and
    ``down_ns`` back."""
    ts1 = ts.request()
    clock.ns += up_ns
    tc1 = int(clock.ns * rate) + offset_ns
    clock.ns += down_ns
    assert ts.reply(tc1, ts1)


def test_offset_from_the_shortest_exchange_and_delay_independent_of_the_split():
    """Legs up U(2, 12) ms, down U(1, 11) ms: the offset comes from the exchange with the
    shortest round trip, off by half its legs' difference; the total delay estimate of a
    sample (age + up leg) equals the true mean round trip whatever that error is."""
    clock, ts = Clock(), None
    ts = TimeSync(window=200, clock=clock)
    rng = random.Random(4)
    off = 123_456 * MS
    legs = []
    for _ in range(200):
        up, down = rng.randint(2 * MS, 12 * MS), rng.randint(1 * MS, 11 * MS)
        legs.append((up, down))
        exchange(ts, clock, off, up, down)
        clock.ns += 100 * MS
    best = min(legs, key=lambda x: x[0] + x[1])
    assert ts.offset_ns() == pytest.approx(off + (best[0] - best[1]) / 2, abs=1)
    # samples whose down leg is known: age = down + offset error
    err = ts.offset_ns() - off
    ages = []
    for up, down in legs:
        stamp_s = ((clock.ns + off) * 1e-9)          # the autopilot's time when it sent
        clock.ns += down
        ages.append(ts.age_s(stamp_s, clock.ns))
        assert ages[-1] == pytest.approx((down + err) * 1e-9, abs=1e-9)
    # each sample's estimated delay, age + up leg, against its true one, down + the mean true
    # up leg: they differ by nothing but the rounding of the stamps, whatever the offset error
    mean_up = sum(u for u, _ in legs) / len(legs) * 1e-9
    up = ts.up_leg_s()
    for (_, down), age in zip(legs, ages):
        assert age + up == pytest.approx(down * 1e-9 + mean_up, abs=1e-8)
    assert abs(err) > 1e5                     # a real offset error (legs differ), cancelled above
    assert ts.realtime and ts.ready


def test_lockstep_clock_is_noticed():
    """An autopilot clock running 10× ours (lockstep, fast): not real time, no age."""
    clock = Clock()
    ts = TimeSync(clock=clock)
    for _ in range(10):
        exchange(ts, clock, 0, MS, MS, rate=10.0)
        clock.ns += 100 * MS
    assert not ts.realtime
    assert ts.age_s(1.0, clock.ns) is None


def test_answers_to_no_request_are_counted_not_used():
    clock = Clock()
    ts = TimeSync(clock=clock)
    assert not ts.reply(5, 999)
    assert ts.foreign == 1 and ts.offset_ns() is None
    ts1 = ts.request()
    assert ts.reply(7 * MS, ts1) and not ts.reply(7 * MS, ts1)      # the same answer twice
    assert ts.foreign == 2 and ts.replies == 1


def test_a_clock_step_restarts_the_window():
    """The autopilot's clock slips 180 ms back (a real-time SITL that fell behind): the next
    exchange cannot agree with the old offset within its round trip, so the estimate follows
    at once instead of waiting for the old shortest exchange to leave the window."""
    clock = Clock()
    ts = TimeSync(clock=clock)
    for _ in range(20):
        exchange(ts, clock, 0, 2 * MS, 2 * MS)
        clock.ns += 100 * MS
    assert ts.offset_ns() == 0
    exchange(ts, clock, -180 * MS, 5 * MS, 3 * MS)
    assert ts.clock_steps == 1
    assert ts.offset_ns() == pytest.approx(-180 * MS + MS, abs=1)
    assert ts.realtime                       # one step is not a clock running at another rate
    exchange(ts, clock, -180 * MS, 9 * MS, 1 * MS)       # a slow one after it: no step
    assert ts.clock_steps == 1
