"""Issue 7's properties: the watchdog never continues on non-finite input; the CLI parsers,
``--problem`` and profile loading never show a traceback, whatever they are given."""

from __future__ import annotations

import argparse
import contextlib
import json
import math
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mavtraj.cli import main
from mavtraj.config import load_vehicle
from mavtraj.errors import MavtrajError
from mavtraj.fly_cli import check_outputs, options_from_args
from mavtraj.link.base import LandedState, LinkHealth, VehicleState
from mavtraj.link.mavlink_link import check_connection
from mavtraj.watchdog import Action, decide

NONFINITE = st.sampled_from([math.nan, math.inf, -math.inf])
FINITE = st.floats(-1e6, 1e6, allow_nan=False)
ANY_FLOAT = st.one_of(FINITE, NONFINITE)


@st.composite
def vec_with_nonfinite(draw):
    v = [draw(FINITE), draw(FINITE), draw(FINITE)]
    v[draw(st.integers(0, 2))] = draw(NONFINITE)
    return tuple(v)


@settings(max_examples=300, deadline=None)
@given(
    data=st.data(),
    where=st.sampled_from(["position", "velocity", "expected", "heartbeat_age", "telemetry_age"]),
    replans=st.integers(0, 5),
)
def test_decide_never_continues_on_non_finite_input(data, where, replans):
    pos = data.draw(vec_with_nonfinite()) if where == "position" else (0.0, 0.0, -5.0)
    vel = data.draw(vec_with_nonfinite()) if where == "velocity" else (0.0, 0.0, 0.0)
    expected = data.draw(vec_with_nonfinite()) if where == "expected" else (0.0, 0.0, -5.0)
    hb = data.draw(st.sampled_from([math.nan])) if where == "heartbeat_age" else 0.1
    tel = data.draw(st.sampled_from([math.nan])) if where == "telemetry_age" else 0.02
    state = VehicleState(pos, vel, 1.0, 1.0, 0.0, "OFFBOARD", 0, True, True,
                         LandedState.IN_AIR, 1.0)  # fmt: skip
    d = decide(expected, state, LinkHealth(hb, tel, 1.0, 50.0, 10), replans)
    assert d.action is not Action.CONTINUE


TEXT = st.text(st.characters(codec="utf-8", exclude_categories=("Cs",)), max_size=30)
NUMBERISH = st.one_of(
    TEXT,
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=7).map(
        lambda xs: ",".join(repr(x) for x in xs)
    ),
)


def _fly_args(**kw):
    base = dict(
        connect="udpout:127.0.0.1:9", autopilot="px4", to="1,0,-2", backend="pymavlink",
        record=None, baud=57600, vehicle=None, frame="ned", arm=False, takeoff_alt=2.0,
        duration=None, max_speed=None, max_thrust=None, max_tilt=None, rate=None, yaw="hold",
        on_end="handover", hold_s=1.0, clock="auto", system_id=None, identify_timeout=10.0,
        ready_timeout=90.0, json=True, plot=None, min_altitude=1.0, allow_below=False,
        max_distance=1000.0, command_timeout=None, takeoff_timeout=None,
    )  # fmt: skip
    base.update(kw)
    return argparse.Namespace(**base)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    to=NUMBERISH,
    yaw=NUMBERISH,
    nums=st.dictionaries(
        st.sampled_from(["takeoff_alt", "duration", "max_speed", "max_thrust", "max_tilt", "rate",
                         "hold_s", "identify_timeout", "ready_timeout", "min_altitude",
                         "max_distance", "command_timeout", "takeoff_timeout"]),
        ANY_FLOAT, max_size=4),
    connect=st.one_of(TEXT, st.builds(lambda s, p: f"{s}:127.0.0.1:{p}",
                                      st.sampled_from(["udpin", "udpout", "tcp", "tcpin", "x"]),
                                      st.integers(-5, 70000))),
)  # fmt: skip
def test_fly_argument_handling_never_raises_anything_but_a_clean_error(to, yaw, nums, connect):
    args = _fly_args(to=to, yaw=yaw, connect=connect, **nums)
    with contextlib.suppress(MavtrajError):
        options_from_args(args)
        check_outputs(args)
    with contextlib.suppress(MavtrajError):
        check_connection(connect)


@settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(
    flags=st.dictionaries(
        st.sampled_from(["--mass", "--drag", "--time-weight", "--gravity", "--duration",
                         "--max-speed", "--max-thrust", "--max-tilt", "--wind", "--pareto",
                         "--pareto-range", "--from", "--to"]),
        NUMBERISH, max_size=5),
)  # fmt: skip
def test_plan_cli_never_shows_a_traceback(flags, capsys):
    capsys.readouterr()  # the fixture is shared by the examples: start clean
    argv = ["plan", "--from", "0,0,0", "--to", "10,2,-5", "--mass", "1.4"]
    for k, v in flags.items():
        argv += [f"{k}={v}"]
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse: usage error (e.g. --pareto not an int), exit 2
        assert exc.code == 2
        return
    out, err = capsys.readouterr()
    assert rc in (0, 1, 2)
    if rc == 2:
        assert len(err.strip().splitlines()) == 1, err
    if rc == 0 and "--json" in argv:
        json.loads(out)


JSONISH = st.recursive(
    st.one_of(st.none(), st.booleans(), st.floats(allow_nan=False, allow_infinity=False),
              st.integers(-10**6, 10**6), TEXT),
    lambda children: st.one_of(st.lists(children, max_size=4),
                               st.dictionaries(TEXT, children, max_size=4)),
    max_leaves=12,
)  # fmt: skip
PROBLEM = {
    "start": {"position_m": [0, 0, 0], "velocity_m_s": [0, 0, 0]},
    "goal": {"position_m": [10, 2, -5], "velocity_m_s": [0, 0, 0]},
    "vehicle": {"mass_kg": 1.4, "drag_kg_s": 0.08, "time_weight": 10.0,
                "gravity_m_s2": [0, 0, 9.81], "wind_m_s": [0, 0, 0], "aero": None},
    "duration_s": None, "max_speed_m_s": None, "max_thrust_n": None, "max_tilt_deg": None,
    "method": "auto", "long_haul_tol_m": 1e-6,
}  # fmt: skip


@settings(
    max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    doc=st.one_of(
        JSONISH,
        st.builds(lambda path, val: _replace(PROBLEM, path, val),
                  st.sampled_from([("duration_s",), ("vehicle",), ("vehicle", "mass_kg"),
                                   ("start", "position_m"), ("goal",), ("method",),
                                   ("max_tilt_deg",), ("vehicle", "gravity_m_s2"),
                                   ("vehicle", "aero")]),
                  JSONISH),
    ),
)  # fmt: skip
def test_problem_files_never_show_a_traceback(doc, tmp_path, capsys):
    capsys.readouterr()
    path = tmp_path / "p.json"
    path.write_text(json.dumps(doc), encoding="utf-8")
    rc = main(["plan", "--problem", str(path), "--json"])
    _, err = capsys.readouterr()
    assert rc in (0, 1, 2)
    if rc == 2:
        assert len(err.strip().splitlines()) == 1, err


def _replace(doc, path, value):
    out = json.loads(json.dumps(doc))
    d = out
    for k in path[:-1]:
        d = d[k]
    d[path[-1]] = value
    return out


@settings(
    max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    raw=st.one_of(
        st.binary(max_size=200),
        st.builds(lambda k, v: f"[vehicle]\nmass_kg = 1.4\n{k} = {v}\n".encode(),
                  st.sampled_from(["drag_kg_s", "gravity_m_s2", "max_speed_m_s", "max_tilt_deg",
                                   "name", "drag_model", "unknown_key"]),
                  st.sampled_from(["1e308", "-1", "nan", "inf", "true", '"3"', "[1,2]", "0",
                                   "1e-300", "{a=1}"])),
    ),
)  # fmt: skip
def test_profile_loading_never_shows_a_traceback(raw, tmp_path):
    path = Path(tmp_path) / "v.toml"
    path.write_bytes(raw)
    try:
        prof = load_vehicle(path)
    except MavtrajError:
        return
    prof.vehicle("ned")  # a profile that loads builds a vehicle


def test_non_utf8_files_are_one_line_errors(tmp_path, capsys):
    bad = tmp_path / "bad.bin"
    bad.write_bytes(b"\xff\xfe\x00garbage\x80")
    assert main(["plan", "--problem", str(bad)]) == 2
    assert "UTF-8" in capsys.readouterr().err
    assert main(["plan", "--vehicle", str(bad), "--from", "0,0,0", "--to", "1,0,0"]) == 2
    assert "UTF-8" in capsys.readouterr().err
    with pytest.raises(MavtrajError):
        load_vehicle(bad)


FLY_FLAGS = ["--to", "--takeoff-alt", "--duration", "--max-speed", "--max-thrust", "--max-tilt",
             "--rate", "--yaw", "--hold-s", "--identify-timeout", "--ready-timeout",
             "--command-timeout", "--takeoff-timeout", "--min-altitude", "--max-distance",
             "--system-id", "--plot", "--record", "--vehicle", "--frame", "--on-end",
             "--clock"]  # fmt: skip


@settings(max_examples=300, deadline=None)
@given(
    flags=st.dictionaries(st.sampled_from(FLY_FLAGS), NUMBERISH, max_size=5),
    connect=st.one_of(TEXT, st.just("udpout:127.0.0.1:9")),
)
def test_the_fly_parser_and_its_checks_never_show_a_traceback(flags, connect):
    """The real argparse parser of ``mavtraj fly``, then everything checked before connecting
    (options, output paths, the connection string): a clean error or a usage exit, nothing
    else."""
    from mavtraj.cli import _join_negative_values, build_parser

    argv = ["fly", f"--connect={connect}", "--autopilot", "px4", "--to", "1,0,-2"]
    argv += [f"{k}={v}" for k, v in flags.items()]
    try:
        args = build_parser().parse_args(_join_negative_values(argv))
    except SystemExit as exc:
        assert exc.code == 2
        return
    with contextlib.suppress(MavtrajError):
        options_from_args(args)
    with contextlib.suppress(MavtrajError):
        check_outputs(args)
    with contextlib.suppress(MavtrajError):
        check_connection(args.connect)
