"""The SITL's pacing on a fake clock: lockstep, real time, the late-sample bookkeeping and the
fall-back from lockstep to real time, with the server's own loop (``Pacer.run``) and intake,
and no sleep: the only wait, ``poll(timeout)``, lets the fake clock pass instead."""
import pytest

from flight_common.vehicle import VehicleParams
from mavlink_bridge.link import codec
from sitl_plant.autopilot.clock import LatencyHistogram, SampleBook
from sitl_plant.autopilot.commander import LAND, OFFBOARD
from sitl_plant.autopilot.server import SitlOptions, SitlServer
from sitl_plant.autopilot.streams import SAMPLE_ID
from sitl_plant.physics.plant import Plant

PHYS_HZ = 1000.0
SAMPLE_HZ = 250.0                 # the offboard process's request: one sample every 4 steps
BIN_MS = LatencyHistogram().bin_ms


class FakeClock:
    def __init__(self, t0: float = 100.0):
        self.t = t0

    def now(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        if dt > 0.0:
            self.t += dt


class ScriptedSitl(SitlServer):
    """The real server on a fake clock, with a scripted partner: ``answer(stamp_ms)`` is the
    delay [s] after which the setpoint answering that sample arrives (None: never). ``poll``
    delivers what is due within its timeout through the real intake, then lets the clock pass;
    ``stall`` (clock time, seconds) makes the process lose that long once, as if descheduled."""

    def __init__(self, clock: FakeClock, answer, lockstep: bool, stall=None, wait_s: float = 0.5):
        opts = SitlOptions(offboard_remote=None, offboard_local_port=0, gcs_remote=None,
                           lockstep=lockstep, lockstep_wait_s=wait_s)
        super().__init__(Plant(VehicleParams()), opts, log=lambda *a, **k: None, clock=clock)
        self.links[0].schedule.set_rate(SAMPLE_ID, SAMPLE_HZ, 0)
        self.answer, self.stall, self.pending = answer, stall, []
        self.mav = codec(255, 190)
        self.polls = 0
        self.sent: list[int] = []
        self.texts: list[str] = []
        self.statustext = lambda sev, text: self.texts.append(text)
        self.commander.armed, self.commander.mode = True, OFFBOARD    # samples count from the start

    def send_streams(self) -> bool:
        sampled = super().send_streams()
        if sampled:
            self.sent.append(self.samples.last_sample_ms)
        delay = self.answer(self.samples.last_sample_ms) if sampled else None
        if delay is not None:
            self.pending.append((self.clock.now() + delay, self.samples.last_sample_ms))
        return sampled

    def poll(self, timeout: float) -> None:
        self.polls += 1
        c = self.clock
        if self.stall is not None and c.now() >= self.stall[0]:
            c.t += self.stall[1]
            self.stall = None
        end = c.now() + max(0.0, timeout)
        for due, stamp in sorted(self.pending):
            if due > end:
                break
            c.t = max(c.t, due)
            self.pending.remove((due, stamp))
            sp = self.mav.set_attitude_target_encode(stamp, 1, 1, 128, [1, 0, 0, 0], 0.0, 0.0, 0.0, 0.0)
            self.on_datagram(self.links[0], sp.pack(self.mav), ("127.0.0.1", 9))
            return            # an answer ends the wait, as select() returns on input
        c.t = end


def fly(srv: ScriptedSitl, until_s: float) -> None:
    try:
        srv.pacer.run(lambda: srv.t >= until_s - 1e-9)
    finally:
        srv.close()


def test_lockstep_waits_for_each_answer_and_books_its_latency():
    clock = FakeClock()
    srv = ScriptedSitl(clock, answer=lambda stamp: 0.0003, lockstep=True)
    t_wall0 = clock.now()
    fly(srv, 1.0)
    n = int(1.0 * SAMPLE_HZ)                     # samples at 0, 4, …, 996 ms
    book = srv.samples
    assert book.cycles == n and book.late_or_missing == 0 and srv.count.lockstep_missed == 0
    # every answer 0.3 ms after its sample: the quantiles read that bin's upper edge
    assert book.latency.n == n and book.latency.max_ms == pytest.approx(0.3, abs=1e-9)
    assert book.latency.quantile(0.5) == pytest.approx(0.3, abs=BIN_MS + 1e-9)
    # lockstep: wall time is only what the partner took, 0.3 ms per sample (250 of them)
    assert clock.now() - t_wall0 == pytest.approx(n * 0.0003, abs=1e-9)
    assert srv.plant.steps == 1000 and srv.count.setpoints_applied == n


def test_a_late_answer_is_booked_late_with_its_stamp():
    """The answer to the sample of 400 ms comes after the next sample went out (lockstep
    waits for it; an answer to an older sample does not release the wait for a newer one)."""
    clock = FakeClock()
    srv = ScriptedSitl(clock, answer=lambda stamp: None if stamp == 400 else 0.0002, lockstep=True,
                       wait_s=10.0)
    srv.pacer.lockstep = False                   # real time, so the next sample goes out anyway
    fly(srv, 0.6)
    book = srv.samples
    assert book.late_stamps_ms == [400] and book.late_or_missing == 1
    assert book.cycles == len(srv.sent) - 1 - len(srv.pending) and len(srv.sent) >= 150


def test_a_silent_partner_puts_lockstep_in_real_time_after_the_wait_and_back():
    """Answered until 200 ms, silent until 400 ms of sim time have passed in real time, then
    answered again: the wait lasts ``lockstep_wait_s`` of clock time exactly (polls of 50 ms),
    then physics runs on the clock; the first answer to the latest sample resumes lockstep."""
    clock = FakeClock()

    def answer(stamp):
        return 0.0001 if stamp <= 200 or stamp >= 400 else None
    srv = ScriptedSitl(clock, answer=answer, lockstep=True, wait_s=0.5)
    waits = []
    srv.statustext = lambda sev, text: waits.append((text, clock.now(), srv.t))
    fly(srv, 0.8)
    fell, back = waits[0], waits[1]
    assert fell[0] == "Lockstep partner silent: running in real time"
    assert back[0] == "Lockstep partner back: lockstep resumed"
    assert srv.count.lockstep_missed == 1 and len(waits) == 2 and srv.pacer.fallbacks_in_flight == 1
    t_wait_start = 100.0 + 0.0001 * 51          # 51 answered samples (0 … 200 ms) took 0.1 ms each
    assert 0.5 <= fell[1] - t_wait_start <= 0.5 + 0.05 + 1e-9           # wait_s, within one poll
    assert fell[2] == pytest.approx(0.204, abs=1e-9)                   # time stood still meanwhile
    # real time until the sample of 400 ms: 196 ms of physics on 196 ms of clock (±1 step)
    assert back[1] - fell[1] == pytest.approx(0.196, abs=0.0015)
    assert back[2] == pytest.approx(0.400, abs=0.0015)


class DescheduledAfterSelect(ScriptedSitl):
    """The SITL loses 0.6 s just after its select() for sample 200's answer timed out: the
    answer (10 ms late) waits in the socket meanwhile."""

    def poll(self, timeout: float) -> None:
        if timeout > 0.0 and self.pacer.waiting_ms == 200 and not getattr(self, "held", False):
            self.held, self.polls = True, self.polls + 1
            self.clock.t += timeout + 0.6
            return
        super().poll(timeout)


def test_an_answer_that_arrived_while_the_sitl_itself_stalled_keeps_lockstep():
    """The wait measures the partner's silence: after 0.65 s of clock without a read, what is
    waiting in the socket is read before the SITL falls back to real time; it was the answer,
    so the run stays lockstep, none late."""
    clock = FakeClock()
    srv = DescheduledAfterSelect(clock, answer=lambda stamp: 0.01 if stamp == 200 else 0.0001,
                                 lockstep=True, wait_s=0.5)
    fly(srv, 0.4)
    assert srv.held and srv.count.lockstep_missed == 0 and not srv.pacer.degraded
    assert srv.samples.late_or_missing == 0 and srv.texts == []
    assert srv.samples.cycles == len(srv.sent) - len(srv.pending) and len(srv.sent) >= 100


class LandsAt200(ScriptedSitl):
    """The partner asks for a land at the 200 ms sample and answers no sample after it, as
    ``gvac offboard`` does once PX4 flies the landing."""

    def send_streams(self) -> bool:
        sampled = super().send_streams()
        if sampled and self.samples.last_sample_ms >= 200 and self.commander.mode != LAND:
            self.commander.mode, self.t_land = LAND, self.clock.now()
        return sampled


def test_while_px4_flies_the_landing_lockstep_does_not_wait_nor_warn():
    """Armed in AUTO.LAND no setpoint is used: the plant runs on the clock at once (0.4 s of
    physics on 0.4 s of clock, ±1 step), nothing is counted as a silent partner, nothing said;
    disarmed or in OFFBOARD, PX4's lockstep waits."""
    clock = FakeClock()
    srv = LandsAt200(clock, answer=lambda stamp: 0.0001 if stamp < 200 else None, lockstep=True, wait_s=0.5)
    fly(srv, 0.6)
    assert srv.count.lockstep_missed == 0 and srv.texts == [] and not srv.pacer.degraded
    assert srv.stats()["lockstep_fallbacks_in_flight"] == 0
    assert clock.now() - srv.t_land == pytest.approx(0.4, abs=0.0015)
    pers, c = srv.personality, srv.commander
    assert not pers.lockstep_now(c)
    c.mode = OFFBOARD
    assert pers.lockstep_now(c)
    c.armed, c.mode = False, LAND
    assert pers.lockstep_now(c)


def test_a_partner_never_seen_is_waited_for_without_falling_back():
    clock = FakeClock()
    srv = ScriptedSitl(clock, answer=lambda stamp: None, lockstep=True, wait_s=0.5)
    srv.pacer.lockstep_iteration()                    # the first sample goes out
    for _ in range(100):                              # 5 s of clock time
        srv.pacer.lockstep_iteration()
    srv.close()
    assert clock.now() - 100.0 == pytest.approx(5.0, abs=1e-9)
    assert srv.t == 0.0 and srv.count.lockstep_missed == 0 and not srv.pacer.degraded


def test_real_time_follows_the_clock_and_does_not_catch_up_after_a_stall():
    """1 kHz physics on the clock: 1000 steps in 1 s (±1); a 200 ms stall (more than 50 steps
    behind) is counted as one overrun and not caught up: 200 steps fewer."""
    clock = FakeClock()
    srv = ScriptedSitl(clock, answer=lambda stamp: None, lockstep=False)
    end = clock.now() + 1.0
    srv.pacer.run(lambda: clock.now() >= end)
    srv.close()
    assert abs(srv.plant.steps - 1000) <= 1 and srv.count.realtime_overruns == 0

    clock = FakeClock()
    srv = ScriptedSitl(clock, answer=lambda stamp: None, lockstep=False, stall=(100.3, 0.2))
    end = clock.now() + 1.0
    srv.pacer.run(lambda: clock.now() >= end)
    srv.close()
    assert srv.count.realtime_overruns == 1 and abs(srv.plant.steps - 800) <= 2


def test_a_short_stall_is_caught_up():
    """40 ms behind (under the 50-step limit): the steps are made up at once, no overrun."""
    clock = FakeClock()
    srv = ScriptedSitl(clock, answer=lambda stamp: None, lockstep=False, stall=(100.3, 0.04))
    end = clock.now() + 1.0
    srv.pacer.run(lambda: clock.now() >= end)
    srv.close()
    assert srv.count.realtime_overruns == 0 and abs(srv.plant.steps - 1000) <= 1


def test_no_busy_wait_without_spin_and_a_bounded_one_with_it():
    """spin_s = 0 (what gvac sitl sets at real-time priority): while waiting for an answer the
    loop only polls (50 ms each), it never reads in a loop; spin_s = 2 ms reads the offboard
    link until 2 ms of clock have passed (k · 61 µs < 2 ms: k = 0 … 32)."""
    clock = FakeClock()
    srv = ScriptedSitl(clock, answer=lambda stamp: None, lockstep=True)
    reads = []

    def read_one(link, sock=None):
        reads.append(clock.now())
        clock.t += 2.0 ** -14                      # each read costs 61 µs (binary-exact)
        return False
    srv.read_one = read_one
    srv.pacer.lockstep_iteration()                 # the sample: now waiting
    polls0 = srv.polls
    for _ in range(10):
        srv.pacer.lockstep_iteration()
    assert reads == [] and srv.polls - polls0 == 10
    srv.pacer.spin_s = 0.002
    clock.t = t0 = 128.0
    srv.pacer.lockstep_iteration()
    srv.close()
    assert len(reads) == 33 and reads[-1] - t0 == 32 * 2.0 ** -14      # the reads of 2 ms


def test_the_sample_book_times_answers_on_its_clock():
    clock = FakeClock()
    book = SampleBook(clock)
    book.sent(0, counting=True)
    clock.sleep(0.0042)
    book.answer(0, counting=True)
    book.sent(4, counting=True)
    book.sent(8, counting=True)                   # 4 never answered: late or missing
    clock.sleep(0.001)
    book.answer(8, counting=True)
    book.answer(8, counting=True)                 # a repeat books nothing
    book.sent(12, counting=False)                 # not counting (not armed in OFFBOARD)
    book.answer(12, counting=False)
    assert book.cycles == 2 and book.late_or_missing == 1 and book.late_stamps_ms == [4]
    assert book.latency.max_ms == pytest.approx(4.2, abs=1e-9)
    assert book.latency.quantile(0.0) == pytest.approx(1.0, abs=BIN_MS + 1e-9)


def test_a_partner_that_stops_after_the_disarm_draws_no_warning():
    """After the land and disarm the offboard process has finished: its silence is counted and
    lockstep falls back to real time as before, but no STATUSTEXT warns anyone."""
    clock = FakeClock()
    srv = ScriptedSitl(clock, answer=lambda stamp: 0.0001 if stamp <= 200 else None, lockstep=True, wait_s=0.5)
    srv.commander.armed = False
    texts = []
    srv.statustext = lambda sev, text: texts.append(text)
    fly(srv, 0.8)
    assert srv.count.lockstep_missed == 1 and texts == [] and srv.pacer.fallbacks_in_flight == 0
