"""The PARAM client over real loopback MAVLink against both mocks (PX4 bytewise, ArduPilot cast).

Names that exist in the mocks today, plus a name neither has (no reply: given up per name).
The mocks run threaded in real time; the waits are the client's bounded per-try timeouts.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from mavtraj.errors import LinkError
from mavtraj.link.base import AutopilotKind
from mavtraj.link.mavlink_link import MavlinkLink
from mavtraj.link.params import ParamEncoding
from sitl_mocks import ArduPilotMock, MockOptions, Px4Mock

MISSING = "NO_SUCH_PARAM"


@pytest.fixture
def px4_link() -> Iterator[tuple[Px4Mock, MavlinkLink]]:
    with Px4Mock(options=MockOptions(speedup=2.0)) as mock:
        link = MavlinkLink(f"udpout:127.0.0.1:{mock.port}", AutopilotKind.PX4)
        try:
            link.identify(10.0)
            yield mock, link
        finally:
            link.close()


@pytest.fixture
def ardupilot_link() -> Iterator[tuple[ArduPilotMock, MavlinkLink]]:
    with ArduPilotMock(options=MockOptions(speedup=2.0)) as mock:
        link = MavlinkLink(f"tcp:127.0.0.1:{mock.port}", AutopilotKind.ARDUPILOT)
        try:
            link.identify(10.0)
            yield mock, link
        finally:
            link.close()


def test_px4_mock_floats_bytewise_ints_and_a_missing_name(px4_link) -> None:  # type: ignore[no-untyped-def]
    mock, link = px4_link
    client = link.param_client()
    assert client.encoding is ParamEncoding.BYTEWISE
    names = ["COM_OF_LOSS_T", "COM_OBL_RC_ACT", MISSING, "MPC_LAND_SPEED", "COM_DISARM_PRFLT"]
    res = client.read(names, per_try_s=0.3, tries=3)
    assert res.missing == (MISSING,)
    assert res.values["COM_OF_LOSS_T"] == pytest.approx(mock.param("COM_OF_LOSS_T"))
    assert res.values["MPC_LAND_SPEED"] == pytest.approx(mock.param("MPC_LAND_SPEED"))
    # an INT32 packed bytewise decodes to the integer (a cast would read a denormal as 0)
    assert res.values["COM_OBL_RC_ACT"] == int(mock.param("COM_OBL_RC_ACT"))
    assert isinstance(res.values["COM_OBL_RC_ACT"], int)
    assert mock.stats()["param_unknown"] == 3  # the missing name was asked 3 times, unanswered
    assert res.requests_sent >= len(names) + 2


def test_ardupilot_mock_cast_ints_and_a_missing_name(ardupilot_link) -> None:  # type: ignore[no-untyped-def]
    mock, link = ardupilot_link
    assert link.param_client().encoding is ParamEncoding.C_CAST
    res = link.read_params(["GUID_TIMEOUT", "LAND_SPEED", "RTL_ALT", MISSING, "FS_GCS_ENABLE"])
    assert res.missing == (MISSING,)
    assert res.values == {
        "GUID_TIMEOUT": pytest.approx(mock.param("GUID_TIMEOUT")),
        "LAND_SPEED": int(mock.param("LAND_SPEED")),
        "RTL_ALT": int(mock.param("RTL_ALT")),
        "FS_GCS_ENABLE": int(mock.param("FS_GCS_ENABLE")),
    }
    assert all(isinstance(res.values[n], int) for n in ("LAND_SPEED", "RTL_ALT"))
    # the default: the missing name is asked 3 times (0.75 s each), then given up
    assert mock.stats()["param_unknown"] == 3


def test_params_before_identify_is_a_link_error() -> None:
    link = MavlinkLink("udpout:127.0.0.1:9", AutopilotKind.PX4)
    with pytest.raises(LinkError, match="before the autopilot was identified"):
        link.param_client()


@pytest.mark.parametrize("which", ["px4", "ardupilot"])
def test_envelope_read_from_the_mocks_tolerates_whatever_they_lack(which, request) -> None:  # type: ignore[no-untyped-def]
    """Today's mocks serve few of the envelope parameters (their full tables are being added):
    the read must end, list every name it did not get, and map only what was served."""
    from mavtraj.envelope import autopilot_limits, envelope_param_names, read_envelope

    mock, link = request.getfixturevalue(f"{which}_link")
    names = envelope_param_names(link.kind)
    env = read_envelope(link)
    served = [n for n in names if n not in env.missing]
    for name in served:  # what was served is what the mock holds
        assert mock.param(name) is not None
    again = autopilot_limits(link.kind, {n: mock.param(n) for n in served})
    assert again.limits == env.limits
    for src in env.sources.values():
        assert src.split(":", 1)[1] in served
    assert set(env.missing) <= set(names)
    assert set(env.missing) == {n for n in names if not _serves(mock, n)}


def _serves(mock, name: str) -> bool:  # type: ignore[no-untyped-def]
    try:
        mock.param(name)
    except KeyError:
        return False
    return True
