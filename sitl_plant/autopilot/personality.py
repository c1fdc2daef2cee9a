"""The SITL's personality: what makes the vehicle PX4 or ArduCopter on the wire, behind one
interface, so that the shared server (``server``, ``gcs``, ``streams``, ``commands``) never
asks which autopilot it is.

A personality gives: its links (the offboard link first), its commander (modes, arming,
failsafes), its onboard loops, its parameters, its intake (how setpoints decode), its
HEARTBEAT and AUTOPILOT_VERSION, its default stream rates, the ground-station messages, the
commands and the telemetry messages it answers or encodes beyond (or instead of) the shared
ones, and its answers to the events only one of them reacts to (a
peer's HEARTBEAT, a dropped setpoint, the SET_MODE message). ``Px4Personality`` (``px4``)
and ``ArduCopterPersonality`` (``arducopter``) implement it; ``server.PERSONALITIES`` names
them for ``SitlOptions.autopilot``.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Callable


class Personality(ABC):
    name: str = ""                         # SitlOptions.autopilot's value
    offboard_streams: dict = {}            # message id → default rate [Hz] on the offboard link
    gcs_streams: dict = {}                 # … and on the ground-station link
    mission_rules = None                   # missions.MissionRules: how its missions are numbered and kept

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_options(cls, options) -> "Personality":
        """The personality for these ``SitlOptions`` (a field of its own, e.g. PX4's version)."""
        return cls()

    @abstractmethod
    def links(self, options, ids: tuple, stamps: dict) -> list:
        """The personality's own endpoints, the offboard link first (``ids``: system id,
        component id, physics rate, signing key; ``stamps``: the shared signing table)."""

    @abstractmethod
    def commander(self, settings, hooks: dict):
        """The commander (``hooks``: now, where, text, announce)."""

    @abstractmethod
    def onboard(self, plant, gains, commander):
        """The loops that drive the mixer in each mode."""

    @abstractmethod
    def params(self, commander, onboard, system_id: int):
        """The parameter table, bound to what the vehicle flies with."""

    @abstractmethod
    def intake(self, counters, options, limits, commander):
        """The intake: which setpoint messages are taken and how they decode."""

    # ------------------------------------------------------------------ on the wire
    @abstractmethod
    def heartbeat(self, mav, commander):
        """The HEARTBEAT of the vehicle as it is now."""

    @abstractmethod
    def autopilot_version(self, mav):
        """AUTOPILOT_VERSION: capabilities, firmware version, uid."""

    @abstractmethod
    def set_mode_message(self, commander, msg) -> int:
        """The SET_MODE message's result (MAV_RESULT)."""

    def gcs_handlers(self) -> dict[str, Callable]:
        """Ground-station messages answered beyond the shared ones: kind → handler(protocols,
        link, msg) → bool (False: invalid, counted)."""
        return {}

    def telemetry_encoders(self, telemetry) -> dict[int, Callable]:
        """Messages it encodes beyond the shared ones, or in its own form: message id →
        encoder(mav) → message, or None when there is nothing to report."""
        return {}

    def command_handlers(self, server, link, msg) -> dict[int, Callable]:
        """Commands it answers beyond the shared ones, or in its own way: MAV_CMD →
        handler(params) → MAV_RESULT (``msg``: the COMMAND_LONG / COMMAND_INT)."""
        return {}

    def missions_ready(self, missions) -> None:
        """The mission protocol's lists exist (``missions.MissionProtocol``)."""

    def describe(self, links: list, options) -> str:
        """Where its links listen, for the start-up line."""
        return ""

    # ------------------------------------------------------------------ events
    def lockstep_now(self, commander) -> bool:
        """Whether a lockstep run waits for setpoints now."""
        return True

    def peer_heard(self, commander) -> None:
        """The offboard or ground link's peer sent a HEARTBEAT."""

    def setpoint_dropped(self, commander, msg) -> None:
        """A setpoint message was dropped as invalid."""
