"""Mock autopilots (PX4-like, ArduPilot-like) that speak real MAVLink 2 over UDP/TCP,
with point-mass physics, a cascaded position controller and seeded fault injection.

    from sitl_mocks import Px4Mock, MockOptions, Faults
    with Px4Mock(link="udpin:127.0.0.1:0", options=MockOptions(speedup=5.0)) as mock:
        client = f"udpout:127.0.0.1:{mock.port}"

Frames: local NED (x north, y east, z down), SI units. See sitl_mocks/README.md.
"""

from sitl_mocks.ardupilot import COPTER_MODES, ArduPilotMock
from sitl_mocks.base import MockAutopilot, Truth
from sitl_mocks.mission import MissionItem
from sitl_mocks.options import (
    FAULT_KINDS,
    Faults,
    MockConfigError,
    MockOptions,
    ScheduledFault,
    VehicleParams,
    load_vehicle,
)
from sitl_mocks.params import ParamError, ParamStore
from sitl_mocks.process import MockProcess
from sitl_mocks.px4 import PX4_MODES, Px4Mock

__all__ = [
    "COPTER_MODES",
    "FAULT_KINDS",
    "PX4_MODES",
    "ArduPilotMock",
    "Faults",
    "MissionItem",
    "MockAutopilot",
    "MockConfigError",
    "MockOptions",
    "MockProcess",
    "ParamError",
    "ParamStore",
    "Px4Mock",
    "ScheduledFault",
    "Truth",
    "VehicleParams",
    "load_vehicle",
]
