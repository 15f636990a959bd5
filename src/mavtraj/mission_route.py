"""The autopilot's own mission as a mavtraj route in local NED (issue 11).

:func:`mission_to_route` turns the items downloaded by :mod:`mavtraj.link.mission` into the
waypoints (K, 3) and per-waypoint options of :func:`mavtraj.solver.solve_route`, in the
autopilot's local NED frame (x north, y east, z down [m], origin the autopilot's EKF origin:
the frame of LOCAL_POSITION_NED and of the setpoints mavtraj streams).

What is flown and how:

* ``MAV_CMD_NAV_WAYPOINT``: a waypoint the route passes through. ``param1`` (hold [s]) > 0
  makes it a stop (velocity zero) with that hold recorded in :attr:`MissionRoute.hold_s`;
  ``autocontinue`` 0 (common.xml: "autocontinue to next waypoint", 0 = do not) makes it a
  stop too, with a note (ArduPilot reports 1 for every item).
  ``param2``/``param3`` (acceptance / pass radius) and ``param4`` (yaw) are not used (the
  route passes exactly through the point; yaw is not planned) and are listed in
  :attr:`MissionRoute.notes` when set.
* ``MAV_CMD_NAV_TAKEOFF`` as the first flown item, with ``takeoff="climb"``: a vertical climb
  to its altitude above the route's start (lat/lon 0/0 or NaN mean "here", as both autopilots
  read them); its position when it gives one. Anywhere else, or with ``takeoff="refuse"``:
  unsupported.
* Everything else (LAND, RTL, LOITER_*, DO_*, CONDITION_*, ...) is **unsupported**: the
  mission is refused with every such item listed by seq and pymavlink command name. Nothing is
  skipped silently.
* ArduPilot's item 0 is home (``AP_Mission``: index 0 is read from the AHRS home,
  ``AP_Mission::read_cmd_from_storage``); it is not flown, and gives home's altitude when no
  HOME_POSITION is at hand.

Frames (MAV_FRAME): GLOBAL / GLOBAL_INT (altitude AMSL), GLOBAL_RELATIVE_ALT / _INT (altitude
above home), LOCAL_NED (x, y, z [m] in the local frame itself). Terrain-relative frames are
refused (the terrain height is unknown here), as are the other local and body frames.
Geodetic points are converted around GPS_GLOBAL_ORIGIN (the local frame's origin) with
:func:`mavtraj.frames.geodetic_to_ned` (WGS-84 through ECEF); without an origin, around
HOME_POSITION, whose local x/y/z places home in the local frame. Altitudes AMSL are used as the
ellipsoid height for both the point and the origin, so the geoid offset cancels to well under
a millimetre over a mission's extent.

Every waypoint must be above home's altitude (a plan stays above the ground; compared as
altitudes, not as NED down, which curves away from the tangent plane by d²/2R, 0.5 m at
2.5 km); a waypoint at or below it is refused with its seq named.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from mavtraj.errors import InvalidInputError
from mavtraj.frames import Geodetic, geodetic_to_ned
from mavtraj.link.mission import GeoPoint, MissionItem, frame_name

__all__ = [
    "MissionProblem",
    "MissionRefusedError",
    "MissionRoute",
    "fetch_mission",
    "mission_to_route",
    "route_toml",
]

NAV_WAYPOINT = 16  # MAV_CMD_NAV_WAYPOINT
NAV_TAKEOFF = 22  # MAV_CMD_NAV_TAKEOFF
_ABS_FRAMES = {0, 5}  # MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_INT: altitude AMSL
_REL_FRAMES = {3, 6}  # MAV_FRAME_GLOBAL_RELATIVE_ALT(_INT): altitude above home
_TERRAIN_FRAMES = {10, 11}
_LOCAL_NED = 1
_DUPLICATE_M = 1e-3  # consecutive points closer than this are one waypoint [m]

Autopilot = Literal["px4", "ardupilot"]


@dataclass(frozen=True, slots=True)
class MissionProblem:
    """Why one item cannot be flown: its seq, pymavlink command name and the reason."""

    seq: int
    command: str
    reason: str

    def __str__(self) -> str:
        return f"item {self.seq} ({self.command}): {self.reason}"


class MissionRefusedError(InvalidInputError):
    """The mission has items mavtraj does not fly (listed in :attr:`problems`)."""

    def __init__(self, problems: Sequence[MissionProblem], total: int) -> None:
        self.problems = tuple(problems)
        lines = "; ".join(str(p) for p in self.problems)
        super().__init__(
            f"mission refused ({len(self.problems)} of {total} items cannot be flown): {lines}"
        )


@dataclass(frozen=True)
class MissionRoute:
    """A mission as route waypoints in the autopilot's local NED frame [m].

    ``waypoints_ned_m`` (K, 3) are the mission's points only (no start row); ``seqs[i]`` is
    the mission seq of row i; ``stop_at`` rows where the vehicle stops; ``hold_s`` {row: hold
    [s]} (from NAV_WAYPOINT param1); ``climb_from_start``: row 0 is a takeoff climb whose
    horizontal position is the start's (filled in by :meth:`route_from`). ``origin``: the
    geodetic point local NED (0, 0, 0) stands for (AMSL); ``home_ned_m``: home in local NED.
    """

    waypoints_ned_m: NDArray[np.float64]
    seqs: tuple[int, ...]
    stop_at: tuple[int, ...] = ()
    hold_s: dict[int, float] = field(default_factory=dict)
    climb_from_start: bool = False
    origin: Geodetic | None = None
    origin_source: str = ""
    home_ned_m: tuple[float, float, float] | None = None
    notes: tuple[str, ...] = ()

    def route_from(
        self, start_ned_m: Sequence[float]
    ) -> tuple[NDArray[np.float64], tuple[int, ...], dict[int, float]]:
        """(waypoints (K', 3) with ``start_ned_m`` as row 0, stop_at, hold_s) for
        :func:`~mavtraj.solver.solve_route` (indices shifted to the returned rows).

        A first waypoint within 1 mm of the start is merged into the start.
        """
        start = np.asarray(start_ned_m, dtype=np.float64)
        if start.shape != (3,) or not np.all(np.isfinite(start)):
            raise InvalidInputError(
                f"route start must be 3 finite numbers [m], got {start_ned_m!r}"
            )
        wp = self.waypoints_ned_m.copy()
        keep = list(range(wp.shape[0]))
        if self.climb_from_start:
            wp[0, :2] = start[:2]
            if start[2] <= wp[0, 2] + _DUPLICATE_M:
                keep.remove(0)  # already higher than the takeoff altitude (PX4 says so too)
        if keep and np.linalg.norm(wp[keep[0]] - start) < _DUPLICATE_M:
            keep.pop(0)  # the first waypoint is where the vehicle is
        if not keep:
            raise InvalidInputError("the mission's only waypoint is where the vehicle is")
        new_row = {old: i + 1 for i, old in enumerate(keep)}
        rows = np.vstack([start[None, :], wp[keep]])
        stops = tuple(new_row[i] for i in self.stop_at if i in new_row)
        holds = {new_row[i]: h for i, h in self.hold_s.items() if i in new_row}
        return rows, stops, holds

    def row_seqs(self, start_ned_m: Sequence[float]) -> list[int | None]:
        """The mission seq of each row :meth:`route_from` returns (None for the start)."""
        rows, _, _ = self.route_from(start_ned_m)
        seqs: list[int | None] = [None]
        dropped = self.waypoints_ned_m.shape[0] - (rows.shape[0] - 1)
        seqs += list(self.seqs[dropped:])
        return seqs

    def solve_kwargs(self, start_ned_m: Sequence[float]) -> dict[str, Any]:
        """Keyword arguments for ``solve_route(**kw, vehicle=..., limits...)`` from the start."""
        rows, stops, _ = self.route_from(start_ned_m)
        return {"waypoints_m": rows, "stop_at": stops}


def _anchor_origin(
    origin: GeoPoint | Geodetic | None, home: GeoPoint | None
) -> tuple[Geodetic, tuple[float, float, float], str]:
    """(geodetic point, its local NED position [m], source name)."""
    if origin is not None:
        if isinstance(origin, GeoPoint):
            return (
                Geodetic(origin.lat_deg, origin.lon_deg, origin.alt_amsl_m),
                (0, 0, 0),
                ("GPS_GLOBAL_ORIGIN"),
            )
        return origin, (0.0, 0.0, 0.0), "origin"
    if home is not None and home.local_ned_m is not None:
        return (
            Geodetic(home.lat_deg, home.lon_deg, home.alt_amsl_m),
            home.local_ned_m,
            ("HOME_POSITION"),
        )
    raise InvalidInputError(
        "no geodetic origin: the autopilot sent neither GPS_GLOBAL_ORIGIN nor HOME_POSITION "
        "(does it have a position estimate?)"
    )


def _finite(*vals: float) -> bool:
    return all(math.isfinite(v) for v in vals)


def mission_to_route(
    items: Sequence[MissionItem],
    *,
    autopilot: Autopilot,
    origin: GeoPoint | Geodetic | None = None,
    home: GeoPoint | None = None,
    takeoff: Literal["climb", "refuse"] = "climb",
) -> MissionRoute:
    """Convert downloaded mission ``items`` (seq order) into a :class:`MissionRoute`.

    ``autopilot``: ``"ardupilot"`` (item 0 is home) or ``"px4"``. ``origin``: the local
    frame's geodetic origin (GPS_GLOBAL_ORIGIN); ``home``: HOME_POSITION (home altitude for
    relative frames; the anchor when there is no origin). Raises
    :class:`MissionRefusedError` listing every item that cannot be flown, or
    :class:`~mavtraj.errors.InvalidInputError` for an empty mission or a missing anchor.
    """
    if autopilot not in ("px4", "ardupilot"):
        raise InvalidInputError(f"autopilot must be 'px4' or 'ardupilot', got {autopilot!r}")
    if takeoff not in ("climb", "refuse"):
        raise InvalidInputError(f"takeoff must be 'climb' or 'refuse', got {takeoff!r}")
    items = list(items)
    problems: list[MissionProblem] = []
    notes: list[str] = []
    for i, it in enumerate(items):
        if it.seq != i:
            raise InvalidInputError(f"mission items out of order: position {i} has seq {it.seq}")
        if it.mission_type != 0:
            raise InvalidInputError(
                f"item {it.seq} has mission_type {it.mission_type}, not MISSION"
            )
    body = items
    home_alt: float | None = home.alt_amsl_m if home is not None else None
    if autopilot == "ardupilot" and items:
        h = items[0]
        valid_home = _finite(h.x, h.y, h.z) and abs(h.x) <= 90.0 and abs(h.y) <= 180.0
        if h.frame in _ABS_FRAMES and valid_home:
            if home_alt is None:
                home_alt = h.z
            notes.append(
                f"item 0: home (ArduPilot), {h.x:.7f} {h.y:.7f} {h.z:.2f} m AMSL, not flown"
            )
        else:
            problems.append(
                MissionProblem(0, h.command_name, "ArduPilot's item 0 should be home (GLOBAL)")
            )
        body = items[1:]
    if not body:
        raise InvalidInputError("the mission is empty: no items to fly")
    geo, geo_ned, source = _anchor_origin(origin, home)
    geo_ned_v = np.asarray(geo_ned, dtype=np.float64)

    def to_ned(lat: float, lon: float, alt_amsl: float) -> NDArray[np.float64]:
        return geodetic_to_ned(Geodetic(lat, lon, alt_amsl), geo) + geo_ned_v

    home_ned: tuple[float, float, float] | None = None
    if home is not None:
        h_ned = to_ned(home.lat_deg, home.lon_deg, home.alt_amsl_m)
        home_ned = (float(h_ned[0]), float(h_ned[1]), float(h_ned[2]))
    elif home_alt is not None and autopilot == "ardupilot":
        h0 = items[0]
        h_ned = to_ned(h0.x, h0.y, h0.z)
        home_ned = (float(h_ned[0]), float(h_ned[1]), float(h_ned[2]))

    pts: list[NDArray[np.float64]] = []
    seqs: list[int] = []
    stops: list[int] = []
    holds: dict[int, float] = {}
    climb = False
    for it in body:
        name = it.command_name
        bad = len(problems)
        is_takeoff = it.command == NAV_TAKEOFF
        if is_takeoff and (takeoff == "refuse" or pts or climb):
            why = (
                "takeoff is refused (takeoff='refuse')"
                if takeoff == "refuse"
                else ("a takeoff is flown only as the mission's first item")
            )
            problems.append(MissionProblem(it.seq, name, why))
            continue
        if it.command not in (NAV_WAYPOINT, NAV_TAKEOFF):
            problems.append(
                MissionProblem(it.seq, name, "not supported: mavtraj flies NAV_WAYPOINT items only")
            )
            continue
        p1, p2, p3, p4 = it.params
        # NAV_TAKEOFF's params (pitch, -, -, yaw) are not used: NaN is fine there
        if not is_takeoff and not _finite(p1, p2, p3):
            problems.append(
                MissionProblem(it.seq, name, f"param1-3 must be finite, got {p1!r}, {p2!r}, {p3!r}")
            )
        hold = 0.0
        if not is_takeoff and math.isfinite(p1):
            if p1 < 0:
                problems.append(MissionProblem(it.seq, name, f"hold time param1 {p1!r} s < 0"))
            hold = p1
        no_position = is_takeoff and (
            (it.x == 0 and it.y == 0) or not (math.isfinite(it.x) and math.isfinite(it.y))
        )
        frame = it.frame
        if not math.isfinite(it.z):
            problems.append(MissionProblem(it.seq, name, f"altitude z {it.z!r} is not finite"))
        elif frame in _TERRAIN_FRAMES:
            problems.append(
                MissionProblem(it.seq, name, f"frame {frame_name(frame)} (terrain) not supported")
            )
        elif frame == _LOCAL_NED:
            if not no_position and not _finite(it.x, it.y):
                problems.append(MissionProblem(it.seq, name, f"x/y {it.x!r}, {it.y!r} not finite"))
        elif frame in _ABS_FRAMES or frame in _REL_FRAMES:
            if not no_position:
                if not _finite(it.x, it.y):
                    problems.append(
                        MissionProblem(it.seq, name, f"lat/lon {it.x!r}, {it.y!r} not finite")
                    )
                elif not -90.0 <= it.x <= 90.0:
                    problems.append(MissionProblem(it.seq, name, f"latitude {it.x!r} out of range"))
                elif not -180.0 <= it.y <= 180.0:
                    problems.append(
                        MissionProblem(it.seq, name, f"longitude {it.y!r} out of range")
                    )
                elif it.x == 0.0 and it.y == 0.0:
                    problems.append(
                        MissionProblem(it.seq, name, "lat/lon 0/0: a waypoint with no location")
                    )
            if frame in _REL_FRAMES and home_alt is None:
                problems.append(
                    MissionProblem(
                        it.seq,
                        name,
                        f"{frame_name(frame)} needs home's altitude (no HOME_POSITION)",
                    )
                )
        else:
            problems.append(
                MissionProblem(it.seq, name, f"frame {frame_name(frame)} not supported")
            )
        if len(problems) > bad:
            continue
        # position in local NED, and height above home [m] (None when home is unknown):
        # compared as altitudes, not NED down, which the earth's curvature bends away from
        # the tangent plane (0.5 m at 2.5 km)
        above_home: float | None = None
        if frame == _LOCAL_NED:
            ned = np.array([0.0 if no_position else it.x, 0.0 if no_position else it.y, it.z])
            if home_ned is not None:
                above_home = home_ned[2] - it.z
        else:
            alt = it.z + (home_alt if frame in _REL_FRAMES and home_alt is not None else 0.0)
            if home_alt is not None:
                above_home = alt - home_alt
            if no_position:
                ned = np.array([0.0, 0.0, float(to_ned(geo.lat_deg, geo.lon_deg, alt)[2])])
            else:
                ned = to_ned(it.x, it.y, alt)
        if above_home is not None and above_home <= 0.0:
            problems.append(
                MissionProblem(it.seq, name, f"{above_home:.2f} m above home: not above the ground")
            )
            continue
        if is_takeoff:
            climb = no_position
            notes.append(f"item {it.seq}: takeoff flown as a climb to {-ned[2]:.2f} m up (NED z)")
        elif any(math.isfinite(v) and v != 0.0 for v in (p2, p3)):
            notes.append(
                f"item {it.seq}: acceptance/pass radius {p2:g}/{p3:g} m not used (passed exactly)"
            )
        if not is_takeoff and math.isfinite(p4) and p4 != 0.0:
            notes.append(f"item {it.seq}: yaw {p4:g} deg not flown (yaw is not planned)")
        placeholder = climb and len(pts) == 1  # row 0's horizontal position comes later
        if pts and not placeholder and np.linalg.norm(ned - pts[-1]) < _DUPLICATE_M:
            notes.append(f"item {it.seq}: same point as item {seqs[-1]}, merged")
            row = len(pts) - 1
        else:
            pts.append(ned)
            seqs.append(it.seq)
            row = len(pts) - 1
        if hold > 0:
            if row not in stops:
                stops.append(row)
            holds[row] = holds.get(row, 0.0) + hold
        if it.autocontinue == 0 and not is_takeoff:
            # the autopilot would not go on by itself (MISSION_ITEM.autocontinue 0; ArduPilot
            # reports 1 everywhere): the route stops there, but does not wait
            if row not in stops:
                stops.append(row)
            notes.append(f"item {it.seq}: autocontinue 0, flown as a stop (no wait)")
    if problems:
        raise MissionRefusedError(problems, len(items))
    if not pts:
        raise InvalidInputError("the mission has no waypoints to fly")
    return MissionRoute(
        waypoints_ned_m=np.array(pts, dtype=np.float64),
        seqs=tuple(seqs),
        stop_at=tuple(stops),
        hold_s=holds,
        climb_from_start=climb,
        origin=geo if source != "HOME_POSITION" else None,
        origin_source=source,
        home_ned_m=home_ned,
        notes=tuple(notes),
    )


def route_toml(route: MissionRoute, start_ned_m: Sequence[float], name: str = "mission") -> str:
    """The route as a ``mavtraj plan --route`` file (frame ned, local positions [m])."""
    rows, stops, holds = route.route_from(start_ned_m)
    seq_of = route.row_seqs(start_ned_m)
    esc = name.replace("\\", "\\\\").replace('"', '\\"')
    out = [
        "# Downloaded from the autopilot by `mavtraj mission download`.",
        "# Local NED [m] about the autopilot's origin "
        + (
            f"({route.origin_source}: {route.origin.lat_deg:.7f}, {route.origin.lon_deg:.7f}, "
            f"{route.origin.alt_m:.3f} m AMSL)"
            if route.origin is not None
            else f"({route.origin_source})"
        )
        + "; waypoint 0 is the start.",
    ]
    out += [f"# {n}" for n in route.notes]
    out += ["", "[route]", f'name = "{esc}"', 'frame = "ned"', ""]
    for i, p in enumerate(rows):
        tag = "start" if i == 0 else f"mission item {seq_of[i]}"
        if i in holds:
            tag += f", hold {holds[i]:g} s (stops here; the hold itself is not in the plan)"
        out.append(f"[[waypoint]]  # {tag}")
        out.append(f"position_m = [{float(p[0])!r}, {float(p[1])!r}, {float(p[2])!r}]")
        if i in stops:
            out.append("stop = true")
    return "\n".join(out) + "\n"


def fetch_mission(
    link: Any, *, timeout_s: float = 20.0, anchors_timeout_s: float = 10.0
) -> tuple[list[MissionItem], GeoPoint | None, GeoPoint | None]:
    """(items, origin, home) from an identified link with a mission client
    (:meth:`mavtraj.link.mavlink_link.MavlinkLink.mission_client`): the stored mission, then
    GPS_GLOBAL_ORIGIN and HOME_POSITION (requested; None if they do not come within
    ``anchors_timeout_s`` [s]). Feed them to :func:`mission_to_route`. Raises
    :class:`~mavtraj.errors.LinkError` when the download fails.
    """
    items: list[MissionItem] = link.download_mission(timeout_s=timeout_s)
    client = link.mission_client()
    origin, home = client.wait_anchors(anchors_timeout_s)
    return items, origin, home
