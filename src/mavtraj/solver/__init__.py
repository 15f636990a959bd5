"""The solver core: closed-form effort/time-optimal trajectories for hovering vehicles.

Pure math (numpy/scipy): no I/O, no clock, no MAVLink. Frame-agnostic: the caller's frame is
given by ``Vehicle.gravity_m_s2``.
"""

from mavtraj.solver._batch import BatchSolution, solve_many
from mavtraj.solver._limits import Limits
from mavtraj.solver._route import (
    RouteCost,
    RouteLimit,
    RouteProblem,
    RouteSolution,
    RouteTrajectory,
    route_cost,
    solve_route,
    stop_at_each,
)
from mavtraj.solver._solve import LONG_HAUL_MIN_Q, LONG_HAUL_TOL_M, Problem, Solution, solve
from mavtraj.solver._trajectory import Trajectory, TrajectorySample
from mavtraj.solver._types import AeroDrag, BoundaryState, Vehicle

__all__ = [
    "LONG_HAUL_MIN_Q",
    "LONG_HAUL_TOL_M",
    "AeroDrag",
    "BatchSolution",
    "BoundaryState",
    "Limits",
    "Problem",
    "RouteCost",
    "RouteLimit",
    "RouteProblem",
    "RouteSolution",
    "RouteTrajectory",
    "Solution",
    "Trajectory",
    "TrajectorySample",
    "Vehicle",
    "route_cost",
    "solve",
    "solve_many",
    "solve_route",
    "stop_at_each",
]
