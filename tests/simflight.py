"""The companion and the simulated autopilot in one process on simulated time: no sockets, no sleeps.

``SimFlight`` steps the SITL's vehicle — plant, wind, sensors, modes, setpoint-loss behaviour, fault
injection and MAVLink encoding: ``sitl.autopilot.server.SitlServer`` with its sockets replaced by a
wire in memory — and the companion's shell (``Companion.tick``) on one fake clock, the plant at its
rate and the companion at its own. What passes between them are real MAVLink frames: the vehicle's
into the companion's ``MemoryLink`` (stamped on arrival with the fake clock), the companion's back
into the vehicle's parser, both through the SITL's own loss and delay. A ground station is a
MAVLink encoder with system id 255 whose frames reach the companion as the autopilot routes them.
"""

from __future__ import annotations

import heapq
import math
import os

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mav  # noqa: E402

from saos_companion.runtime.companion import Companion  # noqa: E402
from saos_companion.runtime.config import load_companion_config  # noqa: E402
from saos_companion.runtime.link import MemoryLink  # noqa: E402
from saos_companion.runtime.sdnotify import Notifier  # noqa: E402
from saos_companion.runtime.supervisor import State  # noqa: E402
from sitl.autopilot.config import load_sitl_config  # noqa: E402
from sitl.autopilot.server import SitlServer, _Port  # noqa: E402

T0_NS = 1_000_000_000_000          # the fake monotonic clock starts here (any value: only differences count)


class FakeClock:
    def __init__(self, t_ns: int = T0_NS):
        self.t_ns = t_ns

    def __call__(self) -> int:
        return self.t_ns


class _Wire:
    """The SITL port's socket: ``sendto`` hands the datagram to the companion's link."""

    def __init__(self, deliver):
        self.deliver = deliver

    def sendto(self, data, peer):
        self.deliver(bytes(data))


class MemoryAutopilot(SitlServer):
    """``saos sitl`` on the fake clock, its companion port a wire in memory."""

    def __init__(self, cfg, clock: FakeClock, deliver):
        super().__init__(cfg)           # with the pty transport and no GCS port: a pseudo-terminal, no socket
        for p in self.ports:            # ... which the wire replaces
            self.selector.unregister(p.fd)
            os.close(p.fd)
            os.close(p.slave_fd)
        self.clock, self.start_ns = clock, clock()
        self.ports = [_Port("companion", _Wire(deliver), self._parser(), peer="memory")]

    def now(self) -> float:
        return (self.clock() - self.start_ns) / 1e9

    def from_companion(self, datagram: bytes) -> None:
        """A datagram from the companion, through the link's faults (as the server's socket reader does)."""
        port = self.ports[0]
        if self._lost():
            port.stats.dropped_in += 1
            return
        self.seq += 1
        heapq.heappush(self.inbox, (self.now() + self._delay(), self.seq, port, datagram))

    def step(self) -> None:
        """One plant step: what arrived, the vehicle, what is due (the server's loop body)."""
        self._receive()
        self.vehicle.step()
        self._send_due()
        self._flush()


class GroundStation:
    """Frames from a ground station (system 255), as the autopilot routes them to the companion."""

    def __init__(self, flight: "SimFlight", system: int = 255, component: int = 190):
        self.flight = flight
        self.enc = mav.MAVLink(None, srcSystem=system, srcComponent=component)

    def send(self, msg) -> None:
        self.flight.link.deliver(msg.pack(self.enc))

    def command(self, command: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self.send(self.enc.command_long_encode(1, 191, command, 0, *p))

    def param_set(self, name: str, value: float) -> None:
        self.send(self.enc.param_set_encode(1, 191, name.encode(), value, mav.MAV_PARAM_TYPE_REAL32))

    def replies(self, kind: str) -> list:
        """The companion's messages of ``kind`` addressed to us (COMMAND_ACK) or broadcast (PARAM_VALUE)."""
        return [m for m in self.flight.sent if m.get_type() == kind]


class SimFlight:
    """The SITL (``sitl`` overrides) and a companion (``companion`` overrides) on one fake clock."""

    def __init__(self, flavour: str = "px4", sitl: dict | None = None, companion: dict | None = None,
                 engage: bool = True, log=None, keep: bool = True):
        """``log``: a ``FlightLog``, or a function of the companion config that opens one. ``keep``: False
        keeps neither the tick records nor the sent messages (a long flight that measures the process's
        memory: kept, they grow it by ~6 kB a tick)."""
        self.clock = FakeClock()
        s_over = {"flavour": flavour, "link.companion_transport": "pty", "link.gcs_port": 0, **(sitl or {})}
        c_over = {"engage.mode": "request", **(companion or {})}
        self.cfg = load_companion_config("default", c_over)
        self.sent: list = []                        # every message the companion sent, parsed back
        self._parser = mav.MAVLink(None)
        self._parser.robust_parsing = True
        self.link = MemoryLink(self.cfg.link, self.clock, on_datagram=self._to_vehicle)
        self.sitl = MemoryAutopilot(load_sitl_config("default", s_over), self.clock, self.link.deliver)
        self.log = log(self.cfg) if callable(log) else log
        self.comp = Companion(self.cfg, link=self.link, clock=self.clock, notifier=Notifier(), log=self.log)
        self.vehicle = self.sitl.vehicle
        self.plant_ns = int(round(self.vehicle.dt * 1e9))
        self.next_plant = self.next_tick = self.clock()
        self.ticks = 0
        self.keep = keep
        self.records: list = []                     # every tick's TickRecord (the last one only, keep=False)
        self.companion_alive = True                 # False: the companion stops (no more ticks)
        if engage:
            self.comp.request_engage()

    def _to_vehicle(self, data: bytes) -> None:
        sent = self._parser.parse_buffer(data) or []
        if self.keep:
            self.sent += sent
        self.sitl.from_companion(data)

    @property
    def t_s(self) -> float:
        return (self.clock() - self.sitl.start_ns) / 1e9

    def step(self) -> None:
        """The next event on the fake clock: a plant step or a companion tick."""
        if self.next_plant <= self.next_tick:
            self.clock.t_ns = self.next_plant
            self.sitl.step()
            self.next_plant += self.plant_ns
        else:
            self.clock.t_ns = self.next_tick
            if self.companion_alive:
                record = self.comp.tick(self.next_tick).record
                if self.keep:
                    self.records.append(record)
                else:
                    self.records[:] = [record]
                self.ticks += 1
            self.next_tick += self.comp.period_ns

    def run(self, seconds: float, until=None) -> bool:
        """``seconds`` of simulated time, or until ``until()`` holds (checked after every tick): whether it did."""
        end = self.clock() + int(seconds * 1e9)
        while self.clock() < end:
            ticks, plant_t = self.ticks, self.next_plant
            self.step()
            if until is not None and (self.ticks != ticks or self.next_plant != plant_t) and until():
                return True
        return until is None

    # --- what tests look at -------------------------------------------------------------------

    @property
    def engaged(self) -> bool:
        return self.comp.supervisor.state == State.ENGAGED

    def error_m(self) -> float:
        s = self.vehicle.plant.state
        return math.dist((float(s.x[0]), float(s.y[0]), float(s.z[0])), self.comp.ref.position_ned_m)

    def setpoints(self) -> list:
        return [m for m in self.sent if m.get_type() == "SET_ATTITUDE_TARGET"]
