"""JSON Schemas of every channel: Foxglove's well-known types (by their exact names, so Foxglove's
panels recognise them) and the project's own ``saos.*`` types.

The Foxglove ones follow the field layout of Foxglove's published schemas (time = {sec, nsec});
MAVLink messages get a schema generated from pymavlink's field list, one per message type.
"""

from __future__ import annotations

from typing import Any

NUMBER = {"type": ["number", "null"]}      # null where the value was NaN
INTEGER = {"type": "integer"}
STRING = {"type": "string"}
BOOLEAN = {"type": "boolean"}
TIME = {"type": "object", "title": "time", "properties": {"sec": {"type": "integer", "minimum": 0},
                                                          "nsec": {"type": "integer", "minimum": 0,
                                                                   "maximum": 999999999}},
        "required": ["sec", "nsec"]}
VECTOR3 = {"type": "object", "properties": {"x": NUMBER, "y": NUMBER, "z": NUMBER}, "required": ["x", "y", "z"]}
QUATERNION = {"type": "object", "properties": {"x": NUMBER, "y": NUMBER, "z": NUMBER, "w": NUMBER},
              "required": ["x", "y", "z", "w"]}


def _vec(n: int) -> dict:
    return {"type": "array", "items": NUMBER, "minItems": n, "maxItems": n}


def _obj(title: str, props: dict[str, Any], required: list[str] | None = None, description: str = "") -> dict:
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title, "description": description,
            "type": "object", "properties": props, "required": required if required is not None else list(props)}


FRAME_TRANSFORM = {"type": "object", "properties": {"timestamp": TIME, "parent_frame_id": STRING,
                                                    "child_frame_id": STRING, "translation": VECTOR3,
                                                    "rotation": QUATERNION},
                   "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"]}

SCHEMAS: dict[str, dict] = {
    "foxglove.PoseInFrame": _obj("foxglove.PoseInFrame", {
        "timestamp": TIME, "frame_id": STRING,
        "pose": {"type": "object", "properties": {"position": VECTOR3, "orientation": QUATERNION},
                 "required": ["position", "orientation"]}}, description="A timestamped pose in a named frame"),
    "foxglove.FrameTransforms": _obj("foxglove.FrameTransforms", {
        "transforms": {"type": "array", "items": FRAME_TRANSFORM}}, description="Frame transforms"),
    "foxglove.Log": _obj("foxglove.Log", {
        "timestamp": TIME, "level": {"type": "integer", "minimum": 0, "maximum": 5}, "message": STRING,
        "name": STRING, "file": STRING, "line": {"type": "integer", "minimum": 0}},
        description="A log message (level 1 DEBUG, 2 INFO, 3 WARNING, 4 ERROR, 5 FATAL)"),
    "saos.ControllerInput": _obj("saos.ControllerInput", {
        "position_ned_m": _vec(3), "velocity_ned_mps": _vec(3), "accel_ned_mps2": _vec(3), "attitude_q": _vec(4),
        "airspeed_mps": NUMBER, "aoa_rad": NUMBER, "aoa_valid": BOOLEAN},
        description="The validated, assembled controller input (NED, SI units)"),
    "saos.StepRecord": _obj("saos.StepRecord", {
        "preset": STRING, "mode": STRING, "position_error_m": _vec(3), "speed_sp_mps": _vec(3),
        "accel_sp_mps2": _vec(3), "accel_filt_mps2": _vec(3), "v_mps2": _vec(3),
        "G": {"type": "array", "items": _vec(3), "minItems": 3, "maxItems": 3}, "du": _vec(3), "du_full": _vec(3),
        "du_lo": _vec(3), "du_hi": _vec(3), "thrust_pinned": BOOLEAN, "aoa_limit_active": BOOLEAN,
        "roll_filt_rad": NUMBER, "pitch_filt_rad": NUMBER, "thrust_filt_mps2": NUMBER, "aoa_used_rad": NUMBER,
        "airspeed_used_mps": NUMBER, "lift_mps2": NUMBER, "lift_slope_mps2": NUMBER, "drag_slope_mps2": NUMBER,
        "wls_iterations": INTEGER, "reference_ned_m": _vec(3)},
        description="Controller internals of one step: errors, setpoints, filtered values, G, du, allocation"),
    "saos.Setpoint": _obj("saos.Setpoint", {
        "q": _vec(4), "roll_rad": NUMBER, "pitch_rad": NUMBER, "yaw_rad": NUMBER, "throttle": NUMBER,
        "preset": STRING, "mode": STRING}, description="SET_ATTITUDE_TARGET as sent (type_mask 7)"),
    "saos.Supervisor": _obj("saos.Supervisor", {
        "state": STRING, "reason": STRING, "autopilot": STRING, "autopilot_mode": STRING, "armed": BOOLEAN,
        "preset": STRING, "sending": BOOLEAN}, description="Supervisor state, each tick"),
    "saos.LoopTiming": _obj("saos.LoopTiming", {
        "period_error_us": NUMBER, "step_us": NUMBER, "ticks": INTEGER, "overruns": INTEGER,
        "log_dropped": INTEGER, "link_bytes_in": INTEGER, "link_bytes_out": INTEGER, "link_lost": INTEGER,
        "link_bad": INTEGER}, required=["period_error_us", "step_us", "ticks", "overruns", "log_dropped"],
        description="Control-loop timing and link statistics, each tick"),
    "saos.Search": _obj("saos.Search", {
        "state": STRING, "reference_ned_m": _vec(3), "mean_cost": NUMBER, "steps": INTEGER, "best_cost": NUMBER,
        "best_ned_m": _vec(3)}, description="Soaring position search: state and the reference it flies"),
    "saos.PlantState": _obj("saos.PlantState", {
        "position_ned_m": _vec(3), "velocity_ned_mps": _vec(3), "roll_rad": NUMBER, "pitch_rad": NUMBER,
        "yaw_rad": NUMBER, "thrust_n": NUMBER, "aoa_rad": NUMBER, "airspeed_mps": NUMBER, "mode": STRING,
        "throttle": NUMBER}, description="Simulator truth (SITL or sweep run)"),
}

# --- foxglove.SceneUpdate (the 3D scene: docs/live.md), with the primitives the scene uses ----------------------

REAL = {"type": "number"}
POINT3 = {"type": "object", "properties": {"x": REAL, "y": REAL, "z": REAL}, "required": ["x", "y", "z"]}
ORIENTATION = {"type": "object", "properties": {"x": REAL, "y": REAL, "z": REAL, "w": REAL},
               "required": ["x", "y", "z", "w"]}
POSE = {"type": "object", "properties": {"position": POINT3, "orientation": ORIENTATION},
        "required": ["position", "orientation"]}
COLOR = {"type": "object", "properties": {"r": REAL, "g": REAL, "b": REAL, "a": REAL}, "required": ["r", "g", "b", "a"]}
DURATION = {"type": "object", "title": "duration", "properties": {"sec": INTEGER, "nsec": {
    "type": "integer", "minimum": 0, "maximum": 999999999}}, "required": ["sec", "nsec"]}


def _list(item: dict) -> dict:
    return {"type": "array", "items": item}


def _prim(props: dict[str, Any]) -> dict:
    return {"type": "object", "properties": props, "required": list(props)}


INDICES = _list({"type": "integer", "minimum": 0})
PRIMITIVES: dict[str, dict] = {     # the field layout of Foxglove's ArrowPrimitive, CubePrimitive, ...
    "arrows": _prim({"pose": POSE, "shaft_length": REAL, "shaft_diameter": REAL, "head_length": REAL,
                     "head_diameter": REAL, "color": COLOR}),
    "cubes": _prim({"pose": POSE, "size": POINT3, "color": COLOR}),
    "spheres": _prim({"pose": POSE, "size": POINT3, "color": COLOR}),
    "cylinders": _prim({"pose": POSE, "size": POINT3, "bottom_scale": REAL, "top_scale": REAL, "color": COLOR}),
    "lines": _prim({"type": {"type": "integer", "minimum": 0, "maximum": 2}, "pose": POSE, "thickness": REAL,
                    "scale_invariant": BOOLEAN, "points": _list(POINT3), "color": COLOR, "colors": _list(COLOR),
                    "indices": INDICES}),
    "triangles": _prim({"pose": POSE, "points": _list(POINT3), "color": COLOR, "colors": _list(COLOR),
                        "indices": INDICES}),
    "texts": _prim({"pose": POSE, "billboard": BOOLEAN, "font_size": REAL, "scale_invariant": BOOLEAN,
                    "color": COLOR, "text": STRING}),
    "models": {"type": "array", "maxItems": 0},     # not used here
}
SCENE_ENTITY = {"type": "object", "properties": {
    "timestamp": TIME, "frame_id": STRING, "id": STRING, "lifetime": DURATION, "frame_locked": BOOLEAN,
    "metadata": _list({"type": "object", "properties": {"key": STRING, "value": STRING}, "required": ["key", "value"]}),
    **{k: (_list(v) if k != "models" else v) for k, v in PRIMITIVES.items()}},
    "required": ["timestamp", "frame_id", "id", "lifetime", "frame_locked", "metadata", *PRIMITIVES]}
SCHEMAS["foxglove.SceneUpdate"] = _obj("foxglove.SceneUpdate", {
    "deletions": _list({"type": "object", "properties": {"timestamp": TIME, "type": {"type": "integer", "minimum": 0,
                                                                                      "maximum": 1}, "id": STRING},
                        "required": ["timestamp", "type", "id"]}),
    "entities": _list(SCENE_ENTITY)}, description="An update to the entities displayed in a 3D scene")


# --- which schema each topic has (the flight log and the live view read this one table) -------------------------

TOPIC_SCHEMAS: dict[str, str] = {
    "/pose": "foxglove.PoseInFrame", "/tf": "foxglove.FrameTransforms", "/log": "foxglove.Log",
    "/state/input": "saos.ControllerInput", "/control/step": "saos.StepRecord", "/control/setpoint": "saos.Setpoint",
    "/supervisor": "saos.Supervisor", "/loop/timing": "saos.LoopTiming", "/search": "saos.Search",
    "/truth/pose": "foxglove.PoseInFrame", "/truth/pose/tf": "foxglove.FrameTransforms", "/truth/state": "saos.PlantState",
    "/scene": "foxglove.SceneUpdate", "/scene/live": "foxglove.SceneUpdate", "/scene/frames": "foxglove.FrameTransforms",
}
ANY = {"title": "saos.Any", "type": "object"}


def schema_for(topic: str, payload: Any) -> tuple[str, dict]:
    """(schema name, JSON Schema) of a topic; a raw MAVLink topic's comes from its message (``payload``)."""
    if topic.startswith("/mavlink/"):
        return f"saos.mavlink.{payload.get_type()}", mavlink_schema(payload)
    name = TOPIC_SCHEMAS.get(topic)
    return ("saos.Any", ANY) if name is None else (name, SCHEMAS[name])


MAVLINK_TYPES = {"float": NUMBER, "double": NUMBER, "char": STRING}


def mavlink_schema(msg: Any) -> dict:
    """A schema for one pymavlink message type, from its field names and types."""
    props = {}
    for name, ftype in zip(msg.get_fieldnames(), msg.fieldtypes):
        base = MAVLINK_TYPES.get(ftype, INTEGER)
        length = msg.array_lengths[msg.ordered_fieldnames.index(name)] if name in msg.ordered_fieldnames else 0
        props[name] = base if (length == 0 or ftype == "char") else {"type": "array", "items": base}
    props["mavpackettype"] = STRING
    return _obj(f"saos.mavlink.{msg.get_type()}", props, required=["mavpackettype"],
                description=f"MAVLink {msg.get_type()} (id {msg.get_msgId()}) from system {msg.get_srcSystem()}")
