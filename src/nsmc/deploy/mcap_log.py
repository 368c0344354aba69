"""A run as MCAP, the log format of Foxglove Studio and the ROS 2 tools
(``pip install nsmc[mcap]``).

:func:`write_mcap` writes any :class:`~nsmc.sim.SimulationResult` (a ``simulate`` or
``nsmc run`` result, or an ``nsmc serve`` run, which ``serve --mcap`` writes itself);
``nsmc mcap RUN.npz --out RUN.mcap`` converts a saved one. Messages are JSON with a JSON
Schema on every channel (MCAP's ``json`` message encoding, ``jsonschema`` schemas),
so Foxglove's Plot and Raw Message panels read them with no plug-in, and their field
names follow ROS's ``sensor_msgs/JointState`` (``name``, ``position``, ``velocity``,
``effort``):

========================  ======================================================
topic                     message per sample (log time = the sample's time t)
========================  ======================================================
``/joint_states``         the state the controller saw: q (rad), q' (rad/s), and
                          the torque applied u (N m) as ``effort``
``/joint_states_true``    the plant's true q, q' where it differs from the
                          measured one (a simulation with a sensor model)
``/joint_reference``      q_d, q_d', q_d''
``/joint_commands``       u (N m, as sent), ``effort_requested``: the controller's
                          torque before clamping where recorded (``u_cmd``)
``/controller/diagnostics``  every per-sample diagnostic (S, U_eq, U_c, G, K, ...,
                          latency_us), each a list per sample
========================  ======================================================

The result's parameters (controller, plant, options, rt_stats) are an MCAP metadata
record ``nsmc.params`` (one JSON string). A timestamp is ``{"sec", "nsec"}`` of t
(Foxglove's time type); t < 0 is refused. Non-finite numbers, which JSON lacks, are
written as null and read back as NaN. :func:`read_mcap` reads a file back into arrays
(times to the nanosecond of the timestamps, every other number exactly: JSON writes a
float's shortest exact representation).
"""

from __future__ import annotations

import importlib
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..io import atomic_path

TIME_SCHEMA = {"type": "object", "properties": {"sec": {"type": "integer"},
                                                "nsec": {"type": "integer"}}}
_NUMBERS = {"type": "array", "items": {"type": ["number", "null"]}}


def _schema(title: str, fields: list[str]) -> bytes:
    props: dict[str, Any] = {"timestamp": TIME_SCHEMA,
                             "name": {"type": "array", "items": {"type": "string"}}}
    props.update({f: _NUMBERS for f in fields})
    return json.dumps({"title": title, "type": "object", "properties": props}).encode()


#: topic -> (schema name, {message field: result array})
TOPICS: dict[str, tuple[str, dict[str, str]]] = {
    "/joint_states": ("nsmc.JointState", {"position": "q_meas", "velocity": "dq_meas",
                                          "effort": "u"}),
    "/joint_states_true": ("nsmc.JointState", {"position": "q", "velocity": "dq"}),
    "/joint_reference": ("nsmc.JointReference", {"position": "q_d", "velocity": "dq_d",
                                                 "acceleration": "ddq_d"}),
    "/joint_commands": ("nsmc.JointCommand", {"effort": "u", "effort_requested": "u_cmd"}),
}
DIAGNOSTICS_TOPIC = "/controller/diagnostics"


def _mcap(module: str) -> Any:
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if not (exc.name or "").startswith("mcap"):
            raise
        raise ConfigError("--mcap", True, "an installed MCAP writer: pip install "
                                          "nsmc[mcap]") from None


def _finite_list(row: np.ndarray) -> list[float | None]:
    return [float(v) if math.isfinite(v) else None for v in row.tolist()]


def _stamp(t: float) -> tuple[int, dict[str, int]]:
    ns = int(round(t * 1e9))
    return ns, {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def write_mcap(result: Any, path: str | Path) -> Path:
    """Write ``result`` (a SimulationResult) as MCAP at ``path``, atomically; returns
    the path."""
    writer_mod = _mcap("mcap.writer")
    t = np.asarray(result.t, float)
    if t.size and not (np.all(np.isfinite(t)) and t[0] >= 0):
        raise ConfigError("result.t", f"{t[0]!r}...", "finite times >= 0 s")
    n = t.size
    m = int(np.asarray(result.q).shape[1]) if np.ndim(result.q) == 2 else 0
    names = [str(x) for x in result.params.get("joint_names", [])] or [
        f"joint{j + 1}" for j in range(m)]
    arrays: dict[str, np.ndarray] = {f: np.asarray(getattr(result, f), float)
                                     for f in ("q", "dq", "q_d", "dq_d", "ddq_d", "u",
                                               "q_meas", "dq_meas")}
    diag = {k: np.asarray(v, float).reshape(n, -1) for k, v in result.diagnostics.items()
            if isinstance(v, np.ndarray) and v.ndim >= 1 and v.shape[0] == n
            and v.dtype.kind in "fiub"}
    if "u_cmd" in diag:
        arrays["u_cmd"] = diag["u_cmd"]
    same_state = (np.array_equal(arrays["q"], arrays["q_meas"], equal_nan=True)
                  and np.array_equal(arrays["dq"], arrays["dq_meas"], equal_nan=True))
    with atomic_path(path) as tmp, open(tmp, "wb") as stream:
        w = writer_mod.Writer(stream)
        w.start(profile="", library="nsmc")
        channels: list[tuple[int, dict[str, str]]] = []
        for topic, (schema_name, fields) in TOPICS.items():
            if topic == "/joint_states_true" and same_state:
                continue
            present = {k: v for k, v in fields.items() if v in arrays}
            sid = w.register_schema(schema_name, "jsonschema",
                                    _schema(schema_name, list(present)))
            channels.append((w.register_channel(topic, "json", sid), present))
        diag_channel = None
        if diag:
            sid = w.register_schema("nsmc.Diagnostics", "jsonschema",
                                    _schema("nsmc.Diagnostics", sorted(diag)))
            diag_channel = w.register_channel(DIAGNOSTICS_TOPIC, "json", sid)
        for k in range(n):
            ns, stamp = _stamp(float(t[k]))
            for cid, fields in channels:
                msg: dict[str, Any] = {"timestamp": stamp, "name": names}
                for field, key in fields.items():
                    msg[field] = _finite_list(arrays[key][k])
                w.add_message(cid, log_time=ns, publish_time=ns, sequence=k,
                              data=json.dumps(msg, allow_nan=False).encode())
            if diag_channel is not None:
                dmsg: dict[str, Any] = {"timestamp": stamp, "name": names}
                for key, v in diag.items():
                    dmsg[key] = _finite_list(v[k])
                w.add_message(diag_channel, log_time=ns, publish_time=ns, sequence=k,
                              data=json.dumps(dmsg, allow_nan=False).encode())
        from ..io import to_jsonable

        w.add_metadata("nsmc.params", {
            "params": json.dumps(to_jsonable(result.params), allow_nan=False),
            "success": json.dumps(bool(result.success)), "message": str(result.message)})
        w.finish()
    return Path(path)


def read_mcap(path: str | Path) -> dict[str, Any]:
    """A file of :func:`write_mcap` read back: ``{"topics": {topic: {"t": (N,), field:
    (N, k) array, "name": [...]}}, "metadata": {name: {key: value}}}`` (null -> NaN)."""
    reader_mod = _mcap("mcap.reader")
    rows: dict[str, dict[str, list[Any]]] = {}
    names: dict[str, list[str]] = {}
    with open(path, "rb") as stream:
        reader = reader_mod.make_reader(stream)
        for _schema_rec, channel, message in reader.iter_messages(log_time_order=True):
            msg = json.loads(message.data)
            topic = rows.setdefault(channel.topic, {"t": []})
            ts = msg.pop("timestamp")
            topic["t"].append((ts["sec"] * 1_000_000_000 + ts["nsec"]) / 1e9)
            names[channel.topic] = msg.pop("name", [])
            for field, values in msg.items():
                topic.setdefault(field, []).append(values)
        stream.seek(0)
        metadata = {md.name: dict(md.metadata)
                    for md in reader_mod.make_reader(stream).iter_metadata()}
    topics: dict[str, Any] = {}
    for topic_name, fields in rows.items():
        out: dict[str, Any] = {"t": np.asarray(fields.pop("t"), float),
                               "name": names[topic_name]}
        for field, values in fields.items():
            out[field] = np.array([[np.nan if v is None else v for v in row] for row in values],
                                  dtype=float)
        topics[topic_name] = out
    return {"topics": topics, "metadata": metadata}


DESCRIPTION = """\
A saved run (runs/NAME.npz of nsmc run, reproduce or serve) as MCAP: JSON messages with
JSON Schemas on /joint_states (q, q', u), /joint_states_true (where a sensor model
made them differ), /joint_reference, /joint_commands and /controller/diagnostics, and
the run's parameters as the metadata record nsmc.params. Opens in Foxglove Studio.
"""
