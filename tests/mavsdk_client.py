"""MAVSDK (PyPI ``mavsdk`` 4.x, the native binding: the C++ library in process through ctypes,
no mavsdk_server subprocess) as a ground station on the SITL's offboard link, for
tests/test_mavsdk.py: a Client with the plugins used, and a session that runs it in a fresh event
loop behind a Tap and checks that nothing of MAVSDK outlives it."""
import asyncio
import os
import socket
import time

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.geofence import GeofenceAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import StatusTextType, TelemetryAsync

from sitl_helpers import Tap, mavutil

MAV_RESULT_ACCEPTED = mavutil.mavlink.MAV_RESULT_ACCEPTED
STEP = 5.0                                   # seconds: the timeout of any one await


def wait(aw, timeout: float = STEP):
    return asyncio.wait_for(aw, timeout)


def native_threads() -> int:
    """Threads of this process, native ones included (MAVSDK's io and callback threads)."""
    return len(os.listdir("/proc/self/task"))


class Client:
    """MAVSDK as a ground station listening on ``port``; the plugins this module uses. Leaving the
    ``async with`` destroys the plugins, then the Mavsdk instance (its threads and its socket)."""

    def __init__(self, port: int):
        self.port = port

    async def __aenter__(self):
        cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        self.mavsdk = Mavsdk(cfg)
        self.plugins = []
        try:
            await wait(self.mavsdk.add_any_connection(f"udpin://127.0.0.1:{self.port}"))
            self.system = await wait(self.mavsdk.first_autopilot(timeout_s=STEP), STEP + 1)
            assert self.system is not None, "MAVSDK found no autopilot"
            for name, cls in (("param", ParamAsync), ("telemetry", TelemetryAsync),
                              ("action", ActionAsync), ("offboard", OffboardAsync),
                              ("geofence", GeofenceAsync)):
                setattr(self, name, cls(self.system))
                self.plugins.append(getattr(self, name))
            self.texts = []                  # every STATUSTEXT of the session, as MAVSDK got it
            self._texts = asyncio.create_task(self._collect_texts())
        except BaseException:
            await self.__aexit__()
            raise
        return self

    async def _collect_texts(self):
        async for text in self.telemetry.subscribe_status_text():
            self.texts.append((text.type, text.text))

    async def __aexit__(self, *exc):
        task = getattr(self, "_texts", None)
        if task is not None:
            task.cancel()
            await asyncio.gather(task, return_exceptions=True)
        for p in self.plugins:
            p.destroy()
        self.mavsdk.destroy()

    async def until(self, stream, cond, timeout: float = STEP):
        """The first value of a telemetry subscription that satisfies ``cond``."""
        async def first():
            async for v in stream:
                if cond(v):
                    return v
        try:
            return await wait(first(), timeout)
        finally:
            await stream.aclose()

    async def text(self, wanted: str, timeout: float = STEP) -> None:
        """Until the STATUSTEXT ``wanted`` has arrived (at any time in the session)."""
        async def seen():
            while all(t[1] != wanted for t in self.texts):
                await asyncio.sleep(0.005)
        await wait(seen(), timeout)

    async def sim_time(self) -> float:
        """The SITL's time of its latest sample [s] (ATTITUDE's time_boot_ms, as MAVSDK gives it)."""
        a = await self.until(self.telemetry.subscribe_attitude_euler(), lambda a: a.timestamp_us > 0)
        return a.timestamp_us / 1e6

    async def sim_sleep(self, seconds: float) -> None:
        """Wait until the SITL's clock has advanced ``seconds`` (not the wall's: a loaded
        machine runs the SITL slower than real time, and a wall wait would then see less)."""
        t0 = await self.sim_time()
        await self.until(self.telemetry.subscribe_attitude_euler(),
                         lambda a: a.timestamp_us / 1e6 >= t0 + seconds, 10.0 + 3.0 * seconds)


def session(sitl, body, timeout: float, expected_warnings=()):
    """Run ``body(client)`` against ``sitl`` in a fresh event loop, MAVSDK behind a Tap (which
    records its commands and the SITL's ACKs); afterwards MAVSDK's threads are gone and its port
    is free again (nothing of it outlives the test). A STATUSTEXT of severity WARNING or worse
    fails it, unless its text is one of ``expected_warnings`` (what the test provokes)."""
    threads0 = native_threads()
    tap = Tap(sitl)

    async def main():
        async with Client(tap.client_port) as client:
            result = await body(client)
            await asyncio.sleep(0.1)                 # the last STATUSTEXTs and ACKs
            warnings = [t for t in client.texts if t[0] >= StatusTextType.WARNING and t[1] not in expected_warnings]
            assert warnings == [], warnings          # nothing MAVSDK did drew a warning
            result["texts"] = [t[1] for t in client.texts]
            return result
    try:
        result = asyncio.run(asyncio.wait_for(main(), timeout))
    finally:
        tap.stop()
    deadline = time.monotonic() + 2.0
    while native_threads() > threads0 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert native_threads() <= threads0, "MAVSDK left threads running"
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", tap.client_port))   # MAVSDK's socket is closed
    # every command MAVSDK sent was answered, and accepted (as sets: a resend is no fault)
    print("MAVSDK sent", tap.sent_types, "commands", tap.commands)
    assert {c for c, _ in tap.commands} == {c for c, _ in tap.acks}, (tap.commands, tap.acks)
    assert all(r == MAV_RESULT_ACCEPTED for _, r in tap.acks), tap.acks
    result["commands"], result["ack_targets"] = tap.commands, tap.ack_targets
    result["sources"] = tap.sources
    return result


def assert_ordinary(stats):
    """MAVSDK's traffic is ordinary: nothing rejected, nothing counted as hostile."""
    c = stats["counters"]
    assert stats["rejected"] == 0, stats
    for kind in ("malformed", "bad_signature", "unknown_message", "wrong_target", "invalid_field",
                 "peer_refused"):
        assert c[kind] == 0, (kind, c)
    assert c["rx_messages"] > 0
    print("SITL counters over the MAVSDK session:", {k: v for k, v in c.items() if v})
