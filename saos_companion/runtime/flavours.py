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
MAV_CMD_DO_SET_MODE = 176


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
    streams_before_mode: bool        # PX4 refuses OFFBOARD unless setpoints already flow
    preflight_params: tuple[str, ...]   # the parameters that decide how it treats our setpoints

    def mode_name(self, custom_mode: int) -> str:
        for name, value in self.modes.items():
            if value == custom_mode:
                return name
        return f"MODE_{custom_mode}"

    def set_mode_command(self, mode: str) -> tuple[int, tuple[float, ...]]:
        """COMMAND_LONG (command, params) that asks for ``mode``: ArduPilot takes its mode number in param2."""
        return MAV_CMD_DO_SET_MODE, (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, self.modes[mode])


@dataclass(frozen=True)
class Px4Flavour(Flavour):
    def set_mode_command(self, mode: str) -> tuple[int, tuple[float, ...]]:
        """PX4 takes the main mode in param2 and the sub mode in param3 (its custom_mode main<<16 | sub<<24)."""
        custom = self.modes[mode]
        return MAV_CMD_DO_SET_MODE, (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, (custom >> 16) & 0xFF, (custom >> 24) & 0xFF)


def _px4(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


PX4 = Px4Flavour(
    name="px4", autopilot_id=MAV_AUTOPILOT_PX4,
    modes={"MANUAL": _px4(1), "ALTCTL": _px4(2), "POSCTL": _px4(3), "HOLD": _px4(4, 3), "OFFBOARD": _px4(6),
           "STABILIZED": _px4(7)},
    accepting_mode="OFFBOARD", fallback_mode="HOLD", setpoint_timeout_s=1.0, leaves_mode_on_loss=True,
    aoa_message="NAMED_VALUE_FLOAT", echoes_attitude_target=True, streams_before_mode=True,
    preflight_params=("COM_OF_LOSS_T", "COM_OBL_RC_ACT", "MAV_FWDEXTSP"))

ARDUPLANE = Flavour(
    name="ardupilot", autopilot_id=MAV_AUTOPILOT_ARDUPILOTMEGA,
    modes={"MANUAL": 0, "FBWA": 5, "AUTO": 10, "RTL": 11, "LOITER": 12, "GUIDED": 15},
    accepting_mode="GUIDED", fallback_mode="LOITER", setpoint_timeout_s=3.0, leaves_mode_on_loss=False,
    aoa_message="AOA_SSA", echoes_attitude_target=False, streams_before_mode=False,
    preflight_params=("SYSID_THISMAV", "SERIAL2_PROTOCOL", "TRIM_THROTTLE", "SCHED_LOOP_RATE"))

FLAVOURS = {"px4": PX4, "ardupilot": ARDUPLANE}


def flavour_of_autopilot(autopilot_id: int) -> Flavour | None:
    for f in FLAVOURS.values():
        if f.autopilot_id == autopilot_id:
            return f
    return None
