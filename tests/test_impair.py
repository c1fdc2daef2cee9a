"""The link impairment layer: its spec, its loss models against their analytic statistics, and
the proxy on real UDP sockets (delays bounded by the spec, swaps, copies, both directions)."""
import math
import random
import socket
import time

import pytest

from impair import ImpairmentError, ImpairmentProxy, parse_impairment
from impair.proxy import DirectionModel


def test_spec_items_and_directions():
    s = parse_impairment("loss=0.1,up:delay=5ms,jitter=10ms,down:dup=2%,seed=7")
    assert s.seed == 7
    assert s.up.loss == s.down.loss == 0.1
    assert s.up.delay_s == pytest.approx(0.005) and s.down.delay_s == 0.0
    assert s.up.jitter_s == s.down.jitter_s == pytest.approx(0.010)
    assert s.down.dup == pytest.approx(0.02) and s.up.dup == 0.0
    assert parse_impairment("").up.is_perfect()
    assert parse_impairment("delay=250us").up.delay_s == pytest.approx(250e-6)


@pytest.mark.parametrize("text, words", [
    ("side:loss=0.1", "direction"), ("delay=5", "duration"), ("loss=1.5", "outside 0..1"),
    ("loss=x", "probability"), ("wobble=1", "unknown key"), ("loss", "KEY=VALUE"),
    ("ge_p=0.1,loss=0.1", "two loss models"), ("burst=0.5,loss=0.1", "≥ 1"), ("up:seed=3", "both"),
    ("delay=-1ms", "≥ 0"), ("jitter=20s", "longer than 10 s"), ("burst=4", "needs a loss"),
    ("loss=0.9,burst=1", "not a Gilbert model"),
])
def test_bad_specs_name_the_item(text, words):
    with pytest.raises(ImpairmentError, match=words):
        parse_impairment(text)


def _draws(text: str, n: int, seed: int = 1) -> list[bool]:
    m = DirectionModel(parse_impairment(text).up, random.Random(seed))
    return [m.lost() for _ in range(n)]


def test_independent_loss_rate():
    n, p = 100_000, 0.1
    lost = sum(_draws(f"loss={p}", n))
    assert abs(lost / n - p) < 4.0 * math.sqrt(p * (1 - p) / n)


def test_gilbert_bursts_have_the_stationary_loss_and_mean_length():
    """loss=0.1,burst=5: the bad state lasts Geometric(r = 1/5) datagrams, mean 5, and the
    chain spends π_B = p/(p + r) = 0.1 of the time there."""
    n = 200_000
    lost = _draws("loss=0.1,burst=5", n)
    rate = sum(lost) / n
    bursts, run = [], 0
    for x in lost:
        if x:
            run += 1
        elif run:
            bursts.append(run)
            run = 0
    mean_len = sum(bursts) / len(bursts)
    # about 4 000 bursts: the mean of a geometric with sd ≈ 4.5 is known to ±0.3 (4σ)
    assert abs(mean_len - 5.0) < 0.3
    # loss is a sum over ~4 000 bursts of ~5: sd of the rate ≈ 0.1·√(1/4000 + ...) < 0.004
    assert abs(rate - 0.1) < 0.012
    # and independent loss at the same rate has far shorter runs (mean 1/(1 − 0.1) ≈ 1.11)
    ind = _draws("loss=0.1", n)
    runs = sum(1 for a, b in zip(ind, ind[1:]) if a and not b)
    assert sum(ind) / runs < 1.3


def test_full_gilbert_elliott_stationary_loss():
    spec = parse_impairment("ge_p=0.02,ge_r=0.2,ge_good=0.01,ge_bad=0.5").up
    pi_b = 0.02 / 0.22
    assert spec.mean_loss() == pytest.approx((1 - pi_b) * 0.01 + pi_b * 0.5)
    n = 200_000
    rate = sum(_draws("ge_p=0.02,ge_r=0.2,ge_good=0.01,ge_bad=0.5", n)) / n
    assert abs(rate - spec.mean_loss()) < 0.01


def test_every_delay_drawn_lies_in_delay_plus_jitter():
    m = DirectionModel(parse_impairment("delay=4ms,jitter=6ms").up, random.Random(9))
    delays = [d for _ in range(20_000) for d in m.fate()[0]]
    assert min(delays) >= 0.004 and max(delays) <= 0.010
    assert abs(sum(delays) / len(delays) - 0.007) < 4 * 0.006 / math.sqrt(12 * len(delays))


def test_same_seed_same_fates():
    a = DirectionModel(parse_impairment("loss=0.2,jitter=5ms,dup=0.1").up, random.Random(3))
    b = DirectionModel(parse_impairment("loss=0.2,jitter=5ms,dup=0.1").up, random.Random(3))
    assert [a.fate() for _ in range(500)] == [b.fate() for _ in range(500)]


class _Ends:
    """An 'autopilot' socket sending down through the proxy, and a 'controller' socket."""

    def __init__(self, text: str):
        self.ctrl = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.ctrl.bind(("127.0.0.1", 0))
        self.ap = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.ap.bind(("127.0.0.1", 0))
        self.proxy = ImpairmentProxy(parse_impairment(text), self.ctrl.getsockname())
        for s in (self.ctrl, self.ap):
            s.settimeout(0.5)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)   # bursts wait here unread

    def down(self, data: bytes) -> None:
        self.ap.sendto(data, ("127.0.0.1", self.proxy.listen_port))

    def collect(self, sock, n: int, timeout: float = 1.0) -> list[tuple[bytes, float]]:
        out, deadline = [], time.perf_counter() + timeout
        sock.settimeout(timeout if timeout > 0.0 else 0.0)
        while len(out) < n:
            try:
                data, _ = sock.recvfrom(2048)
            except (socket.timeout, BlockingIOError):
                if time.perf_counter() >= deadline:
                    break
                continue
            out.append((data, time.perf_counter()))
        return out

    def close(self):
        self.proxy.stop()
        self.ctrl.close()
        self.ap.close()


def test_delay_and_jitter_bound_every_datagram_both_ways():
    """delay=4ms,jitter=6ms: every datagram spends between 4 ms and 10 ms (plus the
    scheduler's slack) in the proxy, both ways; the replies find the autopilot."""
    e = _Ends("delay=4ms,jitter=6ms,seed=2")
    with e.proxy:
        sent, got = {}, []
        for i in range(60):
            sent[i] = time.perf_counter()
            e.down(i.to_bytes(4, "big"))
            until = time.perf_counter() + 0.001
            while time.perf_counter() < until:     # read as they arrive, stamped on arrival
                got += e.collect(e.ctrl, 60, timeout=0.0)
        got += e.collect(e.ctrl, 60 - len(got))
        assert len(got) == 60
        lat = [t - sent[int.from_bytes(d, "big")] for d, t in got]
        assert min(lat) >= 0.004              # never early: a hard property of the proxy
        # the upper edge (10 ms) is the model's (below); what the proxy adds on top is its
        # thread's scheduling, which a busy machine stretches: bounded loosely here
        assert max(lat) < 0.010 + 0.1
        order = [int.from_bytes(d, "big") for d, _ in got]
        assert order != sorted(order)          # 6 ms of jitter at 1 ms spacing: overtaking
        # up: the controller answers the proxy's address, the proxy forwards to the autopilot
        for i in range(20):
            e.ctrl.sendto(b"up%d" % i, e.proxy.b.getsockname())
        up = e.collect(e.ap, 20)
        assert sorted(d for d, _ in up) == sorted(b"up%d" % i for i in range(20))
    st = e.proxy.stats()
    assert st["down"]["received"] == st["down"]["sent"] == 60 and st["up"]["sent"] == 20
    assert 4.0 <= st["down"]["delay_ms_min"] <= st["down"]["delay_ms_mean"] <= st["down"]["delay_ms_max"]
    e.close()


def test_reorder_swaps_neighbours_and_dup_copies():
    e = _Ends("down:reorder=1")
    with e.proxy:
        for i in range(6):
            e.down(bytes([i]))
            time.sleep(0.003)
        got = [d[0] for d, _ in e.collect(e.ctrl, 6)]
    assert got == [1, 0, 3, 2, 5, 4]
    assert e.proxy.stats()["down"]["reordered"] == 3
    e.close()
    e = _Ends("down:dup=1")
    with e.proxy:
        for i in range(5):
            e.down(bytes([i]))
        got = sorted(d[0] for d, _ in e.collect(e.ctrl, 10))
    assert got == [0, 0, 1, 1, 2, 2, 3, 3, 4, 4]
    st = e.proxy.stats()["down"]
    assert st["duplicated"] == 5 and st["sent"] == 10
    e.close()


def test_loss_through_the_proxy_counts_what_it_drops():
    e = _Ends("down:loss=0.3,seed=5")
    with e.proxy:
        for i in range(400):
            e.down(i.to_bytes(2, "big"))
            if i % 50 == 0:
                time.sleep(0.002)
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:         # the proxy has judged all 400
            st = e.proxy.stats()["down"]
            if st["received"] == 400 and st["dropped"] + st["sent"] == 400:
                break
            time.sleep(0.01)
        got = e.collect(e.ctrl, st["sent"], timeout=2.0)
    st = e.proxy.stats()["down"]
    assert st["received"] == 400 and st["dropped"] + st["sent"] == 400 == st["dropped"] + len(got)
    assert abs(st["dropped"] / 400 - 0.3) < 4 * math.sqrt(0.3 * 0.7 / 400)
    e.close()
