"""The 3D scene of the live view and the flight log (Foxglove ``SceneUpdate``), built from plain geometry.

``SceneGeometry`` is what the companion knows of the place it flies in, in NED metres: surfaces (the
ramp), outlines (the jet), the zero-throttle soaring region as cells of vertical slices (where the
feasibility map's excess updraft lies within its band), and wind arrows on a coarse grid. It comes from a
scene file (JSON; ``saos sitl scene`` writes one from the simulated field, and the package ships the
bundled tunnel's for each bundled aircraft), so ``saos run`` needs no simulator; the simulator's own
commands compute it from the field they fly. Without one, the scene is what the companion itself knows:
its flight box, the reference and the trail.

Entities, all in the frame ``ned`` (the flight log's): on ``/scene`` the static ones (``ramp``, ``jet``,
``soaring_region``, ``wind``, ``flight_box``), written once at the start of a log and repeated to live
clients; on ``/scene/live`` the moving ones (``reference``, ``search`` — where the reference has been —
``trail`` and the ``label`` riding with the aircraft), from the ticks. ``/scene/frames`` holds a frame
``world`` with z up (north, west, up), so a 3D panel that follows ``world`` shows the tunnel the right
way up. Everything here is pure: no I/O but the scene file's reading and writing.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from ..control.indi import MODE_NAMES
from ..flightlog.writer import stamp
from ..params import ConfigError

FORMAT = "saos-scene/1"
FRAME = "ned"
WORLD = "world"
SCENE_TOPIC, LIVE_TOPIC, FRAMES_TOPIC = "/scene", "/scene/live", "/scene/frames"
SCENES_DIR = Path(__file__).resolve().parent.parent / "data" / "scenes"     # package data, as the polar is
ARROW_S_PER_M = 0.025       # a wind arrow is this long per m/s of wind (10 m/s: 0.25 m)
UPDRAFT_FULL_MPS = 2.0      # a wind arrow's colour saturates at this updraft (or sink)

Point = tuple[float, float, float]


@dataclass(frozen=True)
class SceneGeometry:
    description: str = ""
    surfaces: tuple[tuple[Point, ...], ...] = ()          # planar convex polygons (the ramp)
    outlines: tuple[tuple[Point, ...], ...] = ()          # polylines (the jet's edges)
    region: tuple[tuple[Point, Point, Point, Point], ...] = ()   # quads of the zero-throttle soaring region
    wind: tuple[tuple[Point, Point], ...] = ()            # (point, wind vector [m/s], NED)
    source: dict[str, str] = field(default_factory=dict)  # where it came from (aircraft, field, band, ...)


# --- the scene file --------------------------------------------------------------------------------

def _r(v: float) -> float:
    return round(float(v), 4)


def to_json(g: SceneGeometry) -> dict:
    pts = lambda seq: [[_r(c) for c in p] for p in seq]  # noqa: E731
    return {"format": FORMAT, "description": g.description, "source": dict(g.source), "frame": FRAME,
            "surfaces": [pts(s) for s in g.surfaces], "outlines": [pts(o) for o in g.outlines],
            "region": [pts(q) for q in g.region], "wind": [pts(pv) for pv in g.wind]}


def save_scene(g: SceneGeometry, path: str | Path) -> None:
    Path(path).write_text(json.dumps(to_json(g), separators=(",", ":")) + "\n")


def _points(where: str, value: Any, n: int | None = None, least: int = 1) -> tuple[Point, ...]:
    if not isinstance(value, list) or (n is not None and len(value) != n) or len(value) < least:
        raise ValueError(f"{where}: expected a list of {n or f'at least {least}'} points")
    out = []
    for k, p in enumerate(value):
        if (not isinstance(p, list) or len(p) != 3 or not all(isinstance(c, (int, float)) and not isinstance(c, bool)
                                                               and math.isfinite(c) for c in p)):
            raise ValueError(f"{where}[{k}]: expected three finite numbers [x, y, z], got {p!r}")
        out.append((float(p[0]), float(p[1]), float(p[2])))
    return tuple(out)


def from_json(data: Any) -> SceneGeometry:
    """The geometry of a parsed scene file; ValueError naming the key for anything else."""
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValueError(f"format: expected {FORMAT!r} (a file written by `saos sitl scene`)")
    if data.get("frame", FRAME) != FRAME:
        raise ValueError(f"frame: expected {FRAME!r}, got {data.get('frame')!r}")
    lists = {}
    for key in ("surfaces", "outlines", "region", "wind"):
        v = data.get(key, [])
        if not isinstance(v, list):
            raise ValueError(f"{key}: expected a list")
        lists[key] = v
    source = data.get("source", {})
    if not isinstance(source, dict):
        raise ValueError("source: expected a mapping")
    return SceneGeometry(
        str(data.get("description", "")),
        tuple(_points(f"surfaces[{i}]", s, least=3) for i, s in enumerate(lists["surfaces"])),
        tuple(_points(f"outlines[{i}]", s, least=2) for i, s in enumerate(lists["outlines"])),
        tuple(_points(f"region[{i}]", s, n=4) for i, s in enumerate(lists["region"])),   # type: ignore[misc]
        tuple(_points(f"wind[{i}]", s, n=2) for i, s in enumerate(lists["wind"])),       # type: ignore[misc]
        {str(k): str(v) for k, v in source.items()})


def bundled_scenes() -> list[str]:
    return sorted(p.stem for p in SCENES_DIR.glob("*.json"))


def resolve_scene(name_or_path: str) -> Path:
    """A path as given, or a bundled scene by name (``ojf_ramp-eclipson_c``)."""
    path = Path(name_or_path)
    if path.exists() or path.suffix or len(path.parts) > 1:
        return path
    return SCENES_DIR / f"{name_or_path}.json"


def load_scene(name_or_path: str, key: str = "live.scene") -> SceneGeometry:
    """A scene file or a bundled scene; one-line ConfigError naming ``key`` and the file otherwise."""
    path = resolve_scene(name_or_path)
    try:
        data = json.loads(path.read_text())
    except OSError as exc:
        known = ", ".join(bundled_scenes())
        raise ConfigError([f"{key}: {name_or_path}: cannot read the scene file ({exc.strerror or exc}); bundled "
                           f"scenes: {known}"]) from None
    except ValueError as exc:
        raise ConfigError([f"{key}: {path}: not JSON ({exc})"]) from None
    try:
        return from_json(data)
    except ValueError as exc:
        raise ConfigError([f"{key}: {path}: {exc}"]) from None


# --- primitives ------------------------------------------------------------------------------------

IDENTITY = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
ORIGIN = {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": IDENTITY}
FOREVER = {"sec": 0, "nsec": 0}
LINE_STRIP, LINE_LOOP, LINE_LIST = 0, 1, 2


def rgba(r: float, g: float, b: float, a: float = 1.0) -> dict:
    return {"r": r, "g": g, "b": b, "a": a}


def _xyz(p: Sequence[float]) -> dict:
    return {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])}


def _pose(p: Sequence[float], q: dict = IDENTITY) -> dict:
    return {"position": _xyz(p), "orientation": q}


def entity(eid: str, t_ns: int, frame: str = FRAME, frame_locked: bool = False, **primitives: list) -> dict:
    """A foxglove.SceneEntity with every field Foxglove's schema requires (lifetime 0: until replaced)."""
    e = {"timestamp": stamp(t_ns), "frame_id": frame, "id": eid, "lifetime": FOREVER, "frame_locked": frame_locked,
         "metadata": []}
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        e[kind] = primitives.pop(kind, [])
    if primitives:
        raise TypeError(f"unknown primitive lists {sorted(primitives)}")
    return e


def line(points: Sequence[Sequence[float]], color: dict, kind: int = LINE_STRIP, thickness: float = 2.0) -> dict:
    """Lines ``thickness`` pixels wide whatever the zoom."""
    return {"type": kind, "pose": ORIGIN, "thickness": thickness, "scale_invariant": True,
            "points": [_xyz(p) for p in points], "color": color, "colors": [], "indices": []}


def triangles(polygons: Sequence[Sequence[Sequence[float]]], color: dict) -> dict:
    """One triangle list of convex polygons (each a fan from its first corner)."""
    pts = []
    for poly in polygons:
        for k in range(1, len(poly) - 1):
            pts += [_xyz(poly[0]), _xyz(poly[k]), _xyz(poly[k + 1])]
    return {"pose": ORIGIN, "points": pts, "color": color, "colors": [], "indices": []}


def sphere(p: Sequence[float], diameter: float, color: dict) -> dict:
    return {"pose": _pose(p), "size": {"x": diameter, "y": diameter, "z": diameter}, "color": color}


def text(p: Sequence[float], words: str, color: dict, size_px: float = 14.0) -> dict:
    return {"pose": _pose(p), "billboard": True, "font_size": size_px, "scale_invariant": True, "color": color,
            "text": words}


def _towards(d: Sequence[float]) -> dict:
    """The rotation that turns +x into the unit vector ``d`` (an arrow's orientation)."""
    w, x, y, z = 1.0 + d[0], 0.0, -d[2], d[1]
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if n < 1e-9:                      # d = -x: half a turn about z
        return {"x": 0.0, "y": 0.0, "z": 1.0, "w": 0.0}
    return {"x": x / n, "y": y / n, "z": z / n, "w": w / n}


def arrow(p: Sequence[float], v: Sequence[float], color: dict, scale_s: float = ARROW_S_PER_M) -> dict | None:
    speed = math.sqrt(sum(c * c for c in v))
    if not speed > 1e-6:
        return None
    length = speed * scale_s
    head = min(0.3 * length, 0.06)
    return {"pose": _pose(p, _towards([c / speed for c in v])), "shaft_length": length - head,
            "shaft_diameter": 0.012, "head_length": head, "head_diameter": 0.035, "color": color}


# --- the static scene ------------------------------------------------------------------------------

RAMP = rgba(0.55, 0.55, 0.6, 0.95)
JET = rgba(0.35, 0.65, 1.0, 0.9)
REGION = rgba(0.1, 0.85, 0.35, 0.45)
BOX = rgba(1.0, 0.6, 0.1, 0.8)
REFERENCE = rgba(1.0, 0.1, 0.8, 1.0)
SEARCH = rgba(1.0, 0.5, 0.9, 0.8)
TRAIL = rgba(1.0, 0.9, 0.2, 0.9)
LABEL = rgba(1.0, 1.0, 1.0, 1.0)


def wind_color(v: Sequence[float]) -> dict:
    """Red where the air rises, blue where it sinks (NED: up is -z), white when level."""
    up = max(-1.0, min(1.0, -v[2] / UPDRAFT_FULL_MPS))
    return rgba(1.0, 1.0 - abs(up), 1.0 - up, 0.9) if up >= 0 else rgba(1.0 + up, 1.0 + up, 1.0, 0.9)


def box_edges(box: Sequence[float]) -> list[tuple[float, float, float]]:
    """The 12 edges of ``x_min, x_max, y_min, y_max, z_min, z_max`` as a line list (24 points)."""
    x0, x1, y0, y1, z0, z1 = box
    corners = [(x, y, z) for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)]
    edges = [(a, b) for i, a in enumerate(corners) for b in corners[i + 1:]
             if sum(p != q for p, q in zip(a, b)) == 1]
    return [p for e in edges for p in e]


def static_scene(g: SceneGeometry | None, flight_box: Sequence[float] | None, t_ns: int) -> dict:
    """The SceneUpdate of what does not move."""
    ents = []
    if g is not None and g.surfaces:
        ents.append(entity("ramp", t_ns, triangles=[triangles(g.surfaces, RAMP)]))
    if g is not None and g.outlines:
        ents.append(entity("jet", t_ns, lines=[line(o, JET) for o in g.outlines]))
    if g is not None and g.region:
        ents.append(entity("soaring_region", t_ns, triangles=[triangles(g.region, REGION)]))
    if g is not None and g.wind:
        arrows = [a for a in (arrow(p, v, wind_color(v)) for p, v in g.wind) if a is not None]
        ents.append(entity("wind", t_ns, arrows=arrows))
    if flight_box is not None:
        ents.append(entity("flight_box", t_ns, lines=[line(box_edges(flight_box), BOX, LINE_LIST, 1.5)]))
    return {"deletions": [], "entities": ents}


def world_frames(t_ns: int) -> dict:
    """``world`` (x north, y west, z up) as the parent of ``ned``: half a turn about north."""
    return {"transforms": [{"timestamp": stamp(t_ns), "parent_frame_id": WORLD, "child_frame_id": FRAME,
                            "translation": {"x": 0.0, "y": 0.0, "z": 0.0},
                            "rotation": {"x": 1.0, "y": 0.0, "z": 0.0, "w": 0.0}}]}


def start_items(g: SceneGeometry | None, flight_box: Sequence[float] | None, t_ns: int) -> list[tuple[str, int, dict]]:
    """What a log opens with and a live client gets first: the frames and the static scene."""
    return [(FRAMES_TOPIC, t_ns, world_frames(t_ns)), (SCENE_TOPIC, t_ns, static_scene(g, flight_box, t_ns))]


# --- the moving parts ------------------------------------------------------------------------------

def _mm(p: Sequence[float]) -> tuple[float, float, float]:
    return round(float(p[0]), 4), round(float(p[1]), 4), round(float(p[2]), 4)


class LiveScene:
    """The scene's moving parts from the ticks (``recorder.TickBundle``): the reference and where it has been
    (the search's moves, or an operator's), the aircraft's trail over the last ``trail_s`` (a point every
    ``sample_s``), and a label with what the controller does. One SceneUpdate on ``/scene/live`` at most every
    ``period_s`` of flight time, and at once when the reference moves. Deterministic in the ticks: the flight
    log's copy and the live view's, fed the same ticks, write the same entities."""

    def __init__(self, trail_s: float = 20.0, sample_s: float = 0.1, period_s: float = 0.25, moves_kept: int = 200):
        self.trail_n = max(int(trail_s / sample_s), 2)
        self.sample_ns, self.period_ns = int(sample_s * 1e9), int(period_s * 1e9)
        self.moves_kept = moves_kept
        self.trail: list[tuple[float, float, float]] = []
        self.moves: list[tuple[float, float, float]] = []
        self.next_sample_ns: int | None = None
        self.next_update_ns: int | None = None

    def update(self, b) -> list[tuple[str, int, dict]]:
        r = b.record
        t = r.t_ns + b.unix_offset_ns
        moved = not self.moves or self.moves[-1] != _mm(r.reference_ned_m)
        if moved:
            self.moves.append(_mm(r.reference_ned_m))
            del self.moves[:-self.moves_kept]
        if r.position_ned_m is not None and (self.next_sample_ns is None or r.t_ns >= self.next_sample_ns):
            self.trail.append(_mm(r.position_ned_m))     # a tenth of a millimetre: half the JSON, as seen
            del self.trail[:-self.trail_n]
            self.next_sample_ns = r.t_ns + self.sample_ns
        if not moved and self.next_update_ns is not None and r.t_ns < self.next_update_ns:
            return []
        self.next_update_ns = r.t_ns + self.period_ns
        return [(LIVE_TOPIC, t, self._entities(r, t))]

    def _entities(self, r, t: int) -> dict:
        ref = r.reference_ned_m
        ents = [entity("reference", t, spheres=[sphere(ref, 0.08, REFERENCE)],
                       texts=[text((ref[0], ref[1], ref[2] - 0.12), "reference", REFERENCE, 12.0)])]
        if len(self.moves) > 1:
            ents.append(entity("search", t, lines=[line(self.moves, SEARCH, thickness=1.5)],
                               spheres=[sphere(p, 0.03, SEARCH) for p in self.moves[:-1]]))
        if len(self.trail) > 1:
            ents.append(entity("trail", t, lines=[line(self.trail, TRAIL)]))
        out = r.output
        words = f"{r.preset}  {r.state.value}"
        if out is not None:
            words += f"\n{MODE_NAMES.get(int(out.record.mode), '?')}  throttle {100 * out.throttle:.0f} %"
        if r.position_ned_m is not None:     # rides with the aircraft (frame "aircraft" of /tf), above it
            ents.append(entity("label", t, frame="aircraft", frame_locked=True,
                               texts=[text((0.0, 0.0, -0.3), words, LABEL)]))
        return {"deletions": [], "entities": ents}
