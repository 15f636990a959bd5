"""The mocks answer like the real autopilots: replay the conformance recordings.

Each recorded setpoint stream of ``../shared/data/conformance/*.tlog`` (real ArduCopter
SITL in GUIDED, real PX4 SIH in OFFBOARD) is sent over loopback MAVLink to a manual-clock
mock flying the recording's airframe (``sitl_mocks/vehicles/*.toml``), starting from the
recorded state; the mock's position is compared with the real one over move + hold
(``sitl_mocks.calibrate``). Frames: local NED, metres.

PX4 SIH's estimate wanders by about +-0.5 m in hover (its reported velocity is biased by
0.2-0.7 m/s while the position barely moves); no deterministic mock can follow that, so
for PX4 the bound that matters is on the component along the command direction, and the
3-D bound is looser (see sitl_mocks/README.md, "Calibration").
"""

from __future__ import annotations

import math
from functools import cache

import pytest

from sitl_mocks.calibrate import Comparison, compare, replay
from sitl_mocks.conformance import EXPERIMENTS, Experiment, load_experiments, recording_path

ROOT = recording_path("px4").parent


def _experiments(autopilot: str) -> dict[str, Experiment]:
    path = recording_path(autopilot)
    if not path.exists():
        pytest.skip(f"conformance recording not found: {path} (shared/ is not beside the clone)")
    return _load(str(path))


@cache
def _load(path: str) -> dict[str, Experiment]:
    return load_experiments(path)


@cache
def _compare(autopilot: str, name: str, estimator_bias: bool = False) -> Comparison:
    return compare(autopilot, _experiments(autopilot)[name], estimator_bias=estimator_bias)


# RMS of |p_mock - p_real| over move + hold [m]: (3-D bound, along-command bound).
# Measured (see README): ArduCopter 0.08-0.15 3-D; PX4 0.08-0.24 along-track, 0.25-0.50 3-D
# (the rest is the estimator wander), velocity run 0.60 along (the wander after the stop).
BOUNDS: dict[tuple[str, str], tuple[float, float]] = {
    ("ardupilot", "step"): (0.2, 0.2),
    ("ardupilot", "smooth"): (0.15, 0.15),
    ("ardupilot", "aggressive"): (0.25, 0.25),
    ("ardupilot", "velocity"): (0.15, 0.15),
    ("ardupilot", "diagonal"): (0.15, 0.15),
    ("px4", "step"): (0.6, 0.3),
    ("px4", "smooth"): (0.5, 0.35),
    ("px4", "aggressive"): (0.4, 0.3),
    ("px4", "velocity"): (1.5, 0.75),
    ("px4", "diagonal"): (0.5, 0.3),
}


@pytest.mark.parametrize(("autopilot", "name"), sorted(BOUNDS))
def test_mock_position_follows_the_recording(autopilot: str, name: str) -> None:
    c = _compare(autopilot, name)
    bound_3d, bound_along = BOUNDS[(autopilot, name)]
    assert c.rms_diff_m <= bound_3d, c
    assert c.rms_along_m <= bound_along, c


# PX4, 3-D, with the mock's estimator started at the velocity bias the recording shows
# before t = 0 (the wander's state; measured 0.24-0.73 m, against 0.25-1.35 m without)
BOUNDS_WITH_BIAS = {"step": 0.45, "smooth": 0.55, "aggressive": 0.3, "velocity": 0.9,
                    "diagonal": 0.35}  # fmt: skip


@pytest.mark.parametrize("name", sorted(BOUNDS_WITH_BIAS))
def test_px4_difference_left_is_the_estimator_wander(name: str) -> None:
    without = _compare("px4", name)
    with_bias = _compare("px4", name, estimator_bias=True)
    assert with_bias.rms_diff_m <= BOUNDS_WITH_BIAS[name], with_bias
    # along the command the bias hardly matters: it is the dynamics that match
    assert abs(with_bias.rms_along_m - without.rms_along_m) <= 0.15


def test_every_experiment_is_bounded() -> None:
    assert {n for _, n in BOUNDS} == set(EXPERIMENTS)


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_headline_figures_match(autopilot: str) -> None:
    """Delay to first motion, peak tilt and peak acceleration of the step and the
    aggressive quintic close to the real ones."""
    for name in ("step", "aggressive"):
        c = _compare(autopilot, name)
        r, m = c.real, c.mock
        assert r.delay_s is not None and m.delay_s is not None
        assert abs(m.delay_s - r.delay_s) <= 0.1, c
        assert abs(m.peak_tilt_deg - r.peak_tilt_deg) <= 5.0, c
        assert abs(m.peak_accel_m_s2 - r.peak_accel_m_s2) <= 0.25 * r.peak_accel_m_s2, c


def test_arducopter_mock_is_as_hard_as_the_real_one_on_the_aggressive_quintic() -> None:
    """Commanded 9.2 m/s^2: real ArduCopter reaches 4.6 m/s^2 at 30 deg (ANGLE_MAX),
    overshoots 3.58 m and misses the command by 3.38 m RMS over the move."""
    c = _compare("ardupilot", "aggressive")
    assert c.real.overshoot_m == pytest.approx(3.58, abs=0.05)  # the recording, as published
    assert c.real.rms_cmd_move_m == pytest.approx(3.38, abs=0.05)
    m = c.mock
    assert 0.85 * 3.58 <= m.overshoot_m <= 1.15 * 3.58
    assert m.rms_cmd_move_m is not None
    assert 0.85 * 3.38 <= m.rms_cmd_move_m <= 1.15 * 3.38
    assert m.peak_tilt_deg <= 30.5  # ANGLE_MAX 3000 cdeg
    assert m.peak_accel_m_s2 < 5.5  # far below the commanded 9.24 m/s^2


def test_px4_mock_is_as_hard_as_the_real_one_on_the_aggressive_quintic() -> None:
    """Real PX4 SIH: saturates at MPC_TILTMAX_AIR (46 deg), RMS 1.73 m over the move."""
    c = _compare("px4", "aggressive")
    m = c.mock
    assert m.rms_cmd_move_m is not None and c.real.rms_cmd_move_m is not None
    assert m.rms_cmd_move_m >= 0.85 * c.real.rms_cmd_move_m
    # at the 45 deg limit, plus the attitude overshoot the real one shows (46.4 deg)
    assert 44.0 <= m.peak_tilt_deg <= 48.0
    assert m.peak_accel_m_s2 < 8.0


@pytest.mark.parametrize(
    ("autopilot", "param", "value", "max_tilt_deg"),
    # PX4's attitude loop overshoots its tilt limit a little, as the real one does (46-48
    # deg at MPC_TILTMAX_AIR 45)
    [("ardupilot", "ANGLE_MAX", 1500.0, 15.5), ("px4", "MPC_TILTMAX_AIR", 25.0, 28.0)],
)
def test_tilt_limit_is_read_from_the_parameter_set_over_mavlink(
    autopilot: str, param: str, value: float, max_tilt_deg: float
) -> None:
    exp = _experiments(autopilot)["aggressive"]
    _, _, _, tilt = replay(autopilot, exp, params={param: value})
    peak = max(x for t, x in tilt if 0.0 <= t <= exp.move_s + 4.0)
    assert max_tilt_deg - 4.0 <= peak <= max_tilt_deg
    # and the default really tilts further (the parameter made the difference)
    assert _compare(autopilot, "aggressive").mock.peak_tilt_deg > max_tilt_deg + 3.0


def test_recordings_are_where_the_readme_says() -> None:
    if not ROOT.exists():
        pytest.skip(f"{ROOT} absent")
    assert (ROOT / "README.md").exists()
    exps = _experiments("ardupilot")
    assert [e.setpoints[0].type_mask for e in exps.values()] == [3576, 3072, 3072, 3527, 3072]
    step = exps["step"]
    assert step.setpoints[0].position_ned_m[0] - step.previous_setpoint.position_ned_m[0] == (
        pytest.approx(10.0, abs=1e-3)
    )
    assert math.isclose(step.move_s, 6.0)


@pytest.mark.parametrize(
    ("autopilot", "dump"),
    [("ardupilot", "arducopter_sitl_params.txt"), ("px4", "px4_sih_params.txt")],
)
def test_controller_parameters_have_the_real_names_and_defaults(autopilot: str, dump: str) -> None:
    """Every parameter the ported controllers read exists in the real autopilot's dump, and
    the mock serves it (one store: sitl_mocks/data/*.tsv) with the dump's default."""
    from sitl_mocks import ArduPilotMock, Px4Mock
    from sitl_mocks.posctl_ardupilot import ARDUCOPTER_PARAM_NAMES
    from sitl_mocks.posctl_px4 import PX4_PARAM_NAMES

    path = ROOT / dump
    if not path.exists():
        pytest.skip(f"parameter dump not found: {path}")
    real = dict(line.rstrip("\n").split("\t") for line in path.read_text().splitlines(True))
    names = ARDUCOPTER_PARAM_NAMES if autopilot == "ardupilot" else PX4_PARAM_NAMES
    mock = ArduPilotMock() if autopilot == "ardupilot" else Px4Mock()
    for name in names:
        assert name in real, name
        assert mock.param(name) == pytest.approx(float(real[name]), abs=1e-6), name


@pytest.mark.parametrize(
    ("autopilot", "param", "value"),
    [("ardupilot", "ANGLE_MAX", 1000.0), ("px4", "MPC_TILTMAX_AIR", 15.0)],
)
def test_param_set_in_flight_changes_the_ported_controller(
    autopilot: str, param: str, value: float
) -> None:
    """One parameter store: a PARAM_SET over loopback MAVLink while the vehicle leans at
    the default limit (ArduCopter ANGLE_MAX 30 deg, PX4 MPC_TILTMAX_AIR 45 deg) lowers the
    lean of the ported position controller within its attitude shaping, mid-flight."""
    import struct

    from pymavlink import mavutil

    from sitl_mocks import ArduPilotMock, MockOptions, Px4Mock

    cls = ArduPilotMock if autopilot == "ardupilot" else Px4Mock
    opts = MockOptions(
        start_airborne=True, start_position_ned_m=(0.0, 0.0, -10.0), seed=0, ready_delay_s=0.0
    )
    mock = cls(options=opts, manual_clock=True).start()
    kind = mock.link_description.split(":", 1)[0]
    url = f"udpout:127.0.0.1:{mock.port}" if kind == "udpin" else f"tcp:127.0.0.1:{mock.port}"
    conn = mavutil.mavlink_connection(
        url, source_system=255, source_component=190,
        dialect="ardupilotmega" if autopilot == "ardupilot" else "common",
    )  # fmt: skip
    m = conn.mav
    if autopilot == "ardupilot":
        # position + velocity + a large acceleration feed-forward (AC_PosControl shapes a
        # bare position step within WPNAV_ACCEL, ~15 deg); yaw and yaw rate ignored
        mask, sp = 0b0000_1100_0000_0000, (200.0, 0.0, -10.0, 8.0, 0.0, 0.0, 20.0, 0.0, 0.0)
    else:  # a bare position step: PX4's unsmoothed offboard saturates at once
        mask, sp = 0b0000_1111_1111_1000, (200.0, 0.0, -10.0, 0, 0, 0, 0, 0, 0)

    def fly(seconds: float) -> list[float]:
        tilts = []
        for _ in range(round(seconds / mock.TICK_S)):
            m.set_position_target_local_ned_send(0, 1, 1, 1, mask, *sp, 0, 0)
            mock.advance(mock.TICK_S)
            s = mock.sim
            tilts.append(math.degrees(math.acos(math.cos(s.roll_rad) * math.cos(s.pitch_rad))))
        while conn.recv_match(blocking=False) is not None:
            pass
        return tilts

    try:
        m.heartbeat_send(6, 8, 0, 0, 0)
        fly(0.05)
        custom = 4 if autopilot == "ardupilot" else 6
        m.command_long_send(1, 1, 176, 0, 1, custom, 0, 0, 0, 0, 0)
        # PX4 at 45 deg reaches MPC_XY_VEL_MAX (12 m/s) in ~1.3 s: set it while accelerating
        before = fly(4.0 if autopilot == "ardupilot" else 0.8)
        assert mock.truth().mode == ("GUIDED" if autopilot == "ardupilot" else "OFFBOARD")
        default_deg = mock.params.get(param) / (100.0 if autopilot == "ardupilot" else 1.0)
        assert max(before) > default_deg - 3.0  # leaning at (about) the default limit
        d = mock.params.definition(param)
        raw = value
        if d.is_int and mock.PARAM_BYTEWISE:
            raw = struct.unpack("<f", struct.pack("<i", round(value)))[0]
        m.param_set_send(1, 1, param.encode(), raw, d.mav_type)
        after = fly(4.0)
        assert mock.params.get(param) == value
        limit_deg = value / (100.0 if autopilot == "ardupilot" else 1.0)
        settled = after[100:]  # 1 s for the attitude shaping to bring the lean down
        assert max(settled) <= limit_deg + 1.5
        assert max(settled) >= limit_deg - 3.0  # still leaning at the new limit
    finally:
        conn.close()
        mock.stop()
