"""A picture of the 3D scene without Foxglove: the same SceneUpdate entities drawn with matplotlib.

Used by ``saos log scene`` (the scene as a log recorded it, with the flight's trail) and for the README's
image. Foxglove's 3D panel draws these entities itself; this is a headless stand-in that reads the same
messages, triangles, lines, arrows, spheres and texts, in the frame ``world`` (north, west, up).
"""

from __future__ import annotations

from typing import Iterable, Sequence


def _world(p: dict) -> tuple[float, float, float]:
    """NED to the z-up world of the 3D panel (``scene.world_frames``)."""
    return p["x"], -p["y"], -p["z"]


def _rgba(c: dict) -> tuple[float, float, float, float]:
    return c["r"], c["g"], c["b"], c["a"]


def _rotate(q: dict, v: Sequence[float]) -> tuple[float, float, float]:
    w, x, y, z = q["w"], q["x"], q["y"], q["z"]
    tx, ty, tz = 2 * (y * v[2] - z * v[1]), 2 * (z * v[0] - x * v[2]), 2 * (x * v[1] - y * v[0])
    return (v[0] + w * tx + y * tz - z * ty, v[1] + w * ty + z * tx - x * tz, v[2] + w * tz + x * ty - y * tx)


def render(updates: Iterable[dict], path, title: str = "", extra_lines: Sequence[tuple[str, Sequence, str]] = (),
           skip: Sequence[str] = ("label",)) -> None:
    """PNG of the entities of ``updates`` (later entities of the same id replace earlier ones, as in Foxglove);
    ``extra_lines``: (label, NED points [(x, y, z)], colour) drawn on top (a trail from a log)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    entities: dict[str, dict] = {}
    for u in updates:
        for e in u.get("entities", []):
            entities[e["id"]] = e
    fig = plt.figure(figsize=(9, 6.2), dpi=110)
    ax = fig.add_subplot(projection="3d", computed_zorder=False)   # drawn in order: the path on top
    xs: list[float] = []
    for eid, e in entities.items():
        if eid in skip or e["frame_id"] != "ned":
            continue
        for t in e["triangles"]:
            pts = [_world(p) for p in t["points"]]
            tris = [pts[k:k + 3] for k in range(0, len(pts) - 2, 3)]
            ax.add_collection3d(Poly3DCollection(tris, facecolors=[_rgba(t["color"])], edgecolors="none"))
            xs += [c for p in pts for c in p]
        for ln in e["lines"]:
            pts = [_world(p) for p in ln["points"]]
            if ln["type"] == 2:
                segs = [pts[k:k + 2] for k in range(0, len(pts) - 1, 2)]
            else:
                segs = [pts[k:k + 2] for k in range(len(pts) - 1)] + ([[pts[-1], pts[0]]] if ln["type"] == 1 else [])
            ax.add_collection3d(Line3DCollection(segs, colors=[_rgba(ln["color"])], linewidths=ln["thickness"] * 0.6))
            xs += [c for p in pts for c in p]
        for a in e["arrows"]:
            p = _world(a["pose"]["position"])
            d = _rotate(a["pose"]["orientation"], (a["shaft_length"] + a["head_length"], 0.0, 0.0))
            ax.quiver(*p, d[0], -d[1], -d[2], color=_rgba(a["color"]), linewidth=0.8, arrow_length_ratio=0.25)
        for s in e["spheres"]:
            p = _world(s["pose"]["position"])
            ax.scatter(*p, s=max(20.0, 2000 * s["size"]["x"]), color=_rgba(s["color"]), depthshade=False)
        for t in e["texts"]:
            p = _world(t["pose"]["position"])
            ax.text(*p, t["text"], color=_rgba(t["color"])[:3], fontsize=8)
    for label, pts, colour in extra_lines:
        w = [(p[0], -p[1], -p[2]) for p in pts]
        if w:
            ax.plot(*zip(*w), color=colour, lw=1.4, label=label, zorder=10)
            xs += [c for p in w for c in p]
    if xs:
        x, y, z = xs[0::3], xs[1::3], xs[2::3]
        ax.set_xlim(min(x), max(x))
        ax.set_ylim(min(y), max(y))
        ax.set_zlim(min(0.0, min(z)), max(z))
        ax.set_box_aspect((max(x) - min(x), max(y) - min(y), max(z) - min(0.0, min(z))))
    ax.set_xlabel("north [m]")
    ax.set_ylabel("west [m]")
    ax.set_zlabel("up [m]")
    ax.view_init(elev=18, azim=-120)
    if extra_lines:
        ax.legend(loc="upper left", fontsize=8)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
