"""``mavtraj mission download`` against both mocks over loopback, and its route file read back
by ``mavtraj plan --route`` (the user's path: download, then plan)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pymap3d
import pytest

# imported before any test client loads the "common" dialect: mavlink_link binds
# M = mavutil.mavlink (the dialect current at its import; see the report to the lead)
import mavtraj.link.mavlink_link  # noqa: F401
from mavtraj.cli import main
from sitl_mocks import ArduPilotMock, MockOptions, Px4Mock
from tests.integration._surface import HOME_ALT, HOME_LAT, HOME_LON, home_item, item
from tests.integration._surface import upload as pymavlink_upload

WP, TAKEOFF, DO_SPEED = 16, 22, 178


def _conn(mock: Any) -> str:
    kind = mock.link_description.split(":", 1)[0]
    return f"udpout:127.0.0.1:{mock.port}" if kind == "udpin" else f"tcp:127.0.0.1:{mock.port}"


def _upload(mock: Any, mav_client: Any, body: list[dict[str, Any]]) -> list[dict[str, Any]]:
    items = body
    if mock.AUTOPILOT_NAME == "ardupilot":
        items = [home_item()] + [dict(it, seq=it["seq"] + 1) for it in body]
    client = mav_client(mock)
    client.heartbeat()
    assert pymavlink_upload(client, items) == 0
    client.close()
    return items


@pytest.mark.parametrize("kind", ["px4", "ardupilot"])
def test_download_to_route_file_then_plan_it(kind: str, mav_client, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    body = [
        item(0, WP, 10.0, 0.0, 5.0),
        item(1, WP, 10.0, 10.0, 5.0, params=(2.0, 0.0, 0.0, 0.0)),
        item(2, WP, 0.0, 10.0, 7.0),
    ]
    cls = Px4Mock if kind == "px4" else ArduPilotMock
    route_file = tmp_path / "mission.toml"
    with cls(options=MockOptions(speedup=4.0, seed=2)) as mock:
        items = _upload(mock, mav_client, body)
        rc = main(["mission", "download", "--connect", _conn(mock), "--autopilot", kind,
                   "--json", "--route-out", str(route_file)])  # fmt: skip
    out = capsys.readouterr().out
    assert rc == 0
    doc = json.loads(out)
    assert [it["seq"] for it in doc["items"]] == [it["seq"] for it in items]
    assert doc["refused"] == [] and doc["error"] is None
    wps = doc["route"]["waypoints"]
    assert [w["mission_seq"] for w in wps] == [None] + [it["seq"] for it in items[-3:]]
    for w, up in zip(wps[1:], items[-3:], strict=True):
        exp = pymap3d.geodetic2ned(up["x"] / 1e7, up["y"] / 1e7, HOME_ALT + up["z"], HOME_LAT,
                                   HOME_LON, HOME_ALT)  # fmt: skip
        np.testing.assert_allclose(w["position_ned_m"], exp, atol=0.01)
    assert [w["stop"] for w in wps] == [False, False, True, False]
    assert wps[2]["hold_s"] == 2.0
    assert abs(wps[0]["position_ned_m"][2]) < 0.5  # the start: the vehicle on the ground
    # the file plans as written
    rc = main(["plan", "--route", str(route_file), "--vehicle",
               "configs/vehicles/dji_phantom4pro.toml", "--json"])  # fmt: skip
    plan = json.loads(capsys.readouterr().out)
    assert rc == 0 and plan["status"] in ("ok", "limit_binding")
    assert len(plan["legs"]) == 3


def test_unsupported_item_exit_3_with_the_items_listed(mav_client, capsys) -> None:  # type: ignore[no-untyped-def]
    body = [item(0, WP, 10.0, 0.0, 5.0), item(1, DO_SPEED, params=(1.0, 3.0, -1.0, 0.0))]
    with Px4Mock(options=MockOptions(speedup=4.0, seed=2)) as mock:
        _upload(mock, mav_client, body)
        rc = main(["mission", "download", "--connect", _conn(mock), "--autopilot", "px4"])
    cap = capsys.readouterr()
    assert rc == 3
    assert "MAV_CMD_DO_CHANGE_SPEED" in cap.out  # the item is printed
    assert "item 1 (MAV_CMD_DO_CHANGE_SPEED): not supported" in cap.err
    assert "Traceback" not in cap.err


def test_bad_flags_are_clear_errors(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    base = ["mission", "download", "--autopilot", "px4"]
    assert main([*base, "--connect", "udpout:127.0.0.1:99999"]) == 2
    assert "--connect" in capsys.readouterr().err
    assert main([*base, "--connect", "udpout:127.0.0.1:9", "--timeout", "inf"]) == 2
    assert "--timeout must be finite" in capsys.readouterr().err
    assert main([*base, "--connect", "udpout:127.0.0.1:9", "--route-out", str(tmp_path)]) == 2
    assert "is a directory" in capsys.readouterr().err
    assert main([*base, "--connect", "udpout:127.0.0.1:9", "--timeout", "0.5"]) == 4
    assert "no autopilot HEARTBEAT" in capsys.readouterr().err
