"""Flying the stored mission (PX4 AUTO.MISSION, Copter AUTO), simplified.

:class:`MissionRunner` walks the mission items from the current one: a NAV_WAYPOINT is a
straight :class:`~sitl_mocks.navigation.Leg` at the cruise speed, reached when the moving
target has arrived and the vehicle is within the acceptance radius (item param2 if > 0,
else NAV_ACC_RAD / WPNAV_RADIUS), then held for param1 seconds; NAV_TAKEOFF climbs
vertically to the item's altitude; NAV_LOITER_TIME holds param1 s at its position;
NAV_LAND and NAV_RETURN_TO_LAUNCH are handed back to the personality (its LAND / RTL);
DO_CHANGE_SPEED sets the cruise speed; any other DO_/CONDITION_ item is passed over (a
STATUSTEXT names it); an item in a frame the mock cannot place (local frames) is skipped
with a STATUSTEXT. Each reached item sends MISSION_ITEM_REACHED and the next becomes
current (MISSION_CURRENT). After the last item the vehicle holds there, still in the
mission mode, as both autopilots do.

Altitude frames: GLOBAL(_INT) AMSL, GLOBAL_RELATIVE_ALT(_INT) above home,
GLOBAL_TERRAIN_ALT(_INT) above home too (the mock's terrain is flat at home altitude).
Latitude and longitude 0/0 mean "here" (ArduPilot's convention for takeoff/land items).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from sitl_mocks.mission import MissionItem
from sitl_mocks.navigation import Leg, LegLimits
from sitl_mocks.physics import Target, hold_target

if TYPE_CHECKING:
    from sitl_mocks.base import MockAutopilot

__all__ = ["MissionRunner", "item_goal_ned"]

CMD_WAYPOINT, CMD_LOITER_TIME, CMD_RTL, CMD_LAND, CMD_TAKEOFF = 16, 19, 20, 21, 22
CMD_CHANGE_SPEED = 178
_AMSL_FRAMES = {0, 5}
_RELATIVE_FRAMES = {3, 6, 10, 11}


def item_goal_ned(
    mock: MockAutopilot, item: MissionItem, here: tuple[float, float, float]
) -> tuple[float, float, float] | None:
    """The local NED goal [m] of a global-frame item; None for a frame the mock cannot place."""
    if item.frame in _AMSL_FRAMES:
        alt_amsl = item.z
    elif item.frame in _RELATIVE_FRAMES:
        alt_amsl = mock.home_alt_amsl_m() + item.z
    else:
        return None
    if item.x == 0 and item.y == 0:
        n, e = here[0], here[1]
        d = mock.local_ned(mock.options.home_lat_deg, mock.options.home_lon_deg, alt_amsl)[2]
    else:
        n, e, d = mock.local_ned(item.lat_deg, item.lon_deg, alt_amsl)
    return n, e, d


@dataclass
class RunnerEvent:
    """What the runner asks of the personality: ``"land"`` (at ``where``) or ``"rtl"``."""

    kind: str
    where: tuple[float, float, float] | None = None


class MissionRunner:
    """Flies mission items; the personality calls :meth:`step` each tick while in the mode."""

    def __init__(
        self,
        mock: MockAutopilot,
        limits: Callable[[], LegLimits],
        acceptance_m: Callable[[], float],
        goal_targets: bool = False,
    ) -> None:
        self.mock = mock
        self.limits = limits
        self.acceptance_m = acceptance_m
        #: True: hand the position controller the waypoint itself (position only; its own
        #: shaping limits speed and acceleration: the ArduPilot mock's AC_PosControl port);
        #: False: the leg's moving target with velocity/acceleration feed-forward
        self.goal_targets = goal_targets
        self.seq = -1
        self.leg: Leg | None = None
        self.hold_until_s: float | None = None
        self.hold_pos: tuple[float, float, float] | None = None
        self.finished = False
        self.speed_override_m_s: float | None = None
        self.last_goal: tuple[float, float, float] | None = None

    def start(self, seq: int) -> None:
        """Begin (or jump to) item ``seq``."""
        self.finished = False
        self.mock.mission.finished = False
        self._begin(seq)

    def _begin(self, seq: int) -> None:
        mission = self.mock.mission
        here = self.mock.hold_here()
        last_goal = self.leg.goal if self.leg is not None else here
        self.leg = None
        self.hold_until_s = None
        while True:
            item = mission.item(seq)
            if item is None:
                self._finish(last_goal)  # loiter at the last waypoint
                return
            self.seq = seq
            mission.set_current(seq, active=True)
            if item.command == CMD_CHANGE_SPEED:
                if item.param2 > 0:
                    self.speed_override_m_s = item.param2
                seq += 1
                continue
            if item.command in (CMD_WAYPOINT, CMD_TAKEOFF, CMD_LOITER_TIME, CMD_LAND, CMD_RTL):
                break
            self.mock.statustext(f"Mission item {seq}: command {item.command} passed over")
            seq += 1
        if item.command in (CMD_LAND, CMD_RTL):
            self.leg = None
            return
        goal = item_goal_ned(self.mock, item, here)
        if goal is None:
            self.mock.statustext(f"Mission item {seq}: frame {item.frame} not supported, skipped")
            self._begin(seq + 1)
            return
        if item.command == CMD_TAKEOFF:
            goal = (here[0], here[1], min(goal[2], here[2]))
        self.leg = Leg(here, goal)

    def _finish(self, here: tuple[float, float, float]) -> None:
        self.finished = True
        self.mock.mission.finished = True
        self.mock.mission.send_current()
        self.leg = None
        self.hold_pos = here

    def current_limits(self) -> LegLimits:
        """The leg limits now: the personality's, with a mission DO_CHANGE_SPEED applied."""
        lim = self.limits()
        if self.speed_override_m_s is not None:
            return dataclasses.replace(lim, speed_m_s=self.speed_override_m_s)
        return lim

    def step(self, dt_s: float) -> Target | RunnerEvent:
        mock = self.mock
        yaw = mock.sim.yaw_rad
        if self.finished:
            return hold_target(self.hold_pos or mock.hold_here(), yaw)
        item = mock.mission.item(self.seq)
        if item is None:
            self._finish(mock.hold_here())
            return hold_target(mock.hold_here(), yaw)
        if item.command == CMD_LAND:
            # lat/lon 0/0: land where the previous leg ended, not where the vehicle drifted
            goal = item_goal_ned(mock, item, self.last_goal or mock.hold_here())
            return RunnerEvent("land", goal)
        if item.command == CMD_RTL:
            return RunnerEvent("rtl")
        leg = self.leg
        if leg is None:
            self._begin(self.seq)
            return hold_target(mock.hold_here(), yaw)
        if self.hold_until_s is not None:
            if mock.sim_time_s() >= self.hold_until_s:
                self._begin(self.seq + 1)
            return hold_target(leg.goal, yaw)
        target = leg.step(dt_s, self.current_limits())
        here = mock.hold_here()
        dist = sum((here[i] - leg.goal[i]) ** 2 for i in range(3)) ** 0.5
        radius = (
            item.param2
            if item.command == CMD_WAYPOINT and item.param2 > 0
            else (self.acceptance_m())
        )
        if item.command == CMD_TAKEOFF:
            radius = min(radius, 0.5)
        if leg.done and dist <= radius:
            self.last_goal = leg.goal
            mock.mission.reached(self.seq)
            hold_s = item.param1 if item.command in (CMD_WAYPOINT, CMD_LOITER_TIME) else 0.0
            self.hold_until_s = mock.sim_time_s() + max(hold_s, 0.0)
        if self.goal_targets:
            return Target(leg.goal, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), yaw)
        return Target(
            target.position_ned_m, target.velocity_ned_m_s, target.acceleration_ned_m_s2, yaw
        )
