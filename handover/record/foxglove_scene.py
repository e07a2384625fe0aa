"""The arm, the object, the hand and the forces in Foxglove's 3D panel: standard schemas.

Three topics beside the episode log's own (:mod:`handover.record.schemas`), with Foxglove's
well-known schema names, so its 3D panel draws them without any set-up:

- ``/tf`` (``foxglove.FrameTransforms``), every 10th cycle (50 Hz): ``base`` -> ``link1`` ..
  ``link6`` from the measured joints through the model's forward kinematics (Pinocchio);
  ``link6`` is the flange;
- ``/scene/arm`` (``foxglove.SceneUpdate``), once a second and when the gripper's opening
  changed: the arm's links and joint housings and the gripper's body as cylinders and a cube,
  and the fingers (their gap is the opening), each entity locked to its link frame (the shapes
  of :mod:`handover.view.arm_shapes`; repeated so that a seek finds them);
- ``/scene/handover`` (``foxglove.SceneUpdate``), every 10th cycle: the object (a cube), the
  person's hand (a sphere, while they act on the object), the compensated contact force and
  the release gate's pull as arrows at the object (:mod:`handover.view.placement`). An entity
  with nothing to draw is sent with empty primitive lists, which replaces what it showed.

Their JSON schemas (:mod:`handover.record.foxglove_schemas`) follow Foxglove's published
definitions; the messages carry every field of the entities they use. Coordinates are rounded
to 1 um and colours to 1/1000: they are drawn, not computed with, and the log stays small.
The writer's child process builds them from the cycle records it receives
(:class:`FoxgloveScene`), off the control loop.
"""

from __future__ import annotations

import math
from typing import Any

from handover.record.cycle import CycleRecord
from handover.record.foxglove_schemas import PRIMITIVES, SCENE_ARM, SCENE_HANDOVER, TF
from handover.view.arm_shapes import (
    BASE_FRAME,
    HAND_COLOR,
    LINK_FRAMES,
    OBJECT_COLOR,
    OBJECT_SIZE_M,
    ArmKinematics,
    Shape,
    arm_shapes,
    fingers,
    quaternion_xyzw,
)
from handover.view.frame import FrameTracker
from handover.view.placement import HAND_RADIUS_M, Arrow, Placer

#: Cycles between two /tf and /scene/handover messages: 50 Hz at the loop's 500 Hz.
EVERY_CYCLES = 10
#: Seconds between two /scene/arm messages when the fingers do not move.
ARM_EVERY_S = 1.0

_IDENTITY = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
CONTACT_COLOR = (0.85, 0.2, 0.15)
PULL_COLOR = (0.1, 0.65, 0.3)


def _r(value: float) -> float:
    return round(float(value), 6)


def _xyz(v: Any) -> dict[str, float]:
    return {"x": _r(v[0]), "y": _r(v[1]), "z": _r(v[2])}


def _quaternion(rotation: Any) -> dict[str, float]:
    x, y, z, w = quaternion_xyzw(rotation)
    return {"x": _r(x), "y": _r(y), "z": _r(z), "w": _r(w)}


def _pose(position: Any, rotation: Any) -> dict[str, Any]:
    return {"position": _xyz(position), "orientation": _quaternion(rotation)}


def _color(rgb: tuple[float, float, float], alpha: float = 1.0) -> dict[str, float]:
    return {"r": round(rgb[0], 3), "g": round(rgb[1], 3), "b": round(rgb[2], 3), "a": alpha}


# Constant parts, shared by every message (the encoder only reads them).
_OBJECT_SIZE = _xyz((OBJECT_SIZE_M,) * 3)
_OBJECT_COLOR = _color(OBJECT_COLOR)
_HAND_SIZE = _xyz((2 * HAND_RADIUS_M,) * 3)
_HAND_COLOR = _color(HAND_COLOR)


def stamp(t_s: float) -> dict[str, int]:
    """Foxglove's ``time`` of episode time ``t_s`` [s]."""
    sec, nsec = divmod(round(t_s * 1e9), 1_000_000_000)
    return {"sec": int(sec), "nsec": int(nsec)}


def entity(
    time: dict[str, int], frame_id: str, id_: str, frame_locked: bool, **primitives: list[Any]
) -> dict[str, Any]:
    """A ``foxglove.SceneEntity`` with every field (primitive lists empty unless given)."""
    message: dict[str, Any] = {
        "timestamp": time,
        "frame_id": frame_id,
        "id": id_,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": frame_locked,
        "metadata": [],
    }
    for name in PRIMITIVES:
        message[name] = primitives.pop(name, [])
    if primitives:
        raise ValueError(f"not a SceneEntity primitive: {sorted(primitives)}")
    return message


def _shape_primitive(shape: Shape) -> tuple[str, dict[str, Any]]:
    pose = _pose(shape.position_m, shape.rotation)
    size = _xyz(shape.size_m)
    color = _color(shape.color)
    if shape.kind == "cylinder":
        cylinder = {"pose": pose, "size": size, "bottom_scale": 1.0, "top_scale": 1.0}
        return "cylinders", {**cylinder, "color": color}
    return "cubes", {"pose": pose, "size": size, "color": color}


def _by_frame(shapes: list[Shape]) -> dict[str, dict[str, list[Any]]]:
    """The shapes' primitives, grouped by frame and kind."""
    by_frame: dict[str, dict[str, list[Any]]] = {}
    for shape in shapes:
        kind, primitive = _shape_primitive(shape)
        by_frame.setdefault(shape.frame, {}).setdefault(kind, []).append(primitive)
    return by_frame


def _shape_entities(
    time: dict[str, int], by_frame: dict[str, dict[str, list[Any]]], prefix: str
) -> list[dict[str, Any]]:
    """One frame-locked entity per frame holding its shapes' primitives."""
    return [
        entity(time, frame, f"{prefix}/{frame}", True, **primitives)
        for frame, primitives in by_frame.items()
    ]


def _arrow(arrow: Arrow | None, rgb: tuple[float, float, float]) -> list[dict[str, Any]]:
    if arrow is None:
        return []
    dx, dy, dz = arrow.vector_m.tolist()
    length = math.sqrt(dx * dx + dy * dy + dz * dz)
    dx, dy, dz = dx / length, dy / length, dz / length
    # Foxglove's arrow points along its pose's +x: the shortest rotation taking x to d is
    # the quaternion (x, y, z, w) = (0, -dz, dy, 1 + dx), normalised (about z when d = -x).
    w = 1.0 + dx
    norm = math.sqrt(w * w + dy * dy + dz * dz)
    q = (0.0, 0.0, 1.0, 0.0) if norm < 1e-9 else (0.0, -dz / norm, dy / norm, w / norm)
    orientation = {"x": _r(q[0]), "y": _r(q[1]), "z": _r(q[2]), "w": _r(q[3])}
    head = min(0.03, 0.35 * length)
    return [
        {
            "pose": {"position": _xyz(arrow.tail_m.tolist()), "orientation": orientation},
            "shaft_length": _r(length - head),
            "shaft_diameter": 0.01,
            "head_length": _r(head),
            "head_diameter": 0.025,
            "color": _color(rgb),
        }
    ]


class FoxgloveScene:
    """Builds the Foxglove topics' messages from the cycle records, one record at a time.

    :meth:`messages` takes every cycle (it follows the chart state, the gate and the truth
    like the live viewer's feed) and returns ``(topic, message)`` pairs on every
    ``every_cycles``-th one. A cycle whose joints are not finite (a faulty reading) gets none.
    """

    def __init__(
        self,
        every_cycles: int = EVERY_CYCLES,
        arm_every_s: float = ARM_EVERY_S,
        kinematics: ArmKinematics | None = None,
    ) -> None:
        self._every = every_cycles
        self._arm_every_s = arm_every_s
        self._kinematics = kinematics or ArmKinematics()
        self._shapes = _by_frame(arm_shapes(self._kinematics))
        self._placer = Placer(self._kinematics)
        self._tracker = FrameTracker()
        self._cycles = 0
        self._next_arm_s = -math.inf
        self._finger_gap_m = math.nan
        self._finger_cubes: dict[str, dict[str, list[Any]]] = {}

    def _fingers(self, time: dict[str, int], gap_m: float) -> list[dict[str, Any]]:
        """The fingers' entity (their shapes built again only when the gap changes)."""
        if gap_m != self._finger_gap_m:
            self._finger_gap_m = gap_m
            self._finger_cubes = _by_frame(list(fingers(gap_m)))
        return _shape_entities(time, self._finger_cubes, "gripper")

    def messages(self, record: CycleRecord) -> list[tuple[str, dict[str, Any]]]:
        """The messages due at ``record`` (none on most cycles)."""
        self._tracker.update(record)
        n = self._cycles
        self._cycles = n + 1
        if n % self._every or not math.isfinite(sum(record.q_rad.tolist())):
            return []
        frame = self._tracker.frame(record)
        placement = self._placer.place(frame)
        time = stamp(frame.t_s)
        link_rows = [transform.tolist() for transform in placement.link_transforms]
        out: list[tuple[str, dict[str, Any]]] = [
            (
                TF.name,
                {
                    "transforms": [
                        {
                            "timestamp": time,
                            "parent_frame_id": BASE_FRAME,
                            "child_frame_id": name,
                            "translation": _xyz((rows[0][3], rows[1][3], rows[2][3])),
                            "rotation": _quaternion([row[:3] for row in rows[:3]]),
                        }
                        for name, rows in zip(LINK_FRAMES, link_rows, strict=True)
                    ]
                },
            )
        ]
        gap = placement.finger_gap_m
        if frame.t_s >= self._next_arm_s or gap != self._finger_gap_m:
            self._next_arm_s = frame.t_s + self._arm_every_s
            arm = [*_shape_entities(time, self._shapes, "arm"), *self._fingers(time, gap)]
            out.append((SCENE_ARM.name, {"deletions": [], "entities": arm}))
        obj = {
            "pose": _pose(placement.object_position_m, placement.object_rotation),
            "size": _OBJECT_SIZE,
            "color": _OBJECT_COLOR,
        }
        hand = []
        if placement.hand_position_m is not None:
            hand = [
                {
                    "pose": _pose(placement.hand_position_m, _IDENTITY),
                    "size": _HAND_SIZE,
                    "color": _HAND_COLOR,
                }
            ]
        entities = [
            entity(time, BASE_FRAME, "object", False, cubes=[obj]),
            entity(time, BASE_FRAME, "hand", False, spheres=hand),
            entity(
                time,
                BASE_FRAME,
                "contact_force",
                False,
                arrows=_arrow(placement.contact_force, CONTACT_COLOR),
            ),
            entity(time, BASE_FRAME, "pull", False, arrows=_arrow(placement.pull, PULL_COLOR)),
        ]
        out.append((SCENE_HANDOVER.name, {"deletions": [], "entities": entities}))
        return out
