"""`saos example`: what each preset decides in three hover situations (until `saos demo` lands).

The aircraft hovers at its reference facing north into a 10 m/s wind. In each situation the
measured state is held for one second (the filters settle) and the last step is shown:
* "too much updraft": it is being pushed up at 0.8 m/s^2 with the motor off;
* "balanced": zero throttle and no acceleration (the soaring equilibrium);
* "too little updraft": it sinks at 0.6 m/s^2 with the motor off.
"""

from __future__ import annotations

from rich.console import Console
from rich.table import Table

from .config import load_aircraft_config
from .control.frames import quat_from_zxy
from .control.indi import MODE_NAMES, ControllerInput, Reference, SaosController
from .control.backend import SCALAR
from .control.presets import PAPER_PRESETS

SITUATIONS = {"too much updraft": -0.8, "balanced": 0.0, "too little updraft": 0.6}
HOLD_S = 1.0
AIRSPEED_MPS = 10.0
PITCH_RAD = 0.02
AOA_RAD = 0.12


def run_example(aircraft: str, console: Console) -> int:
    cfg = load_aircraft_config(aircraft)
    console.print(f"[bold]{cfg.airframe.name}[/]: one controller step per preset after {HOLD_S:g} s "
                  f"of hovering at the reference ({AIRSPEED_MPS:g} m/s airspeed, AoA {AOA_RAD:g} rad)")
    q = quat_from_zxy(0.0, PITCH_RAD, 0.0, SCALAR)
    ref = Reference((0.0, 0.0, -2.0), 0.0)
    for name, accel_down in SITUATIONS.items():
        table = Table("preset", "allocation", "roll [deg]", "pitch [deg]", "throttle [%]", "thrust pinned",
                      title=f"{name} (vertical acceleration {-accel_down:+.1f} m/s^2 up)")
        for preset in PAPER_PRESETS:
            ctrl = SaosController(cfg, preset=preset)
            inp = ControllerInput((0.0, 0.0, -2.0), (0.0, 0.0, 0.0), (0.0, 0.0, accel_down), q,
                                  AIRSPEED_MPS, AOA_RAD, True)
            ctrl.reset(inp, throttle=0.0)
            for _ in range(int(HOLD_S * cfg.controller.rate_hz)):
                result = ctrl.step(inp, ref)
            rec = result.record
            table.add_row(preset, MODE_NAMES[rec.mode], f"{result.roll_rad * 57.2958:+.2f}",
                          f"{result.pitch_rad * 57.2958:+.2f}", f"{result.throttle * 100:.1f}",
                          "yes" if rec.thrust_pinned else "no")
        console.print(table)
    console.print("With thrust pinned at zero, the switching presets solve the reduced 2-axis problem "
                  f"({cfg.controller.switching.reduced_axes}); the others keep asking pitch to serve "
                  "both the longitudinal and the vertical error.")
    return 0
