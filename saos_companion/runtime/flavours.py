"""What differs between a PX4 and an ArduPlane autopilot, as far as the companion can tell.

Mode numbers, the mode that accepts SET_ATTITUDE_TARGET, what happens when setpoints stop, and
which messages carry AoA and the pose: PX4's custom modes (``src/modules/commander/px4_custom_mode.h``:
main mode << 16 | sub mode << 24), OFFBOARD and its loss timeout ``COM_OF_LOSS_T`` (PX4 parameter
reference, default 1 s); ArduPlane's mode numbers (``ArduPlane/mode.h``), GUIDED as the only mode that
flies SET_ATTITUDE_TARGET and its hard-coded 3 s per-axis timeout (``ArduPlane/GCS_Mavlink.cpp``,
``mode_guided.cpp``), AOA_SSA from ArduPilot. The numbers are checked against pymavlink's own tables
(tests/test_ground_stations.py). The companion decodes the
autopilot's HEARTBEAT with these tables and the simulated autopilot (``sitl.autopilot``) behaves by
them, so both ends agree by construction.
"""

from __future__ import annotations

from dataclasses import dataclass

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128


@dataclass(frozen=True)
class Flavour:
    name: str
    autopilot_id: int
    modes: dict[str, int]            # name -> HEARTBEAT custom_mode
    accepting_mode: str              # the mode in which SET_ATTITUDE_TARGET is flown
    fallback_mode: str               # where the autopilot goes when setpoints stop (PX4) / stays (Plane)
    setpoint_timeout_s: float        # PX4 COM_OF_LOSS_T default; ArduPlane's hard-coded 3 s
    leaves_mode_on_loss: bool        # PX4 leaves OFFBOARD; ArduPlane stays in GUIDED, axes revert
    aoa_message: str                 # AOA_SSA (deg) or NAMED_VALUE_FLOAT "AOA" (deg)
    echoes_attitude_target: bool

    def mode_name(self, custom_mode: int) -> str:
        for name, value in self.modes.items():
            if value == custom_mode:
                return name
        return f"MODE_{custom_mode}"


def _px4(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


PX4 = Flavour(
    name="px4", autopilot_id=MAV_AUTOPILOT_PX4,
    modes={"MANUAL": _px4(1), "ALTCTL": _px4(2), "POSCTL": _px4(3), "HOLD": _px4(4, 3), "OFFBOARD": _px4(6),
           "STABILIZED": _px4(7)},
    accepting_mode="OFFBOARD", fallback_mode="HOLD", setpoint_timeout_s=1.0, leaves_mode_on_loss=True,
    aoa_message="NAMED_VALUE_FLOAT", echoes_attitude_target=True)

ARDUPLANE = Flavour(
    name="ardupilot", autopilot_id=MAV_AUTOPILOT_ARDUPILOTMEGA,
    modes={"MANUAL": 0, "FBWA": 5, "AUTO": 10, "RTL": 11, "LOITER": 12, "GUIDED": 15},
    accepting_mode="GUIDED", fallback_mode="LOITER", setpoint_timeout_s=3.0, leaves_mode_on_loss=False,
    aoa_message="AOA_SSA", echoes_attitude_target=False)

FLAVOURS = {"px4": PX4, "ardupilot": ARDUPLANE}


def flavour_of_autopilot(autopilot_id: int) -> Flavour | None:
    for f in FLAVOURS.values():
        if f.autopilot_id == autopilot_id:
            return f
    return None
