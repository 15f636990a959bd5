"""Streaming accumulators for the replay's analyses (memory bounded, independent of log length).

* :class:`Quantiles`: error statistics (p50/p95/max) from a log-spaced histogram with 1 %
  relative bin width from 1e-4 to 1e5 (values below go to the first bin): quantiles are exact to
  1 % relative, max and mean exact.
* :class:`DragFit`: kd/m by least squares on the thrust-free part of the dynamics. The model is
  the paper's ``m dv/dt = T - kd v + m g`` with T along the body z axis b (a multirotor), so
  ``P (a - g) = -(kd/m) P v`` with ``P = I - b b^T`` removes the unknown thrust magnitude. Each
  pair (a, v) comes from velocity differences over at least ``min_dt_s``. The 95 % confidence
  interval is a delete-one-block jackknife over 2 s blocks (samples within a block are
  correlated, so the naive least-squares error would be far too small). Blocks are merged in
  pairs when there are more than 512, so memory stays flat.
* :class:`Decimator`: a bounded sample buffer for plots and per-segment plans: when full, every
  other sample is dropped and the stride doubles.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["Decimator", "DragFit", "Quantiles"]

_LOG_LO, _LOG_HI, _REL = math.log(1e-4), math.log(1e5), math.log(1.01)
_NBINS = int((_LOG_HI - _LOG_LO) / _REL) + 2


class Quantiles:
    __slots__ = ("bins", "max", "n", "total")

    def __init__(self) -> None:
        self.bins = np.zeros(_NBINS, dtype=np.int64)
        self.n = 0
        self.total = 0.0
        self.max = 0.0

    def add(self, x: float) -> None:
        if not math.isfinite(x):
            return
        x = abs(x)
        k = 0 if x <= 1e-4 else min(_NBINS - 1, int((math.log(x) - _LOG_LO) / _REL) + 1)
        self.bins[k] += 1
        self.n += 1
        self.total += x
        if x > self.max:
            self.max = x

    def quantile(self, q: float) -> float | None:
        if self.n == 0:
            return None
        rank = q * (self.n - 1)
        c = np.cumsum(self.bins)
        k = int(np.searchsorted(c, rank + 1, side="left"))
        if k == 0:
            return 0.0
        # the bin's geometric centre, capped by the exact max
        centre = math.exp(_LOG_LO + (k - 0.5) * _REL)
        return min(centre, self.max)

    def summary(self) -> dict[str, Any]:
        return {
            "samples": self.n,
            "p50": self.quantile(0.5),
            "p95": self.quantile(0.95),
            "max": self.max if self.n else None,
            "mean": self.total / self.n if self.n else None,
        }


def body_z_ned(roll: float, pitch: float, yaw: float) -> tuple[float, float, float]:
    """The body z axis (down through the vehicle, thrust opposite) in NED, ZYX Euler angles."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return (cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr)


class DragFit:
    """Streaming estimate of theta = kd/m [1/s]; see the module docstring."""

    BLOCK_S = 2.0
    MAX_BLOCKS = 512

    def __init__(self, gravity_m_s2: float = 9.81) -> None:
        self.g = gravity_m_s2
        self.blocks: list[list[float]] = []  # [sxy, sxx, syy, n, t_end]
        self.block_len = self.BLOCK_S
        self.samples = 0

    def add(
        self,
        t: float,
        a: tuple[float, float, float],
        v: tuple[float, float, float],
        b: tuple[float, float, float],
    ) -> None:
        ax, ay, az = a[0], a[1], a[2] - self.g
        db = ax * b[0] + ay * b[1] + az * b[2]
        yx, yy, yz = ax - db * b[0], ay - db * b[1], az - db * b[2]
        dv = v[0] * b[0] + v[1] * b[1] + v[2] * b[2]
        xx, xy, xz = v[0] - dv * b[0], v[1] - dv * b[1], v[2] - dv * b[2]
        sxy = xx * yx + xy * yy + xz * yz
        sxx = xx * xx + xy * xy + xz * xz
        syy = yx * yx + yy * yy + yz * yz
        if not (math.isfinite(sxy) and math.isfinite(sxx) and math.isfinite(syy)):
            return
        if not self.blocks or t > self.blocks[-1][4]:
            if len(self.blocks) >= self.MAX_BLOCKS:
                merged = []
                for i in range(0, len(self.blocks) - 1, 2):
                    p, q = self.blocks[i], self.blocks[i + 1]
                    merged.append([p[0] + q[0], p[1] + q[1], p[2] + q[2], p[3] + q[3], q[4]])
                if len(self.blocks) % 2:
                    merged.append(self.blocks[-1])
                self.blocks = merged
                self.block_len *= 2
            self.blocks.append([0.0, 0.0, 0.0, 0.0, t + self.block_len])
        blk = self.blocks[-1]
        blk[0] += sxy
        blk[1] += sxx
        blk[2] += syy
        blk[3] += 1
        self.samples += 1

    def result(self, mass_kg: float) -> dict[str, Any]:
        blocks = [b for b in self.blocks if b[3] > 0]
        sxy = sum(b[0] for b in blocks)
        sxx = sum(b[1] for b in blocks)
        n = sum(b[3] for b in blocks)
        out: dict[str, Any] = {
            "identifiable": False,
            "samples": int(n),
            "blocks": len(blocks),
            "kd_over_m_per_s": None,
            "ci95_per_s": None,
            "kd_kg_s": None,
            "mass_kg": mass_kg,
            "rms_cross_speed_m_s": math.sqrt(sxx / n) if n else None,
            "reason": "",
        }
        if n < 50 or len(blocks) < 5:
            out["reason"] = (
                f"too little airborne data with attitude ({int(n)} samples in {len(blocks)} "
                f"blocks of {self.BLOCK_S:g} s; need 50 samples and 5 blocks)"
            )
            return out
        rms = math.sqrt(sxx / n)
        if rms < 0.5:
            out["reason"] = (
                f"too little motion across the thrust axis (RMS {rms:.2f} m/s < 0.5 m/s): drag "
                "cannot be told apart from thrust"
            )
            return out
        theta = -sxy / sxx
        loo = []
        for b in blocks:
            rest = sxx - b[1]
            if rest > 0:
                loo.append(-(sxy - b[0]) / rest)
        k = len(loo)
        mean = sum(loo) / k
        var = (k - 1) / k * sum((x - mean) ** 2 for x in loo)
        half = 1.96 * math.sqrt(var)
        out.update(
            kd_over_m_per_s=theta,
            ci95_per_s=[theta - half, theta + half],
            kd_kg_s=theta * mass_kg,
        )
        if theta <= 0:
            out["reason"] = f"the estimate is not positive ({theta:.3g} 1/s): wind or model error"
        elif half > 0.5 * theta:
            out["reason"] = (
                f"the 95 % interval (+-{half:.3g} 1/s) is wider than half the estimate "
                f"({theta:.3g} 1/s)"
            )
        else:
            out["identifiable"] = True
            out["reason"] = "ok"
        return out


class Decimator:
    """At most ``cap`` rows: every ``stride``-th row offered; the stride doubles when full."""

    def __init__(self, cap: int = 20000) -> None:
        self.cap = cap
        self.rows: list[tuple[float, ...]] = []
        self.stride = 1
        self._k = 0

    def add(self, row: tuple[float, ...]) -> None:
        self._k += 1
        if (self._k - 1) % self.stride:
            return
        self.rows.append(row)
        if len(self.rows) >= self.cap:
            self.rows = self.rows[::2]
            self.stride *= 2
