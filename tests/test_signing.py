"""Issue 9: signing that holds. Our signature check verifies before it stores a timestamp,
every link of a vehicle shares one timestamp table, an unsigned HEARTBEAT does not redirect
the telemetry, and an attacker on another port during a signed real-time flight changes
nothing and receives nothing; the counters equal what it sent."""
import json
import socket
import subprocess
import sys
import time

import pytest

from mavlink_bridge.link import codec, setup_signing
from figures import HOVER_BOUND
from sitl_helpers import ROOT, Sitl, mavutil

m = mavutil.mavlink
KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))


def signer(key=KEY, sysid=255, compid=191, t_offset_s=0.0):
    mav = codec(sysid, compid)
    setup_signing(mav, key)
    mav.signing.timestamp += int(t_offset_s * 1e5)
    return mav


def receiver(table=None, plain_pymavlink=False):
    mav = codec(1, 1)
    if plain_pymavlink:                      # pymavlink's own check, as a negative control
        s = mav.signing
        s.secret_key, s.sign_outgoing = KEY, True
        s.allow_unsigned_callback = lambda _m, mid: mid == m.MAVLINK_MSG_ID_HEARTBEAT
    else:
        setup_signing(mav, KEY, stream_timestamps=table)
    return mav


def decoded(mav, data: bytes) -> list[str]:
    out = []
    for msg in mav.parse_buffer(data) or []:
        out.append(msg.get_type())
    return out


def test_a_forged_future_timestamp_does_not_lock_the_real_peer_out():
    """A frame signed with the wrong key and a timestamp an hour ahead: refused, and the real
    peer's next frame still passes. pymavlink's own check stores the forged timestamp before
    it verifies, so there the real peer is locked out (shown on the same bytes)."""
    forged = signer(OTHER_KEY, t_offset_s=3600).command_long_encode(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0)
    real = signer().command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    forged_bytes = forged.pack(signer(OTHER_KEY, t_offset_s=3600))
    real_bytes = real.pack(signer())
    ours = receiver()
    assert decoded(ours, forged_bytes) == ["BAD_DATA"]
    assert decoded(ours, real_bytes) == ["COMMAND_LONG"]
    theirs = receiver(plain_pymavlink=True)
    assert decoded(theirs, forged_bytes) == ["BAD_DATA"]
    assert decoded(theirs, real_bytes) == ["BAD_DATA"]        # the defect we do not have


def test_a_frame_captured_on_one_link_is_refused_on_the_other():
    table: dict = {}
    link_a, link_b = receiver(table), receiver(table)
    frame = signer().command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(signer())
    assert decoded(link_a, frame) == ["COMMAND_LONG"]
    assert decoded(link_b, frame) == ["BAD_DATA"]            # same stream, same timestamp: replay
    assert decoded(receiver({}), frame) == ["COMMAND_LONG"]  # a table of its own would take it


def test_our_own_frame_sent_back_is_refused():
    """A frame the vehicle itself signed (captured on its ground-station link, say) and sent
    back to it: a new stream to the timestamp table, but never a peer: refused."""
    own = signer(sysid=1, compid=1).heartbeat_encode(2, 12, 0, 0, 4).pack(signer(sysid=1, compid=1))
    assert decoded(receiver(), own) == ["HEARTBEAT"]             # heartbeats may pass unsigned…
    mav = receiver()
    msg = mav.parse_buffer(own)[0]
    assert not getattr(msg, "_signed", False)                    # …but not as signed: no peer
    cmd = signer(sysid=1, compid=1).command_long_encode(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0)
    assert decoded(receiver(), cmd.pack(signer(sysid=1, compid=1))) == ["BAD_DATA"]


@pytest.mark.slow
def test_an_attacker_during_a_signed_flight_changes_nothing(tmp_path):
    key = tmp_path / "key"
    key.write_text(KEY.hex())
    scen = tmp_path / "hover.yaml"
    scen.write_text("extends: hover\nduration_s: 10.0\nsettle_after_s: 6.0\n")
    with Sitl(tmp_path, "--signing-key", str(key), scenario="hover") as sitl:
        port = sitl.local_port()
        ctl = subprocess.Popen([sys.executable, "-m", "gvac", "offboard", "--connect", f"udpin:127.0.0.1:{sitl.port}",
                                "--signing-key", str(key), "--scenario", str(scen), "--out", str(tmp_path / "o")],
                               cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for line in ctl.stdout:
            if "flying the scenario" in line:
                break
        time.sleep(3.0)          # airborne (wall clock; real-time hover flights here: 3 cm below 1 m at 3 s)
        atk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        atk.bind(("127.0.0.1", 0))
        atk.setblocking(False)
        plain = codec(255, 191)                      # unsigned, posing as the controller
        wrong = signer(OTHER_KEY)                    # signed with another key
        old = signer(t_offset_s=-30)                 # genuine key, 30 s old: a replay
        sent = {"unsigned_heartbeat": 0, "wrong_heartbeat": 0, "bad_signature": 0}
        frames = []
        for mav, kind in ((plain, "unsigned"), (wrong, "wrong")):
            frames.append((mav.heartbeat_encode(m.MAV_TYPE_GCS, 8, 0, 0, 4).pack(mav), f"{kind}_heartbeat"))
            frames.append((mav.command_long_encode(1, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0).pack(mav), "bad_signature"))
            frames.append((mav.command_long_encode(1, 1, 176, 0, 1, 4, 6, 0, 0, 0, 0).pack(mav), "bad_signature"))
            frames.append((mav.set_actuator_control_target_encode(0, 0, 1, 1, [0, 0, 0, 0, 0, 0, 0, 0]).pack(mav),
                           "bad_signature"))
        frames.append((old.command_long_encode(1, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0).pack(old), "bad_signature"))
        frames.append((old.set_actuator_control_target_encode(0, 0, 1, 1, [0] * 8).pack(old), "bad_signature"))
        end = time.monotonic() + 2.0
        while time.monotonic() < end:
            for data, kind in frames:
                atk.sendto(data, ("127.0.0.1", port))
                sent[kind] += 1
            time.sleep(0.01)
        time.sleep(0.3)          # any answer to the last frames: 0.3 s is 75 telemetry periods
        received = 0
        while True:
            try:
                atk.recvfrom(65535)
                received += 1
            except BlockingIOError:
                break
        atk.close()
        out, err = ctl.communicate(timeout=60)
        stats = sitl.stop()
    assert ctl.returncode == 0, out + err
    c = stats["counters"]
    print(f"sent {sent}; SITL counted bad_signature {c['bad_signature']}, peer_refused {c['peer_refused']}; "
          f"attacker received {received} datagrams")
    assert received == 0
    assert c["bad_signature"] == sent["bad_signature"]
    assert c["peer_refused"] == sent["unsigned_heartbeat"] + sent["wrong_heartbeat"]
    # nothing applied: the controller saw OFFBOARD and armed throughout (it stops on leaving
    # OFFBOARD) and its hover has no error but the wire's rounding (tests/figures.py
    # HOVER_BOUND; was 1e-2 m / 2e-2 rad): one attacker's setpoint applied would show
    met = json.loads((tmp_path / "o" / "metrics.json").read_text())
    errs = {k: v["max_abs_after_settle"] for k, v in met["channels"].items()}
    print("hover under attack, max |e| after 6 s:", errs)
    assert max(errs.values()) <= HOVER_BOUND, errs
