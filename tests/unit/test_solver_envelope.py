"""The autopilots' envelope in the solver: horizontal / climb / descent speed and horizontal /
up / down kinematic acceleration (vertical = along gravity), alongside speed, thrust, tilt.

Independent checks: peaks against dense samples of the trajectory, the cheapest feasible
duration against a dense scan of fixed-duration plans whose envelope is measured by dense
sampling (not by the solver's peak functions), and the messages of infeasible requests.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mavtraj.errors import InvalidInputError
from mavtraj.solver import AeroDrag, BoundaryState, Limits, Problem, Vehicle, solve
from mavtraj.solver._limits import LIMIT_NAMES, PEAK_METHODS

NED = (0.0, 0.0, 9.81)
ENU = (0.0, 0.0, -9.81)
QUAD = Vehicle(1.388, 0.08, 10.0, NED)  # the paper's Phantom 4 Pro, in MAVLink's NED
# A 10 m north, 5 m east, 5 m up hop from rest to rest (NED: up is -z)
HOP = (BoundaryState((0.0, 0.0, 0.0)), BoundaryState((10.0, 5.0, -5.0)))
HOP_DOWN = (BoundaryState((0.0, 0.0, 0.0)), BoundaryState((10.0, 5.0, 5.0)))
# PX4 defaults (MPC_XY_VEL_MAX, MPC_Z_VEL_MAX_UP/DN, MPC_ACC_HOR_MAX, MPC_ACC_UP/DOWN_MAX,
# MPC_TILTMAX_AIR), as in shared/data/conformance's parameter dump
PX4 = Limits(
    max_horizontal_speed_m_s=12.0,
    max_climb_speed_m_s=3.0,
    max_descent_speed_m_s=1.5,
    max_horizontal_acceleration_m_s2=5.0,
    max_up_acceleration_m_s2=4.0,
    max_down_acceleration_m_s2=3.0,
    max_tilt_deg=45.0,
)
NEW = [n for n in LIMIT_NAMES if n not in ("max_speed_m_s", "max_thrust_n", "max_tilt_deg")]


def _up(g: tuple[float, float, float]) -> np.ndarray:
    ga = np.asarray(g, float)
    return -ga / np.linalg.norm(ga)


def dense_envelope(traj, n: int = 20001) -> dict[str, float]:
    """Every limit's peak measured on n samples (independent of the peak functions)."""
    t = np.linspace(0.0, traj.duration_s, n)
    s = traj.sample(t)
    up = _up(traj.vehicle.gravity_m_s2)
    vu = s.velocity @ up
    au = s.acceleration @ up
    vh = np.linalg.norm(s.velocity - np.outer(vu, up), axis=1)
    ah = np.linalg.norm(s.acceleration - np.outer(au, up), axis=1)
    tu = s.thrust @ up
    tilt = np.degrees(np.arctan2(np.linalg.norm(s.thrust - np.outer(tu, up), axis=1), tu))
    return {
        "max_speed_m_s": float(np.linalg.norm(s.velocity, axis=1).max()),
        "max_thrust_n": float(np.linalg.norm(s.thrust, axis=1).max()),
        "max_tilt_deg": float(tilt.max()),
        "max_horizontal_speed_m_s": float(vh.max()),
        "max_climb_speed_m_s": float(vu.max()),
        "max_descent_speed_m_s": float((-vu).max()),
        "max_horizontal_acceleration_m_s2": float(ah.max()),
        "max_up_acceleration_m_s2": float(au.max()),
        "max_down_acceleration_m_s2": float((-au).max()),
    }


PEAK_CASES = {
    # (start, goal, vehicle, duration)
    "ned hop, poly basis": (*HOP, QUAD, 3.0),
    "enu case 1, moving ends": (
        BoundaryState((-1.5, 0.0, 1.0), (1.0, 0.0, -1.0)),
        BoundaryState((10.0, 2.0, 5.0), (0.0, 2.0, 0.0)),
        Vehicle(1.388, 0.08, 10.0, ENU),
        2.6,
    ),
    "no drag": (*HOP, Vehicle(1.388, 0.0, 10.0, NED), 2.0),
    "exp basis, Q = 20": (
        BoundaryState((0.0, 0.0, 0.0), (3.0, -1.0, 2.0)),
        BoundaryState((40.0, 10.0, -30.0), (0.0, 1.0, -1.0)),
        Vehicle(2.0, 4.0, 10.0, NED),
        10.0,
    ),
    "tilted gravity, wind": (
        BoundaryState((0.0, 0.0, 0.0), (1.0, 2.0, 0.5)),
        BoundaryState((5.0, -3.0, 4.0), (-1.0, 0.0, 0.0)),
        Vehicle(3.0, 0.5, 5.0, (2.0, -3.0, 8.0), wind_m_s=(3.0, 1.0, 0.0)),
        4.0,
    ),
    "descending, climb never positive": (
        BoundaryState((0.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
        BoundaryState((2.0, 0.0, 20.0), (0.0, 0.0, 1.0)),
        Vehicle(1.0, 0.1, 1.0, NED),
        8.0,
    ),
}


@pytest.mark.parametrize("case", list(PEAK_CASES))
def test_envelope_peaks_match_dense_samples(case: str) -> None:
    start, goal, veh, tf = PEAK_CASES[case]
    sol = solve(start, goal, veh, duration_s=tf, method="exact")
    tr = sol.trajectory
    dense = dense_envelope(tr)
    for name in NEW:
        peak, when = getattr(tr, PEAK_METHODS[name])()
        assert 0.0 <= when <= tf
        # the exact peak is never below a sample, and dense samples come within 1e-6 of it
        scale = max(abs(peak), 1.0)
        assert peak >= dense[name] - 1e-12 * scale, (name, peak, dense[name])
        assert peak <= dense[name] + 1e-6 * scale, (name, peak, dense[name])


def test_vertical_peaks_can_be_negative_and_are_attained() -> None:
    # a steady descent at 1 m/s (NED z down) that speeds up in the middle: never climbing
    start, goal, veh, tf = PEAK_CASES["descending, climb never positive"]
    tr = solve(start, goal, veh, duration_s=tf).trajectory
    climb, t_climb = tr.max_climb_speed()
    assert climb < 0.0
    v = tr.sample([t_climb]).velocity[0]
    assert climb == pytest.approx(-v[2], rel=1e-12)
    down, _ = tr.max_descent_speed()
    assert down > 2.0


@pytest.mark.parametrize("name", NEW)
def test_each_limit_alone_binds_and_holds_at_dense_samples(name: str) -> None:
    # the descent limit on a descending hop, the others on the climbing one
    start, goal = HOP if name != "max_descent_speed_m_s" else HOP_DOWN
    free = solve(start, goal, QUAD)
    peak = getattr(free.trajectory, PEAK_METHODS[name])()[0]
    assert peak > 1.0
    lim = 0.7 * peak
    sol = solve(start, goal, QUAD, limits=Limits(**{name: lim}))
    assert sol.status == "limit_binding", sol.message
    assert sol.binding_limits == (name,)
    assert name in sol.message
    dense = dense_envelope(sol.trajectory)
    assert dense[name] <= lim * (1 + 1e-9)
    got = getattr(sol.trajectory, PEAK_METHODS[name])()[0]
    assert got == pytest.approx(lim, rel=1e-7)  # at the bound: the cheapest feasible plan
    # non-binding: a generous limit returns the unconstrained optimum
    loose = solve(start, goal, QUAD, limits=Limits(**{name: 1.5 * peak}))
    assert loose.status == "ok"
    assert loose.binding_limits == ()
    assert loose.duration_s == pytest.approx(free.duration_s, rel=1e-12)
    assert loose.cost == pytest.approx(free.cost, rel=1e-12)


def _dense_scan(start, goal, veh, limits: Limits, lo: float, hi: float, n: int):
    """(duration, cost) of fixed-duration plans on a dense grid whose densely *sampled*
    envelope respects every limit: an independent estimate of the cheapest feasible plan."""
    out = []
    for tf in np.linspace(lo, hi, n):
        s = solve(start, goal, veh, duration_s=float(tf), method="exact")
        env = dense_envelope(s.trajectory, 2001)
        if all(env[k] <= v for k, v in limits.items()):
            out.append((float(tf), s.cost))
    return out


@pytest.mark.parametrize(
    "limits",
    [
        PX4,
        Limits(max_climb_speed_m_s=1.0, max_horizontal_acceleration_m_s2=2.5),
        Limits(max_down_acceleration_m_s2=1.0, max_horizontal_speed_m_s=4.0),
        Limits(max_up_acceleration_m_s2=1.5, max_speed_m_s=5.0, max_thrust_n=16.0),
    ],
    ids=["px4", "climb+hacc", "down+hspeed", "up+speed+thrust"],
)
def test_cheapest_feasible_against_a_dense_scan(limits: Limits) -> None:
    start, goal = HOP
    sol = solve(start, goal, QUAD, limits=limits)
    assert sol.status == "limit_binding", sol.message
    assert sol.binding_limits
    scan = _dense_scan(start, goal, QUAD, limits, 0.5 * sol.duration_s, 2.0 * sol.duration_s, 301)
    assert scan, "the dense scan found no feasible duration"
    best_tf, best_j = min(scan, key=lambda r: r[1])
    # no sampled-feasible plan is cheaper; the scan's best is within one grid step
    assert sol.cost <= best_j * (1 + 1e-12)
    step = 1.5 * sol.duration_s / 300
    assert abs(best_tf - sol.duration_s) <= 1.01 * step
    env = dense_envelope(sol.trajectory)
    for k, v in limits.items():
        assert env[k] <= v * (1 + 1e-9), k


def test_px4_envelope_on_the_issue_flight() -> None:
    # issue 8's flight: the free optimum needs ~55-60 deg of tilt and > 6 m/s^2 horizontally
    start, goal = HOP
    free = solve(start, goal, QUAD)
    assert free.trajectory.max_tilt()[0] > 50.0
    assert free.trajectory.max_horizontal_acceleration()[0] > 6.0
    sol = solve(start, goal, QUAD, limits=PX4)
    assert sol.status == "limit_binding"
    assert sol.duration_s > free.duration_s
    env = dense_envelope(sol.trajectory)
    for k, v in PX4.items():
        assert env[k] <= v * (1 + 1e-9), k
    assert "max_horizontal_acceleration_m_s2" in sol.binding_limits


@pytest.mark.parametrize(
    ("limits", "match"),
    [
        (Limits(max_climb_speed_m_s=1.0), r"max_climb_speed_m_s=1\.0 is below the start climb"),
        (Limits(max_descent_speed_m_s=0.5), r"max_descent_speed_m_s=0\.5 is below the goal"),
        (
            Limits(max_horizontal_speed_m_s=1.5),
            r"max_horizontal_speed_m_s=1\.5 is below the start horizontal speed 2\.0",
        ),
    ],
)
def test_limit_below_a_boundary_velocity_is_infeasible_naming_it(
    limits: Limits, match: str
) -> None:
    # NED: starts climbing at 2 m/s while moving north at 2 m/s, ends descending at 1 m/s
    start = BoundaryState((0.0, 0.0, 0.0), (2.0, 0.0, -2.0))
    goal = BoundaryState((20.0, 0.0, -10.0), (0.0, 0.0, 1.0))
    sol = solve(start, goal, QUAD, limits=limits)
    assert sol.status == "infeasible"
    assert sol.trajectory is None
    assert sol.message
    import re

    assert re.search(match, sol.message), sol.message


def test_acceleration_limit_no_duration_meets_is_infeasible_naming_it() -> None:
    # heavy drag (alpha = kd/m = 2 /s) and a 10 m/s start: any plan sheds that speed within
    # ~1/alpha (drag is free), so its deceleration is ~alpha * 10 = 20 m/s^2 for every
    # duration; 1 m/s^2 cannot be met, at any duration
    start = BoundaryState((0.0, 0.0, 0.0), (10.0, 0.0, 0.0))
    goal = BoundaryState((5.0, 0.0, 0.0))
    veh = Vehicle(1.0, 2.0, 1.0, NED)
    sol = solve(start, goal, veh, limits=Limits(max_horizontal_acceleration_m_s2=1.0))
    assert sol.status == "infeasible"
    assert sol.trajectory is None
    assert "max_horizontal_acceleration_m_s2=1.0" in sol.message
    assert "no duration" in sol.message
    # and dense scan agrees: no duration from 0.1 s to 1000 s gets below 1 m/s^2
    for tf in np.geomspace(0.1, 1000.0, 25):
        s = solve(start, goal, veh, duration_s=float(tf))
        assert dense_envelope(s.trajectory, 4001)["max_horizontal_acceleration_m_s2"] > 1.0


def test_fixed_duration_breaking_an_envelope_limit_names_it() -> None:
    start, goal = HOP
    sol = solve(start, goal, QUAD, duration_s=2.0, limits=Limits(max_up_acceleration_m_s2=1.0))
    assert sol.status == "infeasible"
    assert "fixed duration_s=2.0 breaks the limit max_up_acceleration_m_s2" in sol.message
    assert "vs max_up_acceleration_m_s2=1.0" in sol.message


def test_limits_together_and_an_impossible_thrust_limit() -> None:
    # a vertical hop of 10 m up in NED under an up-acceleration and a climb-speed limit:
    # stretching meets both; then a thrust limit below hover, which no duration meets
    start, goal = BoundaryState((0.0, 0.0, 0.0)), BoundaryState((0.0, 0.0, -10.0))
    both = Limits(max_climb_speed_m_s=2.0, max_up_acceleration_m_s2=1.0)
    sol = solve(start, goal, QUAD, limits=both)
    assert sol.status == "limit_binding"
    env = dense_envelope(sol.trajectory)
    assert env["max_climb_speed_m_s"] <= 2.0 * (1 + 1e-9)
    assert env["max_up_acceleration_m_s2"] <= 1.0 * (1 + 1e-9)
    # hovering needs m g = 13.6 N; a thrust limit below it cannot be met at any duration
    sol = solve(start, goal, QUAD, limits=both.merged(max_thrust_n=12.0))
    assert sol.status == "infeasible"
    assert "max_thrust_n=12.0" in sol.message


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"max_climb_speed_m_s": 0.0}, r"Limits\.max_climb_speed_m_s must be > 0, got 0\.0"),
        ({"max_descent_speed_m_s": -1}, r"Limits\.max_descent_speed_m_s must be > 0, got -1\.0"),
        ({"max_up_acceleration_m_s2": math.nan}, r"Limits\.max_up_acceleration_m_s2 must be fin"),
        ({"max_down_acceleration_m_s2": math.inf}, r"max_down_acceleration_m_s2 must be finite"),
        ({"max_horizontal_speed_m_s": "fast"}, r"max_horizontal_speed_m_s must be a number"),
        ({"max_horizontal_acceleration_m_s2": True}, r"must be a number, got True"),
        ({"max_tilt_deg": 90.0}, r"Limits\.max_tilt_deg must be in \(0, 90\) deg, got 90\.0"),
    ],
)
def test_limits_validation_names_the_field(kwargs: dict, match: str) -> None:
    with pytest.raises(InvalidInputError, match=match):
        Limits(**kwargs)


@pytest.mark.parametrize("name", [*NEW, "max_tilt_deg"])
def test_zero_gravity_has_no_vertical_input_error(name: str) -> None:
    veh = Vehicle(1.0, 0.1, 1.0, (0.0, 0.0, 0.0))
    with pytest.raises(InvalidInputError, match=rf"solve\.limits\.{name} needs gravity"):
        solve(*HOP, veh, limits=Limits(**{name: 5.0}))
    # the speed and thrust limits need no "up"
    sol = solve(*HOP, veh, limits=Limits(max_speed_m_s=5.0, max_thrust_n=50.0))
    assert sol.status in ("ok", "limit_binding")
    tr = solve(*HOP, veh, duration_s=3.0).trajectory
    with pytest.raises(InvalidInputError, match="needs gravity"):
        getattr(tr, PEAK_METHODS[name])()


def test_keyword_and_limits_both_giving_a_limit_is_an_error() -> None:
    with pytest.raises(InvalidInputError, match=r"solve\.max_speed_m_s=5\.0 and solve\.limits"):
        solve(*HOP, QUAD, max_speed_m_s=5.0, limits=Limits(max_speed_m_s=4.0))
    with pytest.raises(InvalidInputError, match=r"solve\.limits must be a Limits"):
        solve(*HOP, QUAD, limits={"max_climb_speed_m_s": 1.0})  # type: ignore[arg-type]
    # the same limit through either door gives the same plan
    a = solve(*HOP, QUAD, max_tilt_deg=30.0)
    b = solve(*HOP, QUAD, limits=Limits(max_tilt_deg=30.0))
    assert a.duration_s == b.duration_s
    assert a.cost == b.cost


def test_problem_roundtrip_repr_and_json() -> None:
    sol = solve(*HOP, QUAD, max_speed_m_s=20.0, limits=PX4.merged(max_tilt_deg=None))
    p = sol.problem
    assert p.limits == PX4.merged(max_tilt_deg=None, max_speed_m_s=20.0)
    d = json.loads(sol.to_json())
    assert d["binding_limits"] == list(sol.binding_limits)
    for name in NEW:
        assert d["problem"][name] == getattr(PX4, name)
        assert d[name] == pytest.approx(getattr(sol.trajectory, PEAK_METHODS[name])()[0])
    again = Problem.from_dict(d["problem"]).solve()
    assert again.duration_s == sol.duration_s
    assert again.cost == sol.cost
    # repr is a pasteable call
    ns = {
        "solve": solve,
        "BoundaryState": BoundaryState,
        "Vehicle": Vehicle,
        "AeroDrag": AeroDrag,
        "Limits": Limits,
    }
    redo = eval(repr(p), ns)
    assert redo.duration_s == sol.duration_s
    assert "limits=Limits(max_horizontal_speed_m_s=12.0" in repr(p)


def test_infeasible_summary_is_strict_json() -> None:
    sol = solve(*HOP, QUAD, limits=Limits(max_thrust_n=5.0))
    assert sol.status == "infeasible"
    text = sol.to_json()
    assert "NaN" not in text
    d = json.loads(text, parse_constant=lambda c: pytest.fail(f"non-strict JSON {c}"))
    assert d["cost"] is None


def test_limits_helpers_evaluate_any_trajectory() -> None:
    tr = solve(*HOP, QUAD).trajectory
    peaks = PX4.peaks(tr)
    assert set(peaks) == {k for k, _ in PX4.items()}
    broken = PX4.violations(tr)
    assert "max_tilt_deg" in broken
    assert PX4.excess(tr) > 0.0
    assert "peak tilt" in PX4.describe(tr, ["max_tilt_deg"])
    assert Limits().excess(tr) == -math.inf
    assert Limits().is_empty()
    assert Limits.from_dict({"max_climb_speed_m_s": 2}).max_climb_speed_m_s == 2.0
    with pytest.raises(InvalidInputError, match="unknown limit"):
        Limits.from_dict({"max_climb": 2.0})


def test_no_limits_keeps_the_fast_path() -> None:
    # limits=None and no keyword limit: the same answer and object shape as before
    a = solve(*HOP, QUAD)
    assert a.status == "ok"
    assert a.binding_limits == ()
    assert a.problem.limits.is_empty()


def test_non_binding_envelope_keeps_its_limits_in_the_problem() -> None:
    # the free optimum respects a wide envelope: answered from the fast path, and the
    # problem it reports (to_dict, repr) still carries every limit
    wide = Limits(**{k: 10.0 * v for k, v in PX4.items() if k != "max_tilt_deg"})
    sol = solve(*HOP, QUAD, limits=wide)
    free = solve(*HOP, QUAD)
    assert sol.status == "ok"
    assert (sol.duration_s, sol.cost) == (free.duration_s, free.cost)
    assert sol.problem.limits == wide
    again = Problem.from_dict(json.loads(sol.to_json())["problem"]).solve()
    assert again.problem.limits == wide
    assert again.duration_s == sol.duration_s

    # the general path (a Vehicle subclass is not fast-pathed) agrees
    class V(Vehicle):
        pass

    veh2 = V(QUAD.mass_kg, QUAD.drag_kg_s, QUAD.time_weight, QUAD.gravity_m_s2)
    slow = solve(*HOP, veh2, limits=wide)
    assert slow.status == "ok"
    assert slow.duration_s == pytest.approx(sol.duration_s, rel=1e-12)


def test_envelope_with_the_papers_drag_rule_case1() -> None:
    # Case 1 (ENU, the paper's kd = k dist / tf rule re-evaluated per duration)
    start = BoundaryState((-1.5, 0.0, 1.0), (1.0, 0.0, -1.0))
    goal = BoundaryState((10.0, 2.0, 5.0), (0.0, 2.0, 0.0))
    veh = Vehicle(1.388, 0.0, 10.0, ENU, aero=AeroDrag(0.3, 0.35, 1.225))
    lim = Limits(max_horizontal_acceleration_m_s2=3.0, max_climb_speed_m_s=2.0)
    sol = solve(start, goal, veh, limits=lim)
    assert sol.status == "limit_binding", sol.message
    env = dense_envelope(sol.trajectory)
    assert env["max_horizontal_acceleration_m_s2"] <= 3.0 * (1 + 1e-9)
    assert env["max_climb_speed_m_s"] <= 2.0 * (1 + 1e-9)
    assert sol.drag_kg_s == pytest.approx(veh.aero.kd_per_speed * 12.338963 / sol.duration_s)


def test_envelope_on_a_long_haul_flight() -> None:
    # Case 2 (Sikorsky Firefly, ENU, Q ~ 27): a 5 m/s climb limit and a 45 m/s horizontal
    # limit stretch the flight; the plan (long-haul or exact) respects both at dense samples
    start = BoundaryState((-1.5, 0.0, 10.0), (30.0, 5.0, 3.0))
    goal = BoundaryState((17810.0, 26370.0, 3645.0), (4.0, 32.0, 0.0))
    veh = Vehicle(930.0, 0.0, 10.0, ENU, aero=AeroDrag(0.3, 2.54, 1.0251))
    lim = Limits(max_horizontal_speed_m_s=45.0, max_climb_speed_m_s=4.0)
    sol = solve(start, goal, veh, limits=lim)
    assert sol.status == "limit_binding", sol.message
    env = dense_envelope(sol.trajectory, 200001)
    assert env["max_horizontal_speed_m_s"] <= 45.0 * (1 + 1e-9)
    assert env["max_climb_speed_m_s"] <= 4.0 * (1 + 1e-9)
    assert "max_climb_speed_m_s" in sol.binding_limits


@pytest.mark.parametrize("kd", [1e-300, 5e-324])
def test_vanishing_drag_free_time_no_overflow(kd: float) -> None:
    # kd = 1e-300: Theorem 3's 2 m / kd overflowed to inf and the long-haul check then raised
    # a RuntimeWarning; kd = 5e-324: kd / m underflowed to 0 and divided by zero (found by
    # longer random runs; both predate the envelope)
    veh = Vehicle(1.0, kd, 1.0, NED)
    start, goal = BoundaryState((0.0, 0.0, 0.0)), BoundaryState((3.0, 0.0, 0.0), (0.0, 0.0, 1e-3))
    assert solve(start, goal, veh).status == "ok"
    sol = solve(start, goal, veh, limits=Limits(max_horizontal_acceleration_m_s2=1.0))
    assert sol.status == "limit_binding"
    assert sol.trajectory.max_horizontal_acceleration()[0] == pytest.approx(1.0, rel=1e-7)


@pytest.mark.parametrize(
    ("x0", "xf", "ci", "g", "name"),
    [
        # NED, goal diving at 7.9 m/s: the optimum first climbs at 1.55 m/s; under a 0.77 m/s
        # climb limit the cheapest plan is J's other local minimum, a short direct dive
        ([0.0, 0.0, -0.839, 0.0, 0.0, -0.001], [-0.071, 0.0, -0.001, 0.0, -0.095, 7.938],
         12.0, NED, "max_climb_speed_m_s"),
        # ENU, rising to 8 m/s at the goal: cheapest near the other local minimum of J
        ([0.0, 0.0, -1.062, -0.001, -0.002, 0.0], [-0.003, 0.001, 0.0, 0.0, 0.0, 8.011],
         1.0, ENU, "max_horizontal_speed_m_s"),
    ],
)  # fmt: skip
def test_cheapest_feasible_near_the_other_local_minimum_of_j(x0, xf, ci, g, name) -> None:
    # found by a longer random run: a component speed limit can be met by a *shorter*
    # flight, and the cheapest feasible one may sit near J*(tf)'s second local minimum
    start = BoundaryState(tuple(x0[:3]), tuple(x0[3:]))
    goal = BoundaryState(tuple(xf[:3]), tuple(xf[3:]))
    veh = Vehicle(1.0, 0.0, ci, g)
    free = solve(start, goal, veh)
    lim = Limits(**{name: 0.5 * getattr(free.trajectory, PEAK_METHODS[name])()[0]})
    sol = solve(start, goal, veh, limits=lim)
    assert sol.status == "limit_binding", sol.message
    scan = _dense_scan(start, goal, veh, lim, 0.05 * free.duration_s, 3 * free.duration_s, 600)
    best_j = min(j for _, j in scan)
    assert sol.cost <= best_j * (1 + 1e-12)
    assert dense_envelope(sol.trajectory)[name] <= getattr(lim, name) * (1 + 1e-9)


def test_speed_bounds_with_vanishing_drag_do_not_divide_by_zero() -> None:
    # kd = 3.7e-258: alpha * E(2Q) underflowed to 0 in the bound polygon (a longer random
    # run); the f1 form has no division by alpha
    veh = Vehicle(1.0, 3.675666545280375e-258, 1.0, NED)
    start, goal = BoundaryState((0.0, 0.0, 0.0)), BoundaryState((0.0, 0.0, 0.0), (0.0, 0.0, -0.45))
    sol = solve(
        start, goal, veh, limits=Limits(max_climb_speed_m_s=0.9, max_up_acceleration_m_s2=1.2)
    )
    assert sol.status in ("ok", "limit_binding")
    env = dense_envelope(sol.trajectory)
    assert env["max_climb_speed_m_s"] <= 0.9 * (1 + 1e-9)
    assert env["max_up_acceleration_m_s2"] <= 1.2 * (1 + 1e-9)
    b = solve(start, goal, veh, duration_s=2.0).trajectory.speed_upper_bounds()
    exact = solve(start, goal, veh, duration_s=2.0).trajectory.max_climb_speed()[0]
    assert exact <= b["max_climb_speed_m_s"] <= exact * (1 + 1e-9) + 1e-12


def test_noisy_excess_at_the_boundary_keeps_the_feasible_candidate() -> None:
    # Q ~ 6000 (long-haul plans): the limit excess flips sign at the 1e-12 level around the
    # boundary; a candidate nudged by 4e-13 could still read infeasible and was dropped,
    # turning a feasible request into "infeasible" (found by a longer random run)
    start = BoundaryState((0.0, 0.0, 0.0))
    goal = BoundaryState((0.001, 0.001, 0.0), (0.0, 0.0, -17.168))
    veh = Vehicle(1.0, 2920.132142711761, 0.0, ENU)
    lim = Limits(
        max_horizontal_speed_m_s=0.001,
        max_climb_speed_m_s=0.0028579852843750864,
        max_descent_speed_m_s=18.0264,
        max_horizontal_acceleration_m_s2=2.2943107389825803,
        max_up_acceleration_m_s2=9.537936791197788,
        max_down_acceleration_m_s2=50142.36656286671,
    )
    sol = solve(start, goal, veh, limits=lim)
    assert sol.status == "limit_binding", sol.message
    assert lim.excess(sol.trajectory) <= 0.0
    assert "max_climb_speed_m_s" in sol.binding_limits


def test_narrow_window_between_two_limits_is_found() -> None:
    # up acceleration binds below ~4.74 s, descent speed above ~5.2 s: the feasible window
    # between them is narrower than the scan's 9 % step (found by a longer random run);
    # the scan now looks between two infeasible grid points where the dominant limit changes
    start = BoundaryState((0.0, 0.0, -0.467), (0.004, 0.0, -0.001))
    goal = BoundaryState((0.0, 0.003, -0.209), (0.001, -0.03, 2.718))
    veh = Vehicle(3.5, 0.21875, 1.0, ENU)
    lim = Limits(
        max_horizontal_speed_m_s=6.6889168269312,
        max_climb_speed_m_s=2.74518,
        max_descent_speed_m_s=0.8361146033664,
        max_horizontal_acceleration_m_s2=2.787048677888,
        max_up_acceleration_m_s2=2.2296389423104,
        max_down_acceleration_m_s2=1.6722292067328,
    )
    sol = solve(start, goal, veh, limits=lim)
    assert sol.status == "limit_binding", sol.message
    assert 4.0 < sol.duration_s < 6.0
    scan = _dense_scan(start, goal, veh, lim, 3.0, 40.0, 400)
    assert sol.cost <= min(j for _, j in scan) * (1 + 1e-12)
    env = dense_envelope(sol.trajectory)
    for k, v in lim.items():
        assert env[k] <= v * (1 + 1e-9), k


def test_limit_search_flies_long_haul_only_where_it_qualifies() -> None:
    # the free optimum (Q = 86) qualifies for the long-haul approximation, the limit-binding
    # duration (Q = 17) does not (defect above 1e-9 of the flight): the search must plan it
    # exactly, as "auto" would at that duration (a longer random run found a long-haul
    # answer 2e-9 dearer than the exact plan of the same duration)
    start = BoundaryState((-0.001, 0.0, 0.0), (0.076, 0.0, 0.0))
    goal = BoundaryState((0.0, 0.0, 0.0), (0.099, 0.0, 0.0))
    veh = Vehicle(1.0, 1000.0, 0.0, ENU)
    free = solve(start, goal, veh)
    assert free.method == "long_haul"
    lim = Limits(
        max_horizontal_acceleration_m_s2=0.5 * free.trajectory.max_horizontal_acceleration()[0]
    )
    sol = solve(start, goal, veh, limits=lim)
    assert sol.status == "limit_binding"
    assert sol.method == "exact"
    fixed = solve(start, goal, veh, duration_s=sol.duration_s)
    assert fixed.method == "exact"
    assert sol.cost == pytest.approx(fixed.cost, rel=1e-14)
