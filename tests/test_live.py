"""The live view (Foxglove over WebSocket) and its 3D scene.

Against clients and definitions we did not write: the ``websockets`` package speaking Foxglove's protocol
(``foxglove_client``), the foxglove-sdk's own message classes for the scene's field names, Foxglove's
JSON Schema layout, the simulated wind field for where the soaring region and the wind arrows are.
One flight with real processes (``saos sitl --live`` + ``saos run --live``): the live poses are the
flight log's to the nanosecond, a parameter set changes the preset and the log shows it, a refused one
says why. The rest on simulated time (``simflight``): the parameters' rules through the command queue,
a client that stops reading.
"""

from __future__ import annotations

import json
import math
import socket
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import jsonschema
import numpy as np
import pytest

from saos_companion.cli import main
from saos_companion.control.presets import PRESETS
from saos_companion.flightlog.reader import open_log
from saos_companion.flightlog.schemas import SCHEMAS, TOPIC_SCHEMAS
from saos_companion.live import params as live_params
from saos_companion.live.scene import (FORMAT, LiveScene, SceneGeometry, bundled_scenes, from_json, load_scene,
                                       resolve_scene, start_items, static_scene, to_json)
from saos_companion.params import ConfigError
from saos_companion.runtime.commands import free_udp_port

from foxglove_client import FoxgloveClient
from simflight import SimFlight

ROOT = Path(__file__).resolve().parent.parent
SAOS = [sys.executable, "-m", "saos_companion.cli"]
BOX = (-1.5, 2.5, -1.2, 1.2, -3.8, -0.8)


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# --- the scene ------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def tunnel():
    """The bundled tunnel field, the Eclipson's plant and the scene computed from them now."""
    from sitl.plant.aero import plant_aero
    from sitl.plant.config import load_plant_config
    from sitl.scene import scene_for
    from sitl.wind import load_wind_config, steady_wind
    plant = load_plant_config("eclipson_c")
    wind_cfg = load_wind_config("ojf_ramp")
    return plant, plant_aero(plant, "eclipson_c"), steady_wind(wind_cfg), scene_for("eclipson_c", "ojf_ramp")


def test_bundled_scenes_are_what_the_simulator_computes_now():
    """The shipped scene files are the current simulator's (else: saos sitl scene --aircraft A --out
    saos_companion/data/scenes/ojf_ramp-A.json)."""
    from sitl.scene import scene_for
    names = bundled_scenes()
    assert names == ["ojf_ramp-eclipson_c", "ojf_ramp-seal_g1500"]
    for name in names:
        wind, aircraft = name.split("-", 1)
        shipped = json.loads(resolve_scene(name).read_text())
        assert shipped == json.loads(json.dumps(to_json(scene_for(aircraft, wind)))), name


def test_the_soaring_region_and_the_wind_arrows_are_where_the_field_says(tunnel):
    """Every region cell's centre, evaluated afresh in the wind field, has zero-throttle excess updraft
    within the band; every arrow points along the field's wind there and is as long as its speed says."""
    from saos_companion.live.render import _rotate
    from saos_companion.live.scene import ARROW_S_PER_M, arrow
    from sitl.plant.trim import excess_updraft
    plant, aero, field_, g = tunnel
    centres = np.array([np.mean(q, axis=0) for q in g.region])
    assert len(centres) > 200 and {round(y, 3) for y in centres[:, 1]} == {-1.0, -0.5, 0.0, 0.5, 1.0}
    x, y, z = centres.T
    excess = excess_updraft(plant, aero, field_.components(0.0, x, y, z))
    assert np.all(np.abs(excess) <= float(g.source["band_mps"]) + 1e-9)
    assert np.all(field_.inside(x, y, z))
    # the region is the arc above the ramp: above its top edge (1.27 m) and inside the jet
    assert -centres[:, 2].min() > 1.27 and centres[:, 0].max() <= 2.5
    assert len(g.wind) > 50
    for p, v in g.wind[::7]:
        assert np.allclose(v, np.ravel(field_.components(0.0, *[np.array([c]) for c in p])), atol=1e-3)
        a = arrow(p, v, {"r": 1, "g": 1, "b": 1, "a": 1})
        tip = _rotate(a["pose"]["orientation"], (a["shaft_length"] + a["head_length"], 0.0, 0.0))
        assert np.allclose(tip, np.array(v) * ARROW_S_PER_M, atol=1e-9)


def _sdk_message(kind: str, d):
    """Our entity dicts as foxglove-sdk's own message classes: a misnamed or mistyped field fails here."""
    import foxglove.messages as m
    nested = {"pose": m.Pose, "position": m.Vector3, "orientation": m.Quaternion, "rotation": m.Quaternion,
              "translation": m.Vector3, "size": m.Vector3, "color": m.Color, "timestamp": m.Timestamp,
              "lifetime": m.Duration}
    lists = {"points": m.Point3, "colors": m.Color, "arrows": m.ArrowPrimitive, "cubes": m.CubePrimitive,
             "spheres": m.SpherePrimitive, "lines": m.LinePrimitive, "triangles": m.TriangleListPrimitive,
             "texts": m.TextPrimitive, "entities": m.SceneEntity, "transforms": m.FrameTransform,
             "metadata": m.KeyValuePair, "deletions": m.SceneEntityDeletion}
    line_types = {0: m.LinePrimitiveLineType.LineStrip, 1: m.LinePrimitiveLineType.LineLoop,
                  2: m.LinePrimitiveLineType.LineList}
    cls = {"update": m.SceneUpdate, "frames": m.FrameTransforms, **nested, **lists}[kind]
    kwargs = {}
    for k, v in d.items():
        if k in nested and isinstance(v, dict):
            kwargs[k] = _sdk_message(k, v)
        elif k in lists:
            kwargs[k] = [_sdk_message(k, x) for x in v]
        elif kind == "lines" and k == "type":
            kwargs[k] = line_types[v]
        else:
            kwargs[k] = v
    return cls(**kwargs)


def test_scene_entities_are_foxglove_scene_updates(tunnel):
    _, _, _, g = tunnel
    f = SimFlight("px4")
    f.run(3.0)
    scene = LiveScene()
    updates = [u for r in f.records for _, _, u in scene.update(SimpleNamespace(record=r, unix_offset_ns=0))]
    t = 1_800_000_000_000_000_000
    items = start_items(g, BOX, t)
    assert [topic for topic, _, _ in items] == ["/scene/frames", "/scene"]
    static = items[1][2]
    assert {e["id"] for e in static["entities"]} == {"ramp", "jet", "soaring_region", "wind", "flight_box"}
    assert 5 <= len(updates) <= 20                 # at most every 0.25 s, plus when the reference moved
    ids = {e["id"] for u in updates for e in u["entities"]}
    assert {"reference", "trail", "label"} <= ids
    validator = jsonschema.Draft202012Validator(SCHEMAS["foxglove.SceneUpdate"])
    for u in [static] + updates:
        validator.validate(u)
        assert _sdk_message("update", u).encode()
    jsonschema.validate(items[0][2], SCHEMAS["foxglove.FrameTransforms"])
    assert _sdk_message("frames", items[0][2]).encode()
    # without a scene file: what the companion knows by itself
    assert [e["id"] for e in static_scene(None, BOX, t)["entities"]] == ["flight_box"]


def test_scene_files_round_trip_and_a_bad_one_is_one_line(tunnel, tmp_path, capsys):
    _, _, _, g = tunnel
    assert from_json(json.loads(json.dumps(to_json(g)))) == from_json(to_json(g))
    assert load_scene("ojf_ramp-eclipson_c").region == from_json(to_json(g)).region
    cases = {"not json": ("{", "not JSON"), "format": (json.dumps({"format": "x"}), f"expected {FORMAT!r}"),
             "point": (json.dumps({"format": FORMAT, "region": [[[0, 0, 0], [1, 0, 0], [1, 0, float("nan")],
                                                                 [0, 0, 1]]]}), "region[0][2]: expected three finite")}
    for name, (text, says) in cases.items():
        f = tmp_path / f"{name.replace(' ', '_')}.json"
        f.write_text(text)
        with pytest.raises(ConfigError, match=says.replace("[", r"\[").replace("]", r"\]")):
            load_scene(str(f))
        assert main(["run", "--scene", str(f), "--no-log", "--duration", "0.1"]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and says in err and str(f) in err
    assert main(["run", "--scene", "no_such_scene", "--no-log"]) == 2
    assert "bundled scenes: ojf_ramp-eclipson_c" in capsys.readouterr().err
    assert SceneGeometry() == from_json({"format": FORMAT})


# --- the parameters, through the command queue ------------------------------------------------------

def test_parameters_become_commands_with_every_sources_rules():
    """Every preset of the table (not a fixed six), the reference offset from the configured reference, the
    search; each refusal an event of the core's with its reason, as for a ground station."""
    f = SimFlight("px4", engage=False)
    comp, ref = f.comp, f.cfg.reference_ned_m

    def set_(name, value):
        comp.post(live_params.command(name, value, ref))
        f.run(0.02)
        return comp.events[-1]

    for preset in PRESETS:
        set_("/saos/preset", preset.lower())
        assert comp.preset == preset
    assert live_params.values(f.records[-1], ref)["/saos/preset"] == comp.preset
    for value in ("NOPE", 3, None):
        e = set_("/saos/preset", value)
        assert e.level == "warning" and e.source == "foxglove" and "refused" in e.text
    e = set_("/saos/reference_offset_ned_m", [0.1, 0.0, -0.2])
    assert comp.ref.position_ned_m == pytest.approx((ref[0] + 0.1, ref[1], ref[2] - 0.2)) and e.level == "info"
    assert live_params.values(f.records[-1], ref)["/saos/reference_offset_ned_m"] == pytest.approx([0.1, 0.0, -0.2])
    for value, says in (([9.0, 0.0, 0.0], "outside the flight box"), ([math.nan, 0, 0], "three finite numbers"),
                        ([1.0, 2.0], "three finite numbers"), ("up", "three finite numbers")):
        e = set_("/saos/reference_offset_ned_m", value)
        assert e.level == "warning" and says in e.text and e.source == "foxglove"
    assert comp.ref.position_ned_m == pytest.approx((ref[0] + 0.1, ref[1], ref[2] - 0.2))   # unchanged
    set_("/saos/search", "start")
    assert comp.search.names() == ["running"]
    assert "refused search action" in set_("/saos/search", "fly").text
    assert "refused parameter '/saos/gain'" in set_("/saos/gain", 1.0).text


# --- the server, with a real WebSocket client --------------------------------------------------------

def test_a_client_that_stops_reading_costs_bounded_memory_and_the_loop_goes_on():
    """A client subscribes to every channel and stops reading: the server drops for it (its backlog is
    bounded) instead of holding what it cannot send, the tick queue stays bounded, the publisher keeps on,
    every tick runs. The static scene (160 kB) goes out up to 50 times a second here, so that the stall
    outgrows what the kernel's socket buffers take on loopback (4 MB here) within seconds. The flight keeps
    no records (``keep=False``): kept, they alone would grow the process by ~6 kB a tick."""
    from saos_companion.live.server import LiveServer

    def rss_mb() -> float:
        return int(Path("/proc/self/statm").read_text().split()[1]) * 4096 / 1e6
    f = SimFlight("px4", keep=False)
    scene = load_scene("ojf_ramp-eclipson_c")
    # the SDK's backlog is counted in messages: 32 of them here (scenes of 160 kB: ~5 MB) so that the
    # bound is reached within the first 16 MB of the stall, whatever the mix the backlog holds then
    live = LiveServer(port=0, post=f.comp.post, configured=f.cfg.reference_ned_m, queue_ticks=100,
                      start=lambda t: start_items(scene, BOX, t), static_every_s=0.02, backlog=32)
    f.comp.subscribe(live)
    client = FoxgloveClient(live.port, max_queue=1, receive_buffer=4096)
    try:
        f.run(1.0)
        assert client.pump(3.0, until=lambda: client.topic_of("/control/step") is not None)
        client.subscribe_all()
        for _ in range(10):                        # reading while it flies
            f.run(0.05)
            client.pump(0.05)
        received, sent = client.bytes, live.published_bytes
        assert received > 0
        longest, ticks0, runs = 0, f.ticks, 0
        end = time.monotonic() + 90                # a bound for a frozen machine, not a measurement

        def fly_until(published: float) -> None:   # the client reads nothing meanwhile; the static scene's
            nonlocal longest, runs                 # repeats come by the wall clock, so by bytes, not by seconds
            while live.published_bytes < published and time.monotonic() < end:
                f.run(0.2)
                runs += 1
                longest = max(longest, len(live.queue))
        fly_until(sent + 16e6)                     # by now the kernel's buffers and the SDK's backlog are full
        rss0, sent_full = rss_mb(), live.published_bytes
        fly_until(sent_full + 16e6)
        assert f.ticks - ticks0 == pytest.approx(20 * runs, abs=2)       # every tick of the flight ran
        stalled, late = live.published_bytes - sent, live.published_bytes - sent_full
        grew_mb = rss_mb() - rss0
        assert live.error is None and longest <= 100
        assert late >= 16e6                         # it kept publishing through the stall (the SDK did not block)
        assert grew_mb < 2.0, f"{grew_mb:.1f} MB while {late / 1e6:.0f} MB were published"
        client.pump(2.0)
        got = client.bytes - received               # what was held for it: the kernel's buffers, the backlog
        assert got < stalled / 2, (got, stalled)    # the rest went nowhere: dropped for this client
    finally:
        client.close()
        live.close()


def test_a_live_view_unsubscribed_between_ticks_gets_no_more_and_resumes_when_subscribed_again():
    """What bench/loop.py switches every 0.5 s: after ``Companion.unsubscribe`` the server is handed no tick
    and told of no tick's start; subscribed again, both resume."""
    from saos_companion.live.server import LiveServer
    f = SimFlight("px4")
    live = LiveServer(port=0)
    try:
        f.comp.subscribe(live)
        f.run(0.1)
        stamp = live.latest.t_ns
        assert stamp == f.records[-1].t_ns
        f.comp.unsubscribe(live)
        pauses = live.window.allow_until_ns
        f.run(0.1)
        assert live.latest.t_ns == stamp and live.window.allow_until_ns == pauses
        f.comp.subscribe(live)
        f.run(0.1)
        assert live.latest.t_ns == f.records[-1].t_ns and live.window.allow_until_ns != pauses
        assert f.comp.recorder.sinks.count(live) == 1 and f.comp._windows.count(live) == 1
    finally:
        live.close()


def test_a_port_in_use_and_a_missing_package_are_one_line(tmp_path, monkeypatch, capsys):
    from saos_companion.live.server import MISSING, LiveServer
    live = LiveServer(port=0)
    try:
        with pytest.raises(ConfigError, match=f"cannot serve on 127.0.0.1:{live.port}"):
            LiveServer(port=live.port)
    finally:
        live.close()
    assert main(["run", "--live", "70000", "--no-log"]) == 2
    assert "expected a TCP port" in capsys.readouterr().err
    monkeypatch.setitem(sys.modules, "foxglove", None)             # the live extra not installed
    assert main(["run", "--live", "--log-dir", str(tmp_path), "--duration", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == MISSING and list(tmp_path.iterdir()) == []     # said before any log or link opened
    assert main(["demo", "--live", "--duration", "10", "--no-log"]) == 2
    assert capsys.readouterr().err.strip() == MISSING


def test_live_flight_poses_match_the_log_and_a_parameter_set_changes_the_preset(tmp_path):
    """saos sitl --live and saos run --live in their own processes, as on the tunnel's laptop."""
    port, run_port, sitl_port = free_udp_port(), free_tcp_port(), free_tcp_port()
    sitl = subprocess.Popen(SAOS + ["sitl", "--port", str(port), "--local-port", "0", "--gcs-port", "0",
                                    "--duration", "40", "--live", str(sitl_port)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    run = None
    try:
        run = subprocess.Popen(SAOS + ["run", "--connection", f"udpin:127.0.0.1:{port}", "--engage", "request",
                                       "--engage-now", "--no-view", "--duration", "9", "--preset", "BASE",
                                       "--live", str(run_port), "--log-dir", str(tmp_path)],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        with pytest.raises(Exception, match="HTTP 400"):          # an old client only: the SDK refuses it
            FoxgloveClient(run_port, subprotocols=("foxglove.websocket.v1",))
        c = FoxgloveClient(run_port)
        assert c.subprotocol == "foxglove.sdk.v1" and "parameters" in c.info["capabilities"]
        c.subscribe_all()
        c.send(op="subscribeParameterUpdates", parameterNames=list(live_params.BY_NAME))

        def engaged() -> bool:
            return any(m["state"] == "ENGAGED" for _, m in c.messages["/supervisor"][-5:])
        assert c.pump(10.0, until=engaged), [m for _, m in c.messages["/log"]]
        c.send(op="setParameters", id="p1", parameters=[{"name": "/saos/preset", "value": "AOS-E"}])
        c.send(op="setParameters", id="p2", parameters=[{"name": "/saos/reference_offset_ned_m",
                                                         "value": [9.0, 0.0, 0.0], "type": "float64_array"}])
        assert c.pump(3.0, until=lambda: len(c.statuses()) >= 2)
        c.pump(1.0)
        replies = {t["id"]: t for t in c.texts if t["op"] == "parameterValues" and "id" in t}
        assert set(replies) == {"p1", "p2"}
        updates = [t for t in c.texts if t["op"] == "parameterValues" and "id" not in t]
        assert any(p["name"] == "/saos/preset" and p["value"] == "AOS-E" for u in updates for p in u["parameters"])
        statuses = [s["message"] for s in c.statuses()]
        assert "preset BASE -> AOS-E" in statuses
        assert any("outside the flight box" in s for s in statuses)
        # the simulator's own view: its truth and the field's scene, computed there
        s = FoxgloveClient(sitl_port)
        s.subscribe_all()
        assert s.pump(8.0, until=lambda: len(s.messages["/truth/pose"]) > 20 and s.messages["/scene"])
        assert "soaring_region" in {e["id"] for e in s.messages["/scene"][-1][1]["entities"]}
        s.close()
        out, _ = run.communicate(timeout=40)      # the client, still connected, reads no more: the end of
        c.close()                                 # the flight does not wait for it
    finally:
        for p in (run, sitl):
            if p is not None and p.poll() is None:
                p.terminate()
                p.wait(timeout=10)
    assert run.returncode == 0, out
    log = open_log(next(tmp_path.glob("saos-flight-*.mcap")))
    logged = {m.log_time_ns: m.data for m in log.topic("/pose")}
    live_poses = c.messages["/pose"]
    assert len(live_poses) > 100
    for t_ns, payload in live_poses:       # each the log's, to the nanosecond (its stamp and its log time)
        assert logged.get(t_ns) == payload, t_ns
        assert payload["timestamp"] == {"sec": t_ns // 10 ** 9, "nsec": t_ns % 10 ** 9}
    schemas = {m.topic: m.schema for m in log.messages}
    for ch in c.channels.values():         # the same channels with the same schemas as the log
        if ch["topic"] in schemas:
            assert ch["schemaName"] == schemas[ch["topic"]] and ch["encoding"] == "json", ch["topic"]
    assert {"/pose", "/tf", "/control/step", "/control/setpoint", "/supervisor", "/log", "/loop/timing",
            "/scene", "/scene/live", "/scene/frames"} <= {ch["topic"] for ch in c.channels.values()}
    # the parameter set shows in the log: the core's event, from its source, and the steps flown after it
    (change,) = [m for m in log.topic("/log") if m.data["message"] == "preset BASE -> AOS-E"]
    assert change.data["name"] == "foxglove"
    after = [m.data["preset"] for m in log.topic("/control/step") if m.log_time_ns > change.log_time_ns]
    assert after and set(after) == {"AOS-E"}
    refused = [m for m in log.topic("/log") if "outside the flight box" in m.data["message"]]
    assert refused and refused[0].data["name"] == "foxglove" and refused[0].data["level"] == 3
    # the log opens with the scene (the bundled tunnel's, as the default companion file names it)
    first = min(m.log_time_ns for m in log.messages if m.topic == "/scene")
    assert first <= min(m.log_time_ns for m in log.messages if m.topic == "/pose")
    assert {"ramp", "soaring_region", "flight_box"} <= {e["id"] for e in log.topic("/scene")[0].data["entities"]}
    assert TOPIC_SCHEMAS["/scene"] == schemas["/scene"] == "foxglove.SceneUpdate"
    # saos log scene draws it: the soaring region's green (its alpha over the white background) is there
    png = tmp_path / "scene.png"
    assert main(["log", "scene", str(log.path), "--out", str(png)]) == 0
    import matplotlib.image
    rgb = matplotlib.image.imread(png)[..., :3]
    green = (rgb[..., 1] - rgb[..., 0] > 0.2) & (rgb[..., 1] - rgb[..., 2] > 0.1)
    assert green.mean() > 0.01, green.mean()


# --- the bundled layout ------------------------------------------------------------------------------

def _leaves(node) -> list[str]:
    return [node] if isinstance(node, str) else _leaves(node["first"]) + _leaves(node["second"])


def _field_exists(schema: dict, path: str) -> bool:
    """Whether a Foxglove message path's fields (``a.b[0]``) are in the JSON Schema."""
    node = schema
    for part in path.split("."):
        name, *index = part.replace("]", "").split("[")
        node = node.get("properties", {}).get(name)
        if node is None:
            return False
        for _ in index:
            node = node.get("items")
            if node is None:
                return False
    return True


def test_the_bundled_layout_names_only_channels_and_fields_we_publish():
    layout = json.loads((ROOT / "docs" / "foxglove" / "saos.json").read_text())
    panels = layout["configById"]
    assert sorted(_leaves(layout["layout"])) == sorted(panels)          # every panel placed, every place set
    kinds = {pid.split("!")[0] for pid in panels}
    assert {"3D", "Plot", "StateTransitions", "RosOut", "Parameters"} <= kinds
    paths = [s["value"] for cfg in panels.values() for s in cfg.get("paths", [])]
    paths += [cfg["topicPath"] for cfg in panels.values() if "topicPath" in cfg]
    topics = [t for cfg in panels.values() for t in cfg.get("topics", {})]
    topics += [cfg["topicToRender"] for cfg in panels.values() if "topicToRender" in cfg]
    assert len(paths) >= 10 and {"/scene", "/scene/live", "/pose"} <= set(topics)
    for topic in topics:
        assert topic in TOPIC_SCHEMAS, topic
    for path in paths:
        topic = next(t for t in sorted(TOPIC_SCHEMAS, key=len, reverse=True) if path.startswith(t))
        rest = path[len(topic):].lstrip(".")
        assert not rest or _field_exists(SCHEMAS[TOPIC_SCHEMAS[topic]], rest), path
    assert panels["3D!saos"]["followTf"] == "world"                      # the frame scene.world_frames adds
