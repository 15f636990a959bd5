"""Bad input is rejected at the boundary with a message naming the field, axis and value."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavtraj.errors import InvalidInputError, MavtrajError
from mavtraj.solver import AeroDrag, BoundaryState, Vehicle, solve, solve_many

START = BoundaryState((-1.5, 0.0, 1.0), (1.0, 0.0, -1.0))
GOAL = BoundaryState((10.0, 2.0, 5.0), (0.0, 2.0, 0.0))
VEH = Vehicle(1.388, 0.08, 10.0, (0.0, 0.0, -9.81))


def test_error_tree() -> None:
    assert issubclass(InvalidInputError, MavtrajError)
    assert issubclass(InvalidInputError, ValueError)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"position_m": (0.0, math.nan, 0.0)}, r"position_m axis 1 \(y\) must be finite, got nan"),
        ({"position_m": (0.0, 0.0, math.inf)}, r"position_m axis 2 \(z\) must be finite, got inf"),
        ({"position_m": (0.0, 0.0)}, r"position_m must have 3 components .* got 2"),
        ({"position_m": (0, 0, 0, 0)}, r"position_m must have 3 components .* got 4"),
        ({"position_m": "1,2,3"}, r"position_m must be 3 numbers"),
        ({"position_m": 5.0}, r"position_m must be 3 numbers"),
        ({"position_m": (0, "a", 0)}, r"position_m axis 1 \(y\) must be a number, got 'a'"),
        ({"position_m": (0, 0, 0), "velocity_m_s": (1, 2, math.nan)}, r"velocity_m_s axis 2"),
    ],
)
def test_boundary_state_rejects(kwargs: dict, match: str) -> None:
    with pytest.raises(InvalidInputError, match=match):
        BoundaryState(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"mass_kg": 0.0}, r"Vehicle.mass_kg must be > 0, got 0.0"),
        ({"mass_kg": -1.0}, r"Vehicle.mass_kg must be > 0, got -1.0"),
        ({"mass_kg": math.nan}, r"Vehicle.mass_kg must be finite, got nan"),
        ({"mass_kg": 1.0, "drag_kg_s": -0.1}, r"Vehicle.drag_kg_s must be >= 0, got -0.1"),
        ({"mass_kg": 1.0, "time_weight": -1.0}, r"Vehicle.time_weight must be >= 0, got -1.0"),
        ({"mass_kg": 1.0, "gravity_m_s2": (0, 0)}, r"gravity_m_s2 must have 3 components"),
        ({"mass_kg": 1.0, "wind_m_s": (0, math.nan, 0)}, r"wind_m_s axis 1"),
        (
            {"mass_kg": 1.0, "drag_kg_s": 0.1, "aero": AeroDrag(0.3, 0.35, 1.225)},
            r"drag_kg_s must be 0 when Vehicle.aero",
        ),
        ({"mass_kg": "heavy"}, r"Vehicle.mass_kg must be a number, got 'heavy'"),
    ],
)
def test_vehicle_rejects(kwargs: dict, match: str) -> None:
    with pytest.raises(InvalidInputError, match=match):
        Vehicle(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"drag_coefficient": 0.0, "length_m": 1.0, "air_density_kg_m3": 1.0}, "drag_coefficient"),
        ({"drag_coefficient": 0.3, "length_m": -1.0, "air_density_kg_m3": 1.0}, "length_m"),
        ({"drag_coefficient": 0.3, "length_m": 1.0, "air_density_kg_m3": math.nan}, "finite"),
    ],
)
def test_aero_rejects(kwargs: dict, match: str) -> None:
    with pytest.raises(InvalidInputError, match=match):
        AeroDrag(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"duration_s": 0.0}, r"solve.duration_s must be > 0, got 0.0"),
        ({"duration_s": -2.0}, r"solve.duration_s must be > 0, got -2.0"),
        ({"duration_s": math.nan}, r"solve.duration_s must be finite, got nan"),
        ({"duration_s": math.inf}, r"solve.duration_s must be finite, got inf"),
        ({"max_speed_m_s": 0.0}, r"solve.max_speed_m_s must be > 0, got 0.0"),
        ({"max_speed_m_s": math.nan}, r"solve.max_speed_m_s must be finite"),
        ({"max_thrust_n": -5.0}, r"solve.max_thrust_n must be > 0, got -5.0"),
        ({"method": "fast"}, r"solve.method must be 'auto', 'exact' or 'long_haul', got 'fast'"),
    ],
)
def test_solve_rejects(kwargs: dict, match: str) -> None:
    with pytest.raises(InvalidInputError, match=match):
        solve(START, GOAL, VEH, **kwargs)


def test_solve_rejects_wrong_types() -> None:
    with pytest.raises(InvalidInputError, match=r"solve\.start must be a BoundaryState"):
        solve((0, 0, 0), GOAL, VEH)  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match=r"solve\.vehicle must be a Vehicle"):
        solve(START, GOAL, {"mass_kg": 1})  # type: ignore[arg-type]


def test_long_haul_forced_where_it_does_not_apply() -> None:
    with pytest.raises(InvalidInputError, match=r"needs Q = kd\*tf/m > 2"):
        solve(START, GOAL, VEH, 3.0, method="long_haul")
    with pytest.raises(InvalidInputError, match="needs drag"):
        solve(START, GOAL, Vehicle(1.0, 0.0), 3.0, method="long_haul")


def test_solve_many_rejects() -> None:
    good = np.zeros((4, 6))
    with pytest.raises(InvalidInputError, match=r"starts must have shape \(N, 6\)"):
        solve_many(np.zeros((4, 5)), good, VEH, np.ones(4))
    bad = good.copy()
    bad[2, 4] = np.nan
    with pytest.raises(InvalidInputError, match=r"goals\[2, 4\] must be finite, got nan"):
        solve_many(good, bad, VEH, np.ones(4))
    with pytest.raises(InvalidInputError, match=r"duration_s\[1\] must be finite and > 0"):
        solve_many(good, good, VEH, np.array([1.0, -1.0, 1.0, 1.0]))
    with pytest.raises(InvalidInputError, match=r"duration_s must have shape \(4,\)"):
        solve_many(good, good, VEH, np.ones(3))


def test_from_array_length() -> None:
    with pytest.raises(InvalidInputError, match="needs 6 numbers"):
        BoundaryState.from_array([1, 2, 3])
