"""The live terminal view of ``saos run`` and its keyboard: presets, engage, reference moves, quit."""

from __future__ import annotations

import math
import os
import select
import sys
import threading

import numpy as np
from rich.console import Group
from rich.live import Live
from rich.table import Table
from rich.text import Text

from ..control.indi import MODE_NAMES
from ..control.presets import FLYABLE_PRESETS
from .companion import Companion
from .operator import Engage, MoveReference, Search, SetPreset

KEYS = (f"1-{len(FLYABLE_PRESETS)} preset (" + ", ".join(f"{i + 1} {p}" for i, p in enumerate(FLYABLE_PRESETS))
        + ")  e engage  "
        "w/s x+-  a/d y+-  r/f up/down 0.1 m  g search start/pause  x search reset  q quit")
STEP_M = 0.1


class LiveView:
    """Rendered by rich's own refresh thread, so the control loop never pays for drawing. It shows the
    last tick's record (immutable), so a frame never mixes two ticks."""

    def __init__(self, comp: Companion):
        self.comp = comp

    def __rich__(self):
        try:
            return render(self.comp)
        except RuntimeError:          # a deque grew while we copied it: draw the next time
            return Text("...")


def render(comp: Companion) -> Group:
    t = Table(show_header=False, box=None, pad_edge=False)
    t.add_column(style="bold")
    t.add_column()
    r = comp.status
    if r is None:
        return Group(Text("starting ..."), Text(KEYS, style="dim"))
    f = r.flavour
    mode = f.mode_name(r.autopilot_mode) if f else "-"
    t.add_row("supervisor", f"{r.state.value}  {r.reason}")
    t.add_row("autopilot", f"{f.name if f else 'not heard'}  mode {mode}  {'ARMED' if r.armed else 'disarmed'}")
    out = r.output
    alloc = MODE_NAMES.get(int(out.record.mode), "?") if out is not None else "-"
    t.add_row("preset", f"{r.preset}   allocation {alloc}")
    if out is not None:
        t.add_row("command", f"roll {math.degrees(out.roll_rad):6.1f} deg  pitch {math.degrees(out.pitch_rad):6.1f} deg  "
                             f"throttle {100 * out.throttle:5.1f} %")
    if r.position_ned_m is not None:
        p = np.array(r.position_ned_m)
        e = p - np.array(r.reference_ned_m)
        t.add_row("position", f"({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}) m   error ({e[0]:+.3f}, {e[1]:+.3f}, {e[2]:+.3f}) m")
    sr = r.search
    t.add_row("search", f"{sr.state}  steps {sr.steps}  mean cost {sr.mean_cost:.3f}  best {sr.best_cost:.3f}")
    st = comp.stats
    pe = st.period_error_us.last(500) if st.period_error_us else np.zeros(1)
    t.add_row("loop", f"{comp.aircraft.controller.rate_hz:g} Hz  ticks {st.ticks}  overruns {st.overruns}  "
                      f"period error p99 {np.percentile(pe, 99):.0f} us")
    ls = comp.link.stats
    t.add_row("link", f"rx {ls.received} msgs {ls.bytes_received / 1024:.0f} KiB (autopilot {ls.from_autopilot}, "
                      f"foreign {ls.foreign}, bad {ls.bad_data}, lost {ls.sequence_gaps})  setpoints {ls.sent_setpoints}"
                      f"  rejected {sum(comp.telemetry.rejected.values())}")
    events = Text("\n".join(f"{e.t_s:7.2f} s  {e.source}: {e.text}" for e in comp.events[-6:]))
    return Group(t, Text(KEYS, style="dim"), events)


class Keyboard:
    """Reads single keys from a terminal in cbreak mode (no-op when stdin is not a terminal)."""

    def __init__(self, comp: Companion):
        self.comp = comp
        self.enabled = sys.stdin.isatty()
        self.thread = None
        self.saved = None

    def __enter__(self):
        if self.enabled:
            import termios
            import tty
            fd = sys.stdin.fileno()
            self.saved = termios.tcgetattr(fd)
            tty.setcbreak(fd)
            self.thread = threading.Thread(target=self._read, daemon=True)
            self.thread.start()
        return self

    def __exit__(self, *exc):
        if self.saved is not None:
            import termios
            termios.tcsetattr(sys.stdin.fileno(), termios.TCSADRAIN, self.saved)

    def _read(self):
        fd = sys.stdin.fileno()
        while not self.comp.stop_event.is_set():
            ready, _, _ = select.select([fd], [], [], 0.2)
            if ready:
                handle_key(self.comp, os.read(fd, 1).decode(errors="ignore"))


MOVES = {"w": (STEP_M, 0.0, 0.0), "s": (-STEP_M, 0.0, 0.0), "a": (0.0, -STEP_M, 0.0), "d": (0.0, STEP_M, 0.0),
         "r": (0.0, 0.0, -STEP_M), "f": (0.0, 0.0, STEP_M)}


def handle_key(comp: Companion, key: str) -> None:
    """One key, on the keyboard's thread: a command posted to the loop's queue (never the state itself)."""
    source = "keyboard"
    if key and key.isdigit() and 1 <= int(key) <= len(FLYABLE_PRESETS):
        comp.post(SetPreset(FLYABLE_PRESETS[int(key) - 1], source))
    elif key == "e":
        comp.post(Engage(source))
    elif key == "q":
        comp.stop()
    elif key == "g":
        comp.post(Search("toggle", source))
    elif key == "x":
        comp.post(Search("reset", source))
    elif key in MOVES:                   # relative to the reference in force when the loop applies it
        comp.post(MoveReference(MOVES[key], source, relative=True))


def run_with_view(comp: Companion, duration_s: float | None, console) -> None:
    with Keyboard(comp), Live(LiveView(comp), console=console, refresh_per_second=4, transient=False):
        comp.run(duration_s)
