"""solve_route: optimality, analytic gradients, continuity, waypoints, limits, bad input.

The vehicles are the shipped profiles (configs/vehicles), in NED as mavtraj flies them.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from mavtraj.config import load_vehicle
from mavtraj.errors import InvalidInputError
from mavtraj.setpoints import TrajectorySource, YawMode, YawPolicy
from mavtraj.solver import (
    AeroDrag,
    BoundaryState,
    RouteLimit,
    RouteProblem,
    RouteTrajectory,
    Trajectory,
    Vehicle,
    route_cost,
    solve,
    solve_route,
    stop_at_each,
)

ROOT = Path(__file__).resolve().parents[2]
PHANTOM = load_vehicle(ROOT / "configs/vehicles/dji_phantom4pro.toml").vehicle("ned")
FIREFLY = load_vehicle(ROOT / "configs/vehicles/sikorsky_firefly.toml").vehicle("ned")
NODRAG = Vehicle(mass_kg=1.388, drag_kg_s=0.0, time_weight=10.0, gravity_m_s2=(0.0, 0.0, 9.81))

SQUARE = [[0, 0, -5], [20, 0, -5], [20, 20, -5], [0, 20, -5], [0, 0, -5]]
ZIGZAG = [[0, 0, -5], [15, 5, -8], [5, 18, -3], [25, 25, -10], [30, 5, -6], [40, 12, -4]]


def random_route(seed: int, k: int, scale: float = 20.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.uniform(-scale, scale, (k, 3)), axis=0)


def leg_end_states(sol, i: int, end: bool) -> np.ndarray:
    """(p, v, a, T) of leg i at its start (end=False) or end, straight from that leg."""
    leg = sol.trajectory.legs[i]
    s = leg.sample(np.array([leg.duration_s if end else 0.0]))
    return np.concatenate([s.position[0], s.velocity[0], s.acceleration[0], s.thrust[0]])


# -- equivalence with the single-segment solver ---------------------------------------------
WINDY = Vehicle(1.388, 0.08, 10.0, (0.0, 0.0, 9.81), wind_m_s=(4.0, -2.0, 0.5))


@pytest.mark.parametrize(
    "veh", [PHANTOM, FIREFLY, NODRAG, WINDY], ids=["phantom", "firefly", "nodrag", "wind"]
)
@pytest.mark.parametrize(
    ("goal", "v0", "vf"),
    [
        ((10.0, 2.0, -5.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
        ((10.0, 2.0, -5.0), (1.0, 0.0, 1.0), (0.0, 2.0, 0.0)),
        ((300.0, -120.0, -40.0), (0.0, 0.0, 0.0), (3.0, 0.0, 0.0)),
    ],
)
def test_two_waypoints_equal_free_time_solve(veh, goal, v0, vf) -> None:
    if veh is FIREFLY:
        goal = tuple(10.0 * x for x in goal)
    r = solve_route([[0.0, 0.0, 0.0], goal], veh, start_velocity_m_s=v0, end_velocity_m_s=vf)
    s = solve(BoundaryState((0.0, 0.0, 0.0), v0), BoundaryState(goal, vf), veh, method="exact")
    assert r.status == s.status == "ok"
    assert r.duration_s == pytest.approx(s.duration_s, rel=1e-9, abs=0)
    assert r.cost == pytest.approx(s.cost, rel=1e-9, abs=0)
    t = np.linspace(0.0, r.duration_s, 201)
    a, b = r.trajectory.sample(t), s.trajectory.sample(t * s.duration_s / r.duration_s)
    np.testing.assert_allclose(a.position, b.position, rtol=0, atol=1e-7 * max(1.0, abs(goal[0])))


# -- analytic gradients ----------------------------------------------------------------------
@pytest.mark.parametrize("veh", [PHANTOM, FIREFLY, NODRAG], ids=["phantom", "firefly", "nodrag"])
def test_route_cost_gradients_match_finite_differences(veh) -> None:
    rng = np.random.default_rng(7)
    scale = 100.0 if veh is FIREFLY else 10.0
    wp = random_route(3, 6, scale)
    vel = rng.uniform(-3, 3, wp.shape)
    tf = rng.uniform(2.0, 6.0, wp.shape[0] - 1) * (4.0 if veh is FIREFLY else 1.0)
    rc = route_cost(wp, vel, tf, veh)
    for k in range(wp.shape[0]):
        for ax in range(3):
            h = 1e-5 * max(1.0, abs(vel[k, ax]))
            vp, vm = vel.copy(), vel.copy()
            vp[k, ax] += h
            vm[k, ax] -= h
            fd = (route_cost(wp, vp, tf, veh).cost - route_cost(wp, vm, tf, veh).cost) / (2 * h)
            tol = 1e-9 * abs(rc.cost)
            assert rc.d_velocity[k, ax] == pytest.approx(fd, rel=1e-6, abs=tol)
    for i in range(tf.shape[0]):
        h = 1e-6 * tf[i]
        tp, tm = tf.copy(), tf.copy()
        tp[i] += h
        tm[i] -= h
        fd = (route_cost(wp, vel, tp, veh).cost - route_cost(wp, vel, tm, veh).cost) / (2 * h)
        assert rc.d_duration[i] == pytest.approx(fd, rel=1e-6, abs=1e-9 * abs(rc.cost))
    # leg costs are the single-segment solver's at the same states and durations
    for i in range(tf.shape[0]):
        s = solve(
            BoundaryState(tuple(wp[i]), tuple(vel[i])),
            BoundaryState(tuple(wp[i + 1]), tuple(vel[i + 1])),
            veh,
            float(tf[i]),
            method="exact",
        )
        assert rc.leg_costs[i] == pytest.approx(s.cost, rel=1e-12)


def test_velocity_gradient_is_thrust_jump() -> None:
    """dJ/dv_k = m (T_{k-1}(end) - T_k(0)): the costate is the thrust at the leg ends."""
    rng = np.random.default_rng(2)
    wp = random_route(5, 5)
    vel = rng.uniform(-2, 2, wp.shape)
    tf = rng.uniform(2.0, 5.0, 4)
    rc = route_cost(wp, vel, tf, PHANTOM)
    for k in range(1, 4):
        here = BoundaryState(tuple(wp[k]), tuple(vel[k]))
        a = solve(BoundaryState(tuple(wp[k - 1]), tuple(vel[k - 1])), here, PHANTOM, tf[k - 1])
        b = solve(here, BoundaryState(tuple(wp[k + 1]), tuple(vel[k + 1])), PHANTOM, tf[k])
        jump = a.trajectory.sample([tf[k - 1]]).thrust[0] - b.trajectory.sample([0.0]).thrust[0]
        np.testing.assert_allclose(rc.d_velocity[k], PHANTOM.mass_kg * jump, rtol=1e-9, atol=1e-9)


# -- optimality ------------------------------------------------------------------------------
@pytest.mark.parametrize("veh", [PHANTOM, FIREFLY], ids=["phantom", "firefly"])
@pytest.mark.parametrize("route", ["square", "zigzag", "random"])
def test_optimum_beats_stop_at_each_and_100_perturbations(veh, route) -> None:
    wp = {"square": SQUARE, "zigzag": ZIGZAG, "random": random_route(11, 8)}[route]
    wp = np.asarray(wp, dtype=float) * (30.0 if veh is FIREFLY else 1.0)
    sol = solve_route(wp, veh)
    assert sol.status == "ok"
    base = stop_at_each(wp, veh)
    j_stop = sum(b.cost for b in base)
    assert sol.cost < j_stop * (1.0 - 1e-3)  # non-collinear: strictly (and clearly) cheaper
    # the optimum's own gradient vanishes (free velocities and every duration)
    rc = route_cost(wp, sol.velocities_m_s, sol.leg_durations_s, veh)
    assert rc.cost == pytest.approx(sol.cost, rel=1e-12)
    assert np.abs(rc.d_velocity[1:-1]).max() <= 1e-9 * abs(sol.cost)
    assert np.abs(rc.d_duration * sol.leg_durations_s).max() <= 1e-9 * abs(sol.cost)
    rng = np.random.default_rng(1234)
    vs = sol.velocities_m_s
    vscale = max(1.0, float(np.abs(vs).max()))
    for k in range(100):
        size = (0.002, 0.02, 0.2)[k % 3]  # tiny, small and large perturbations
        v = vs.copy()
        v[1:-1] += rng.normal(0.0, size * vscale, v[1:-1].shape)
        t = sol.leg_durations_s * np.exp(rng.normal(0.0, size, sol.leg_durations_s.shape))
        assert route_cost(wp, v, t, veh).cost >= sol.cost


def test_collinear_route_matches_one_straight_flight_and_never_loses() -> None:
    wp = [[0, 0, -5], [10, 0, -5], [25, 0, -5], [40, 0, -5]]
    sol = solve_route(wp, NODRAG)
    j_stop = sum(b.cost for b in stop_at_each(wp, NODRAG))
    assert sol.cost <= j_stop
    # without drag the straight flight through collinear points is the single-segment optimum
    one = solve(BoundaryState((0, 0, -5)), BoundaryState((40, 0, -5)), NODRAG)
    assert sol.cost == pytest.approx(one.cost, rel=1e-9)
    assert sol.duration_s == pytest.approx(one.duration_s, rel=1e-7)


def test_stop_at_every_waypoint_is_stop_at_each() -> None:
    sol = solve_route(ZIGZAG, PHANTOM, stop_at=range(1, len(ZIGZAG) - 1))
    base = stop_at_each(ZIGZAG, PHANTOM)
    np.testing.assert_allclose(sol.leg_durations_s, [b.duration_s for b in base], rtol=1e-9)
    np.testing.assert_allclose(sol.leg_costs, [b.cost for b in base], rtol=1e-9)
    assert np.all(sol.velocities_m_s == 0.0)


# -- the trajectory ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    "veh", [PHANTOM, NODRAG, FIREFLY, WINDY], ids=["phantom", "nodrag", "firefly", "wind"]
)
def test_continuity_and_waypoints_hit(veh) -> None:
    scale = 20.0 if veh is FIREFLY else 1.0
    wp = np.asarray(ZIGZAG, dtype=float) * scale
    sol = solve_route(wp, veh)
    tr = sol.trajectory
    assert isinstance(tr, RouteTrajectory)
    for k in range(1, wp.shape[0] - 1):
        a, b = leg_end_states(sol, k - 1, True), leg_end_states(sol, k, False)
        tol = 1e-9 * scale
        np.testing.assert_allclose(a[0:3], wp[k], rtol=0, atol=tol)  # waypoint hit
        np.testing.assert_allclose(b[0:3], wp[k], rtol=0, atol=tol)
        np.testing.assert_allclose(a[3:6], b[3:6], rtol=0, atol=1e-9)  # velocity
        np.testing.assert_allclose(a[6:9], b[6:9], rtol=0, atol=1e-9)  # acceleration
        np.testing.assert_allclose(a[9:12], b[9:12], rtol=0, atol=1e-9 * veh.mass_kg)  # thrust
    # sampling the route at the arrival times gives the waypoints
    s = tr.sample(sol.arrival_times_s)
    np.testing.assert_allclose(s.position, wp, rtol=0, atol=1e-9 * scale)
    # at a waypoint's own time the later leg is sampled
    np.testing.assert_array_equal(
        tr.leg_index(sol.arrival_times_s), [*range(len(wp) - 1), len(wp) - 2]
    )
    np.testing.assert_allclose(s.velocity[[0, -1]], 0.0, atol=1e-9)
    # a dense sample is continuous (no jumps between neighbouring samples)
    t = np.linspace(0.0, tr.duration_s, 20001)
    d = tr.sample(t)
    dt = t[1] - t[0]
    assert np.abs(np.diff(d.position, axis=0)).max() <= 1.01 * dt * np.abs(d.velocity).max()
    assert np.abs(np.diff(d.velocity, axis=0)).max() <= 1.01 * dt * np.abs(d.acceleration).max()
    # the summary's peaks are the dense sample's (within the grid's resolution)
    vmax = tr.max_speed()[0]
    assert vmax >= np.linalg.norm(d.velocity, axis=1).max() - 1e-12
    assert vmax <= np.linalg.norm(d.velocity, axis=1).max() * (1 + 1e-4)


def test_stop_and_fixed_velocity_waypoints() -> None:
    sol = solve_route(ZIGZAG, PHANTOM, stop_at=[2], velocities_m_s={3: (1.0, 2.0, 0.0)})
    np.testing.assert_array_equal(sol.velocities_m_s[2], 0.0)
    np.testing.assert_array_equal(sol.velocities_m_s[3], (1.0, 2.0, 0.0))
    s = sol.trajectory.sample(sol.arrival_times_s)
    np.testing.assert_allclose(s.velocity[2], 0.0, atol=1e-9)
    np.testing.assert_allclose(s.velocity[3], (1.0, 2.0, 0.0), atol=1e-9)
    free = solve_route(ZIGZAG, PHANTOM)
    assert free.cost < sol.cost
    # free waypoints still have continuous acceleration; the fixed ones in general do not
    a, b = leg_end_states(sol, 0, True), leg_end_states(sol, 1, False)
    np.testing.assert_allclose(a[6:9], b[6:9], atol=1e-9)


def test_fixed_arrival_times() -> None:
    sol = solve_route(ZIGZAG, PHANTOM, arrival_times_s={2: 9.0, 5: 30.0})
    assert sol.status == "ok"
    assert sol.arrival_times_s[2] == pytest.approx(9.0, rel=1e-12)
    assert sol.arrival_times_s[5] == pytest.approx(30.0, rel=1e-12)
    assert sol.duration_s == pytest.approx(30.0, rel=1e-12)
    s = sol.trajectory.sample(sol.arrival_times_s)
    np.testing.assert_allclose(s.position, ZIGZAG, atol=1e-9)
    # optimal within the constraint: 100 perturbations that keep the fixed times cost more
    rng = np.random.default_rng(5)
    for _ in range(100):
        t = sol.leg_durations_s * np.exp(rng.normal(0.0, 0.02, 5))
        t[0:2] *= 9.0 / t[0:2].sum()
        t[2:5] *= 21.0 / t[2:5].sum()
        v = sol.velocities_m_s.copy()
        v[1:-1] += rng.normal(0.0, 0.05, v[1:-1].shape)
        assert route_cost(ZIGZAG, v, t, PHANTOM).cost >= sol.cost


def test_closed_and_periodic_loops() -> None:
    loop = SQUARE[:-1]
    sol = solve_route(loop, PHANTOM, closed=True)
    assert len(sol.leg_durations_s) == 4
    end = sol.trajectory.sample([sol.duration_s])
    np.testing.assert_allclose(end.position[0], loop[0], atol=1e-9)
    per = solve_route(loop, PHANTOM, closed=True, periodic=True)
    assert per.cost < sol.cost  # the lap does not stop at the start
    np.testing.assert_array_equal(per.velocities_m_s[0], per.velocities_m_s[-1])
    assert np.linalg.norm(per.velocities_m_s[0]) > 1.0
    # the seam is smooth too: the lap can be flown again and again
    a, b = leg_end_states(per, 3, True), leg_end_states(per, 0, False)
    np.testing.assert_allclose(a[3:9], b[3:9], atol=1e-9)
    rc = route_cost(np.vstack([loop, loop[:1]]), per.velocities_m_s, per.leg_durations_s, PHANTOM)
    assert np.abs(rc.d_velocity[0] + rc.d_velocity[-1]).max() <= 1e-9 * per.cost


def test_free_end_velocity() -> None:
    sol = solve_route(ZIGZAG, PHANTOM, end_velocity_m_s=None)
    fixed = solve_route(ZIGZAG, PHANTOM)
    assert sol.cost < fixed.cost
    rc = route_cost(ZIGZAG, sol.velocities_m_s, sol.leg_durations_s, PHANTOM)
    assert np.abs(rc.d_velocity[-1]).max() <= 1e-9 * sol.cost
    # dJ/dv_end = m T(end): a free end velocity ends with zero thrust (transversality)
    np.testing.assert_allclose(sol.trajectory.sample([sol.duration_s]).thrust[0], 0.0, atol=1e-9)


def test_streamer_samples_a_route_unchanged() -> None:
    sol = solve_route(ZIGZAG, PHANTOM)
    src = TrajectorySource(sol.trajectory, 100.0, YawPolicy(YawMode.FREE), frame="ned")
    for t in (100.0, 100.0 + sol.arrival_times_s[2], 100.0 + 0.5 * sol.duration_s):
        sp = src.at(t)
        s = sol.trajectory.sample([t - 100.0])
        np.testing.assert_allclose(sp.position_ned_m, s.position[0])
        np.testing.assert_allclose(sp.velocity_ned_m_s, s.velocity[0])
        np.testing.assert_allclose(sp.acceleration_ned_m_s2, s.acceleration[0])
    np.testing.assert_allclose(src.goal_position_ned_m, ZIGZAG[-1], atol=1e-9)


def test_summary_is_strict_json_with_per_leg_entries() -> None:
    sol = solve_route(ZIGZAG, PHANTOM)
    d = json.loads(json.dumps(sol.summary(), allow_nan=False))
    assert len(d["legs"]) == 5
    assert sum(leg["duration_s"] for leg in d["legs"]) == pytest.approx(d["duration_s"])
    assert sum(leg["cost"] for leg in d["legs"]) == pytest.approx(d["cost"])
    assert d["problem"]["waypoints_m"][3] == [float(x) for x in ZIGZAG[3]]
    bad = solve_route(ZIGZAG, PHANTOM, max_thrust_n=5.0)
    d = json.loads(json.dumps(bad.summary(), allow_nan=False))
    assert d["status"] == "infeasible" and d["cost"] is None
    assert "solve_route(" in repr(sol)


def test_problem_round_trips_through_json_and_repr() -> None:
    sol = solve_route(
        ZIGZAG[:-1],
        WINDY,
        closed=True,
        stop_at=[2],
        velocities_m_s={3: (1.0, 0.5, 0.0)},
        arrival_times_s={4: 14.0},
        max_speed_m_s=9.0,
    )
    d = json.loads(json.dumps(sol.summary(), allow_nan=False))
    again = RouteProblem.from_dict(d["problem"]).solve()
    assert again.cost == sol.cost and again.duration_s == sol.duration_s
    np.testing.assert_array_equal(again.velocities_m_s, sol.velocities_m_s)
    from mavtraj import solver as ns

    by_repr = eval(repr(sol.problem), {"solve_route": ns.solve_route, "Vehicle": ns.Vehicle})
    assert by_repr.cost == sol.cost
    with pytest.raises(InvalidInputError, match="malformed route problem"):
        RouteProblem.from_dict({"vehicle": {"mass_kg": 1.0}})


# -- limits ------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kw", "peak"),
    [
        ({"max_speed_m_s": 4.0}, lambda s: np.linalg.norm(s.velocity, axis=1)),
        ({"max_thrust_n": 15.5}, lambda s: np.linalg.norm(s.thrust, axis=1)),
        ({"max_tilt_deg": 20.0}, None),
    ],
    ids=["speed", "thrust", "tilt"],
)
def test_limits_bind_and_hold_at_dense_samples(kw, peak) -> None:
    free = solve_route(ZIGZAG, PHANTOM)
    sol = solve_route(ZIGZAG, PHANTOM, **kw)
    assert sol.status == "limit_binding", sol.message
    assert sol.limit_factor > 1.0
    assert sol.cost > free.cost
    t = np.linspace(0.0, sol.duration_s, 40001)
    s = sol.trajectory.sample(t)
    ((name, limit),) = kw.items()
    if peak is None:
        up = -np.asarray(PHANTOM.gravity_m_s2) / 9.81
        cosang = (s.thrust @ up) / np.linalg.norm(s.thrust, axis=1)
        values = np.degrees(np.arccos(np.clip(cosang, -1, 1)))
    else:
        values = peak(s)
    assert values.max() <= limit * (1 + 1e-9)
    assert values.max() >= limit * (1 - 1e-3)  # binding: the stretch is not wasted
    # and a slightly smaller stretch would break it (the factor is the boundary)
    assert "stretched" in sol.message and name in sol.message
    # the waypoints are still hit
    np.testing.assert_allclose(sol.trajectory.sample(sol.arrival_times_s).position, ZIGZAG,
                               atol=1e-9)  # fmt: skip


def test_per_leg_refinement_beats_the_uniform_stretch_and_stays_feasible() -> None:
    wp = random_route(3, 12) * 20.0
    uniform = solve_route(wp, FIREFLY, max_speed_m_s=45.0, refine_limits=False)
    sol = solve_route(wp, FIREFLY, max_speed_m_s=45.0)
    assert uniform.status == sol.status == "limit_binding"
    assert "per leg" in sol.message and "per leg" not in uniform.message
    assert sol.cost < uniform.cost * (1 - 1e-3)
    for s in (sol, uniform):
        t = np.linspace(0.0, s.duration_s, 40001)
        assert np.linalg.norm(s.trajectory.sample(t).velocity, axis=1).max() <= 45.0 * (1 + 1e-9)
    # the legs far from the limit are not slowed down as much as by the uniform stretch
    assert np.any(sol.leg_durations_s < uniform.leg_durations_s * 0.99)


def test_loose_limits_return_the_optimum() -> None:
    free = solve_route(ZIGZAG, PHANTOM)
    sol = solve_route(ZIGZAG, PHANTOM, max_speed_m_s=100.0, max_thrust_n=100.0, max_tilt_deg=80.0)
    assert sol.status == "ok"
    assert sol.cost == free.cost


def test_pluggable_peak_limit() -> None:
    lim = RouteLimit("max_acceleration_m_s2", 2.0, Trajectory.max_acceleration, "m/s^2")
    sol = solve_route(ZIGZAG, PHANTOM, limits=[lim])
    assert sol.status == "limit_binding"
    t = np.linspace(0.0, sol.duration_s, 40001)
    a = np.linalg.norm(sol.trajectory.sample(t).acceleration, axis=1)
    assert a.max() <= 2.0 * (1 + 1e-9)
    assert sol.trajectory.max_acceleration()[0] <= 2.0 * (1 + 1e-12)


def test_infeasible_limits_name_the_leg_or_waypoint() -> None:
    sol = solve_route(ZIGZAG, PHANTOM, max_thrust_n=5.0)  # below hover (13.6 N)
    assert sol.status == "infeasible" and sol.trajectory is None
    assert "leg " in sol.message and "max_thrust_n=5.0" in sol.message
    sol = solve_route(ZIGZAG, PHANTOM, velocities_m_s={2: (5.0, 0.0, 0.0)}, max_speed_m_s=3.0)
    assert sol.status == "infeasible"
    assert "waypoint 2" in sol.message and "max_speed_m_s=3.0" in sol.message
    sol = solve_route(
        ZIGZAG, PHANTOM, arrival_times_s={5: 6.0}, max_speed_m_s=3.0
    )  # every duration fixed and far too fast
    assert sol.status == "infeasible" and "leg " in sol.message
    assert math.isnan(sol.cost)


# -- bad input ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"waypoints_m": [[0, 0, 0]]}, "at least 2 waypoints"),
        ({"waypoints_m": [[0, 0, 0], [1, 2]]}, "(K, 3)"),
        ({"waypoints_m": [[0, 0], [1, 2]]}, "(K, 3)"),
        ({"waypoints_m": [[0, 0, 0], [1, math.nan, 0], [2, 2, 2]]}, "waypoints_m[1] axis 1"),
        ({"waypoints_m": [[0, 0, 0], [1, 1, 1], [1, 1, 1]]}, "waypoints_m[1] and [2]"),
        ({"start_velocity_m_s": (0, math.inf, 0)}, "start_velocity_m_s axis 1"),
        ({"max_speed_m_s": -1.0}, "max_speed_m_s must be > 0"),
        ({"max_tilt_deg": 95.0}, "max_tilt_deg"),
        ({"stop_at": [17]}, "stop_at: waypoint index 17"),
        ({"velocities_m_s": {1: (1, 2)}}, "velocities_m_s[1]"),
        ({"arrival_times_s": {2: 5.0, 3: 4.0}}, "arrival_times_s[3]"),
        ({"arrival_times_s": {1: math.nan}}, "arrival_times_s[1]"),
        ({"periodic": True}, "closed=True"),
        ({"stop_at": [0]}, "waypoint 0 is the route's start: set start_velocity_m_s"),
        ({"velocities_m_s": {-1: (1, 0, 0)}}, "waypoint 5 is the route's end"),
        ({"stop_at": [2], "velocities_m_s": {2: (1, 0, 0)}}, "in stop_at and has a fixed"),
        ({"closed": True, "waypoints_m": [[0, 0, 0], [1, 0, 0], [0, 0, 0]]}, "do not repeat"),
    ],
)
def test_bad_input_names_the_field(kwargs, needle) -> None:
    args = {"waypoints_m": ZIGZAG, **kwargs}
    with pytest.raises(InvalidInputError) as exc:
        solve_route(args.pop("waypoints_m"), PHANTOM, **args)
    assert needle in str(exc.value)


def test_paper_drag_rule_is_refused_clearly() -> None:
    veh = Vehicle(930.0, 0.0, 10.0, (0.0, 0.0, 9.81), aero=AeroDrag(0.3, 2.54, 1.0251))
    with pytest.raises(InvalidInputError, match="aero"):
        solve_route(ZIGZAG, veh)
