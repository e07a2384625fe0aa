"""Where each thing of the scene is at one instant: links, fingers, object, hand, arrows.

:func:`place` turns a :class:`~handover.view.frame.ViewFrame` into base-frame positions (the
browser viewer and the Foxglove scene draw the same numbers):

- the link frames from the measured joints (Pinocchio forward kinematics);
- the object: between the fingertips while in the hand (``OBJECT_POINT_M`` on the flange's
  z axis, where the simulated person touches it); where the fingers let it go once taken; on
  the floor below that point once dropped;
- the person's hand beside the object, on the person's side (away from the robot's base, or
  ``person_direction_xy`` when the controller was configured with one), while any of their
  actions acts or while they hold it;
- the compensated contact force (what the person exerts on the object) as an arrow whose head
  is at the object (a lift comes from below), ``FORCE_SCALE_M_PER_N`` long per newton; and the
  pull the release gate measures (the horizontal force away from the robot) as an arrow from
  the object towards the person, while the gate reads.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from handover.view.arm_shapes import OBJECT_POINT_M, OBJECT_SIZE_M, ArmKinematics, finger_gap_m
from handover.view.frame import ViewFrame

#: Arrow length per newton of force [m/N]: 5 N is 20 cm (a take lifts a few newtons).
FORCE_SCALE_M_PER_N = 0.04
#: Forces below this are not drawn [N] (the sensor's noise is about 0.15 N).
MIN_ARROW_N = 0.5
#: The hand's centre from the object's centre, towards the person [m].
HAND_OFFSET_M = 0.06
HAND_RADIUS_M = 0.035


@dataclass(frozen=True, slots=True)
class Arrow:
    """An arrow from ``tail_m`` along ``vector_m`` (base frame [m]) for ``force_n`` newtons."""

    tail_m: np.ndarray
    vector_m: np.ndarray
    force_n: float


@dataclass(frozen=True, slots=True)
class Placement:
    """Base-frame poses of everything drawn at one instant; ``None``: not drawn now."""

    link_transforms: list[np.ndarray]  # link1 .. link6, 4x4 (base <- link) [m]
    finger_gap_m: float
    object_position_m: np.ndarray
    object_rotation: np.ndarray  # (3, 3)
    hand_position_m: np.ndarray | None
    contact_force: Arrow | None
    pull: Arrow | None


def _unit_xy(x: float, y: float) -> np.ndarray | None:
    n = math.hypot(x, y)
    if not math.isfinite(n) or n < 1e-6:
        return None
    return np.array([x / n, y / n, 0.0])


class Placer:
    """Places a frame's things; keeps its own kinematics data (not thread-safe)."""

    def __init__(
        self,
        kinematics: ArmKinematics | None = None,
        person_direction_xy: tuple[float, float] | None = None,
    ) -> None:
        self.kinematics = kinematics or ArmKinematics()
        self._person_xy = (
            None
            if person_direction_xy is None
            else _unit_xy(float(person_direction_xy[0]), float(person_direction_xy[1]))
        )
        self._point = np.array(OBJECT_POINT_M, dtype=float)
        self._left: tuple[tuple[float, ...], np.ndarray] | None = None

    def _flange_at(self, q_rad: tuple[float, ...]) -> np.ndarray:
        """The flange's transform at ``q_rad`` (the last one asked for is kept)."""
        if self._left is None or self._left[0] != q_rad:
            transform = self.kinematics.link_transforms(np.array(q_rad, dtype=float))[-1]
            self._left = (q_rad, transform)
        return self._left[1]

    def place(self, frame: ViewFrame) -> Placement:
        """Where everything of ``frame`` is drawn (base frame)."""
        q = np.array(frame.q_rad, dtype=float)
        if not math.isfinite(float(q.sum())):  # a faulty reading: the arm at rest, not nowhere
            q = np.zeros(6)
        links = self.kinematics.link_transforms(q)
        flange = links[-1]
        in_hand = frame.object_in_hand
        holder = flange
        if not in_hand and frame.object_left_q_rad is not None:
            holder = self._flange_at(frame.object_left_q_rad)
        rotation = holder[:3, :3]
        position = rotation @ self._point + holder[:3, 3]
        if not in_hand and frame.object_dropped:
            position = np.array([position[0], position[1], OBJECT_SIZE_M / 2])
            rotation = np.eye(3)
        towards_person = self._person_xy
        if towards_person is None:
            towards_person = _unit_xy(float(flange[0, 3]), float(flange[1, 3]))
        hand = None
        if (frame.person_acting or frame.person_holding) and towards_person is not None:
            hand = position + HAND_OFFSET_M * towards_person
        return Placement(
            link_transforms=links,
            finger_gap_m=finger_gap_m(frame.gripper_opening, in_hand),
            object_position_m=position,
            object_rotation=rotation,
            hand_position_m=hand,
            contact_force=self._contact_arrow(frame, position),
            pull=self._pull_arrow(frame, position, towards_person),
        )

    @staticmethod
    def _contact_arrow(frame: ViewFrame, at_m: np.ndarray) -> Arrow | None:
        fx, fy, fz = frame.force_contact_base_n
        magnitude = math.sqrt(fx * fx + fy * fy + fz * fz)
        if not math.isfinite(magnitude) or magnitude < MIN_ARROW_N:
            return None
        vector = np.array([fx, fy, fz]) * FORCE_SCALE_M_PER_N
        return Arrow(at_m - vector, vector, magnitude)  # its head at the object, pushing it

    @staticmethod
    def _pull_arrow(
        frame: ViewFrame, at_m: np.ndarray, towards_person: np.ndarray | None
    ) -> Arrow | None:
        if not frame.gate_engaged or frame.gate is None or towards_person is None:
            return None
        pull = frame.gate.get("pull_n")
        if not isinstance(pull, int | float) or not math.isfinite(pull) or pull < MIN_ARROW_N:
            return None
        return Arrow(at_m, towards_person * float(pull) * FORCE_SCALE_M_PER_N, float(pull))
