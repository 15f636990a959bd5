"""The one place where frames are converted: ENU <-> NED and geodetic <-> local NED.

MAVLink's local frame is NED (x north, y east, z down). The paper and many users plan in
ENU (x east, y north, z up). Both conversions are their own inverse up to the swap of names:
``ned = (e_n, e_e, -e_u)`` reads the ENU vector ``(x=east, y=north, z=up)`` as
``(north=y, east=x, down=-z)``.

Yaw: NED yaw is measured from north, positive clockwise seen from above (towards east);
ENU yaw is measured from east, positive counter-clockwise (towards north). So
``yaw_ned = pi/2 - yaw_enu`` (wrapped to (-pi, pi]).

Geodetic conversions use WGS-84 through ECEF (exact, no flat-earth approximation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mavtraj.errors import InvalidInputError

__all__ = [
    "Geodetic",
    "enu_to_ned",
    "geodetic_to_ned",
    "ned_to_enu",
    "ned_to_geodetic",
    "wrap_pi",
    "yaw_enu_to_ned",
    "yaw_ned_to_enu",
]

WGS84_A_M = 6378137.0  # semi-major axis [m]
WGS84_F = 1.0 / 298.257223563  # flattening
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)  # first eccentricity squared


@dataclass(frozen=True, slots=True)
class Geodetic:
    """A WGS-84 position: latitude and longitude [deg], height above the ellipsoid [m]."""

    lat_deg: float
    lon_deg: float
    alt_m: float

    def __post_init__(self) -> None:
        for name in ("lat_deg", "lon_deg", "alt_m"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise InvalidInputError(f"Geodetic.{name} must be finite, got {v!r}")
        if not -90.0 <= self.lat_deg <= 90.0:
            raise InvalidInputError(f"Geodetic.lat_deg must be in [-90, 90], got {self.lat_deg!r}")
        if not -180.0 <= self.lon_deg <= 180.0:
            raise InvalidInputError(
                f"Geodetic.lon_deg must be in [-180, 180], got {self.lon_deg!r}"
            )


def _as_vec3(v: ArrayLike, name: str) -> NDArray[np.float64]:
    a = np.asarray(v, dtype=np.float64)
    if a.shape[-1:] != (3,):
        raise InvalidInputError(
            f"{name} must have 3 components on its last axis, got shape {a.shape}"
        )
    return a


def enu_to_ned(v: ArrayLike) -> NDArray[np.float64]:
    """ENU vector(s) ``(..., 3)`` = (east, north, up) -> NED ``(..., 3)`` = (north, east, down)."""
    a = _as_vec3(v, "enu_to_ned input")
    return np.stack([a[..., 1], a[..., 0], -a[..., 2]], axis=-1)


def ned_to_enu(v: ArrayLike) -> NDArray[np.float64]:
    """NED vector(s) ``(..., 3)`` = (north, east, down) -> ENU ``(..., 3)`` = (east, north, up)."""
    a = _as_vec3(v, "ned_to_enu input")
    return np.stack([a[..., 1], a[..., 0], -a[..., 2]], axis=-1)


def wrap_pi(angle_rad: float) -> float:
    """Wrap an angle to (-pi, pi] [rad]."""
    w = math.remainder(angle_rad, 2.0 * math.pi)
    return math.pi if w == -math.pi else w


def yaw_enu_to_ned(yaw_enu_rad: float) -> float:
    """ENU yaw (from east, CCW) [rad] -> NED yaw (from north, CW) [rad], in (-pi, pi]."""
    return wrap_pi(math.pi / 2.0 - yaw_enu_rad)


def yaw_ned_to_enu(yaw_ned_rad: float) -> float:
    """NED yaw (from north, CW) [rad] -> ENU yaw (from east, CCW) [rad], in (-pi, pi]."""
    return wrap_pi(math.pi / 2.0 - yaw_ned_rad)


def _geodetic_to_ecef(lat_rad: float, lon_rad: float, alt_m: float) -> NDArray[np.float64]:
    s, c = math.sin(lat_rad), math.cos(lat_rad)
    n = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * s * s)
    return np.array(
        [
            (n + alt_m) * c * math.cos(lon_rad),
            (n + alt_m) * c * math.sin(lon_rad),
            (n * (1.0 - WGS84_E2) + alt_m) * s,
        ]
    )


def _ecef_to_geodetic(x: float, y: float, z: float) -> tuple[float, float, float]:
    lon = math.atan2(y, x)
    p = math.hypot(x, y)
    lat = math.atan2(z, p * (1.0 - WGS84_E2))
    alt = 0.0
    for _ in range(10):  # converges to < 1e-12 rad in 3-4 iterations away from the poles
        s = math.sin(lat)
        n = WGS84_A_M / math.sqrt(1.0 - WGS84_E2 * s * s)
        alt = p / math.cos(lat) - n if p > 1e-6 else abs(z) - n * (1.0 - WGS84_E2)
        lat_new = math.atan2(z, p * (1.0 - WGS84_E2 * n / (n + alt)))
        if abs(lat_new - lat) < 1e-14:
            lat = lat_new
            break
        lat = lat_new
    return lat, lon, alt


def _ecef_to_ned_matrix(lat_rad: float, lon_rad: float) -> NDArray[np.float64]:
    sl, cl = math.sin(lat_rad), math.cos(lat_rad)
    so, co = math.sin(lon_rad), math.cos(lon_rad)
    return np.array(
        [
            [-sl * co, -sl * so, cl],
            [-so, co, 0.0],
            [-cl * co, -cl * so, -sl],
        ]
    )


def geodetic_to_ned(point: Geodetic, origin: Geodetic) -> NDArray[np.float64]:
    """Position of ``point`` in the local NED frame centred at ``origin`` [m], shape (3,)."""
    lat0, lon0 = math.radians(origin.lat_deg), math.radians(origin.lon_deg)
    e0 = _geodetic_to_ecef(lat0, lon0, origin.alt_m)
    e = _geodetic_to_ecef(math.radians(point.lat_deg), math.radians(point.lon_deg), point.alt_m)
    return _ecef_to_ned_matrix(lat0, lon0) @ (e - e0)


def ned_to_geodetic(ned_m: ArrayLike, origin: Geodetic) -> Geodetic:
    """The geodetic position of local NED point ``ned_m`` [m] about ``origin``."""
    v = _as_vec3(ned_m, "ned_m")
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise InvalidInputError(f"ned_m must be 3 finite numbers, got {v!r}")
    lat0, lon0 = math.radians(origin.lat_deg), math.radians(origin.lon_deg)
    e = _geodetic_to_ecef(lat0, lon0, origin.alt_m) + _ecef_to_ned_matrix(lat0, lon0).T @ v
    lat, lon, alt = _ecef_to_geodetic(float(e[0]), float(e[1]), float(e[2]))
    return Geodetic(math.degrees(lat), math.degrees(lon), alt)
