"""The pour as a Foxglove 3D scene (``/slosh/scene``) and plot signals (``/slosh/signals``).

``/slosh/scene`` carries ``foxglove.SceneUpdate`` messages (the foxglove-sdk schemas, protobuf)
at :data:`SCENE_RATE` Hz of plant time, in the frame :data:`FRAME_ID`. The vertical plane of
the model (x, y) is Foxglove's (x, z), z up; depth (Foxglove's y) is the tank's width ``R``.
Three entities, replaced by every update:

- ``arm``: the two links as a line strip from the base through the elbow to the grasp point;
- ``tank``: a translucent box ``R x R x h_t`` and the outline of its walls and rim;
- ``liquid``: the liquid body up to its free surface at the volume in the tank (triangle
  list), coloured by the eta margin (:func:`slosh_analysis.pour_geometry.margin_color`), the
  stream over the rim while liquid flows out (a line strip), and a label with
  ``|eta|/eta_c``.

``/slosh/signals`` is JSON (schema :data:`SIGNALS_SCHEMA`) on the same grid: eta and +-eta_c,
q_t and its reference, u_i and +-u_p,i, the volume, outflow rate and head, so one Foxglove
layout plots a recording and a live pour alike (docs/foxglove/slosh-layout.json).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np
from foxglove.messages import (
    Color,
    CubePrimitive,
    LinePrimitive,
    LinePrimitiveLineType,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    TextPrimitive,
    Timestamp,
    TriangleListPrimitive,
    Vector3,
)

from slosh_analysis.pour_geometry import margin_color, pose, stream
from slosh_analysis.track import Sample, Track
from slosh_model.parameters import PouringSystem

__all__ = ['FRAME_ID', 'SCENE_RATE', 'SCENE_TOPIC', 'SIGNALS_SCHEMA', 'SIGNALS_TOPIC',
           'EncodedSample', 'RecordedChannel', 'encode', 'encoded_track', 'recorded_channels',
           'scene_decoder', 'scene_update', 'signals']

SCENE_TOPIC = '/slosh/scene'
SIGNALS_TOPIC = '/slosh/signals'
SCENE_RATE = 50.0
"""Hz of plant time (docs/INTERFACES.md)."""
FRAME_ID = 'world'
LINK_THICKNESS = 0.03
"""m, drawn width of the links."""

SIGNALS_SCHEMA = {
    'title': 'slosh.Signals',
    'description': 'The pour against its limits, sampled with /slosh/scene (plant time).',
    'type': 'object',
    'properties': {
        'plant_time': {'type': 'number', 'description': 's'},
        'phase': {'type': 'integer', 'description': 'ControllerStatus phase'},
        'eta': {'type': 'number', 'description': 'q_p - q_t, rad'},
        'eta_c': {'type': 'number', 'description': 'rad'},
        'minus_eta_c': {'type': 'number', 'description': 'rad'},
        'q_t': {'type': 'number', 'description': 'tank angle, rad'},
        'q_t_reference': {'type': 'number', 'description': 'rad'},
        'q_p': {'type': 'number', 'description': 'liquid angle, rad'},
        'u': {'type': 'array', 'items': {'type': 'number'}, 'description': 'N m'},
        'u_limit': {'type': 'array', 'items': {'type': 'number'}, 'description': 'u_p,i, N m'},
        'minus_u_limit': {'type': 'array', 'items': {'type': 'number'}},
        'volume': {'type': 'number', 'description': 'liquid in the tank, m^3'},
        'outflow_rate': {'type': 'number', 'description': 'over the rim, m^3/s'},
        'head': {'type': 'number', 'description': 'above the rim, m'},
    },
}


def _point(xy: Sequence[float], depth: float = 0.0) -> Point3:
    return Point3(x=float(xy[0]), y=float(depth), z=float(xy[1]))


def _rgba(rgb: Sequence[float], alpha: float) -> Color:
    return Color(r=float(rgb[0]), g=float(rgb[1]), b=float(rgb[2]), a=float(alpha))


def _timestamp(t: float) -> Timestamp:
    nanoseconds = int(round(t * 1e9))
    return Timestamp(nanoseconds // 1_000_000_000, nanoseconds % 1_000_000_000)


def scene_update(t: float, q: Sequence[float], eta: float, system: PouringSystem,
                 critical_angle: float, volume: float = math.nan,
                 head: float = math.nan) -> SceneUpdate:
    """Return the scene of one instant: plant time ``t``, ``q = (q1, q2, q_t)``, ``eta``.

    ``volume`` (m^3; NaN: the description's) sets the liquid's level, ``head`` (m above the
    rim; NaN or 0: none) the stream.
    """
    at = pose(q[0], q[1], q[2], eta, system, volume)
    stamp = _timestamp(t)
    half = system.R / 2.0
    arm = SceneEntity(
        timestamp=stamp, frame_id=FRAME_ID, id='arm',
        lines=[LinePrimitive(type=LinePrimitiveLineType.LineStrip, thickness=LINK_THICKNESS,
                             points=[_point(p) for p in (at.base, at.elbow, at.grasp)],
                             color=_rgba((0.35, 0.35, 0.38), 1.0))])
    centre = (at.tank[1] + at.tank[2]) / 2.0 + system.h_t / 2.0 * at.up
    # q_t turns (x, y) counter-clockwise; in Foxglove's (x, z) that is a turn about -y.
    turn = Quaternion(x=0.0, y=-math.sin(q[2] / 2.0), z=0.0, w=math.cos(q[2] / 2.0))
    outline = [_point(p, d) for d in (-half, half) for p in at.tank]
    tank = SceneEntity(
        timestamp=stamp, frame_id=FRAME_ID, id='tank',
        cubes=[CubePrimitive(pose=Pose(position=Vector3(x=float(centre[0]), y=0.0,
                                                        z=float(centre[1])),
                                       orientation=turn),
                             size=Vector3(x=system.R, y=system.R, z=system.h_t),
                             color=_rgba((0.7, 0.7, 0.75), 0.25))],
        lines=[LinePrimitive(type=LinePrimitiveLineType.LineList, thickness=0.004,
                             points=outline, color=_rgba((0.1, 0.1, 0.1), 1.0),
                             indices=[0, 1, 1, 2, 2, 3, 4, 5, 5, 6, 6, 7, 0, 4, 3, 7])])
    ratio = abs(eta) / critical_angle
    front = [_point(p, -half) for p in at.liquid]
    back = [_point(p, half) for p in at.liquid]
    # The free surface (2 triangles per segment), the front and back faces (fans of the
    # convex section): the body up to the surface.
    corners = [p for k in range(2, len(front) - 1)
               for p in (front[k + 1], front[k], back[k], front[k + 1], back[k], back[k + 1])]
    corners += [p for face in (front, back) for k in range(1, len(face) - 1)
                for p in (face[0], face[k], face[k + 1])]
    jet = stream(at, head, system.g)
    label = at.grasp + 0.12 * at.up
    liquid = SceneEntity(
        timestamp=stamp, frame_id=FRAME_ID, id='liquid',
        triangles=[TriangleListPrimitive(points=corners,
                                         color=_rgba(margin_color(ratio), 0.85))],
        lines=[LinePrimitive(type=LinePrimitiveLineType.LineStrip, thickness=0.01,
                             points=[_point(p) for p in jet],
                             color=_rgba(margin_color(ratio), 0.85))] if len(jet) else [],
        texts=[TextPrimitive(pose=Pose(position=Vector3(x=float(label[0]), y=0.0,
                                                        z=float(label[1])),
                                       orientation=Quaternion(w=1.0)),
                             billboard=True, font_size=14.0, scale_invariant=True,
                             color=_rgba(margin_color(ratio), 1.0),
                             text=f'|eta|/eta_c = {ratio:.2f}')])
    return SceneUpdate(entities=[arm, tank, liquid])


def signals(sample: Sample, critical_angle: float, torque_limits: Sequence[float]) -> dict:
    """Return the ``/slosh/signals`` message of one instant (NaN becomes null)."""
    def number(value: float) -> float | None:
        value = float(value)
        return value if math.isfinite(value) else None

    limits = [float(v) for v in torque_limits]
    return {
        'plant_time': sample.t, 'phase': sample.phase, 'eta': number(sample.eta),
        'eta_c': critical_angle, 'minus_eta_c': -critical_angle, 'q_t': number(sample.q[2]),
        'q_t_reference': number(sample.tank_reference), 'q_p': number(sample.liquid_angle),
        'u': [number(v) for v in sample.generalized_force], 'u_limit': limits,
        'minus_u_limit': [-v for v in limits], 'volume': number(sample.volume),
        'outflow_rate': number(sample.outflow_rate), 'head': number(sample.head),
    }


@dataclass(frozen=True)
class EncodedSample:
    """One instant, encoded: plant time (ns), the SceneUpdate (protobuf), signals (JSON)."""

    plant_time_ns: int
    scene: bytes
    signals: bytes


def encode(sample: Sample, system: PouringSystem, critical_angle: float,
           torque_limits: Sequence[float]) -> EncodedSample | None:
    """Encode one instant for ``/slosh/scene`` and ``/slosh/signals``; None without data.

    An instant whose joint state or eta is not finite (a stream not started) has no scene.
    """
    if not (np.all(np.isfinite(sample.q)) and math.isfinite(sample.eta)):
        return None
    update = scene_update(sample.t, sample.q, sample.eta, system, critical_angle,
                          sample.volume, sample.head)
    return EncodedSample(int(round(sample.t * 1e9)), update.encode(),
                         json.dumps(signals(sample, critical_angle, torque_limits)).encode())


def encoded_track(track: Track, system: PouringSystem, critical_angle: float,
                  torque_limits: Sequence[float]) -> Iterator[EncodedSample]:
    """Yield every instant of ``track`` (sampled at :data:`SCENE_RATE`) that has data, encoded."""
    for k in range(len(track)):
        encoded = encode(track.sample(k), system, critical_angle, torque_limits)
        if encoded is not None:
            yield encoded


@dataclass(frozen=True)
class RecordedChannel:
    """An MCAP channel made after the run: schema, encoding and (log, publish time, data)."""

    topic: str
    schema_name: str
    schema_encoding: str
    schema_data: bytes
    message_encoding: str
    messages: list[tuple[int, int, bytes]]


def recorded_channels(track: Track, system: PouringSystem, critical_angle: float,
                      torque_limits: Sequence[float],
                      wall_time_ns: Callable[[np.ndarray], np.ndarray]
                      ) -> list[RecordedChannel]:
    """Return ``/slosh/scene`` and ``/slosh/signals`` of a recorded pour, for its MCAP file.

    Parameters
    ----------
    track : Track
        The pour at :data:`SCENE_RATE`.
    system, critical_angle, torque_limits
        The description, eta_c (rad) and u_p,i (N m).
    wall_time_ns : callable
        Plant time (ns) to the recording's log time (ns), so the scene plays in step with the
        recorded topics (``Recorder.wall_time_ns``).

    Returns
    -------
    list of RecordedChannel
        The scene (protobuf ``foxglove.SceneUpdate``) and the signals (JSON); publish time
        is the plant time.
    """
    samples = list(encoded_track(track, system, critical_angle, torque_limits))
    plant = np.array([s.plant_time_ns for s in samples], dtype=np.int64)
    logged = ([int(t) for t in np.maximum.accumulate(wall_time_ns(plant))] if len(samples)
              else [])
    schema = SceneUpdate.get_schema()
    return [
        RecordedChannel(SCENE_TOPIC, schema.name, schema.encoding, schema.data, 'protobuf',
                        [(t, s.plant_time_ns, s.scene) for t, s in zip(logged, samples)]),
        RecordedChannel(SIGNALS_TOPIC, SIGNALS_SCHEMA['title'], 'jsonschema',
                        json.dumps(SIGNALS_SCHEMA).encode(), 'json',
                        [(t, s.plant_time_ns, s.signals) for t, s in zip(logged, samples)]),
    ]


def scene_decoder(schema_data: bytes, name: str = 'foxglove.SceneUpdate'
                  ) -> Callable[[bytes], dict]:
    """Return a decoder of ``name`` messages built from a protobuf schema (a FileDescriptorSet).

    Reads a recording's scene back with the schema the file carries (needs ``protobuf``);
    the decoded message is a dict in protobuf's JSON mapping (camelCase field names).
    """
    from google.protobuf import descriptor_pb2, descriptor_pool, json_format, message_factory
    files = descriptor_pb2.FileDescriptorSet.FromString(schema_data)
    pool = descriptor_pool.DescriptorPool()
    for file in files.file:
        pool.Add(file)
    message_class = message_factory.GetMessageClass(pool.FindMessageTypeByName(name))

    def decode(payload: bytes) -> dict:
        return json_format.MessageToDict(message_class.FromString(payload))
    return decode
