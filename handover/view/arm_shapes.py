"""The UR5e drawn from its kinematics: link frames by Pinocchio, and shapes fixed in them.

UR publishes no meshes for the UR5e in this project's model (``robot/model.py`` is built from
the DH table), so the arm is drawn from the kinematics alone: a cylinder between consecutive
DH frame origins (the link between two joints), a shorter, thicker cylinder along each joint's
axis (its housing), and on the flange a gripper body with two fingers. Every shape is fixed in
one link frame, so a viewer moves six frames per update and the shapes follow; the same list
feeds the browser viewer (:mod:`handover.view.scene`) and Foxglove's 3D panel
(:mod:`handover.record.foxglove_scene`).

Frames: ``base`` (UR's DH base frame, z up) and ``link1`` .. ``link6`` (DH frames 1..6;
``link6`` is the flange). Sizes [m]: radii 0.06 m for the shoulder, 0.045-0.035 m for the arm's
tubes and the wrist, by eye from the robot, as in the model's inertia stand-ins.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from robot.model import UR5eModel

#: The moving frames, base to flange.
LINK_FRAMES: tuple[str, ...] = ("link1", "link2", "link3", "link4", "link5", "link6")
BASE_FRAME = "base"

#: The Robotiq 2F-85's stroke: inner finger gap when fully open [m].
GRIPPER_STROKE_M = 0.085
#: The object as drawn: a cube of this side [m], centred between the fingertips at
#: ``OBJECT_POINT_M`` (flange frame), where the simulated person touches it
#: (``handover.world.person.DEFAULT_POINT_M``; a test keeps the two equal: importing the
#: person here would load the touch synthesis into every reader of a log).
OBJECT_SIZE_M = 0.05
OBJECT_POINT_M = (0.0, 0.0, 0.16)
#: The fingers, flange frame: from this height to the next [m] (tips past the object).
FINGER_Z_M = (0.105, 0.19)
FINGER_THICKNESS_M = 0.012
FINGER_WIDTH_M = 0.022

ARM_GREY = (0.62, 0.66, 0.72)
JOINT_BLUE = (0.16, 0.38, 0.64)
GRIPPER_DARK = (0.2, 0.2, 0.22)
OBJECT_COLOR = (0.95, 0.6, 0.1)
HAND_COLOR = (0.87, 0.66, 0.55)


@dataclass(frozen=True, slots=True)
class Shape:
    """One solid fixed in ``frame``: a ``cylinder`` (``size`` = diameter, diameter, length,
    its axis the local z) or a ``box`` (``size`` = x, y, z edges) [m], centred at
    ``position_m`` with orientation ``rotation`` (3x3) in that frame; ``color`` RGB 0..1."""

    name: str
    frame: str
    kind: str
    size_m: tuple[float, float, float]
    position_m: tuple[float, float, float]
    rotation: tuple[tuple[float, float, float], ...]
    color: tuple[float, float, float]


class ArmKinematics:
    """Base-frame poses of the link frames at a joint configuration, by Pinocchio.

    Kinematics only: the model's tool and payload (inertia) play no part.
    """

    def __init__(self, model: UR5eModel | None = None) -> None:
        self.model = model or UR5eModel()
        self._data = self.model.model.createData()
        self._ids = [self.model.model.getFrameId(name) for name in LINK_FRAMES]

    def link_poses(self, q_rad: np.ndarray) -> list[pin.SE3]:
        """Poses of ``link1`` .. ``link6`` in the base frame at ``q_rad`` [rad] (copies)."""
        model, data = self.model.model, self._data
        pin.framesForwardKinematics(model, data, np.asarray(q_rad, dtype=float))
        return [pin.SE3(data.oMf[i]) for i in self._ids]

    def link_transforms(self, q_rad: np.ndarray) -> list[np.ndarray]:
        """The same poses as 4x4 homogeneous transforms (base <- link) [m]: one conversion
        from Pinocchio per frame, the form the viewers use on every frame."""
        model, data = self.model.model, self._data
        pin.framesForwardKinematics(model, data, np.asarray(q_rad, dtype=float))
        return [data.oMf[i].homogeneous for i in self._ids]

    def flange_pose(self, q_rad: np.ndarray) -> pin.SE3:
        """The flange (``link6``) in the base frame at ``q_rad`` [rad]."""
        return self.link_poses(q_rad)[-1]


def quaternion_xyzw(rotation: Any) -> tuple[float, float, float, float]:
    """The unit quaternion (x, y, z, w) of a rotation matrix (3x3), w >= 0.

    In plain floats (Shepperd's method): converting each matrix to an Eigen quaternion costs
    more than the rest of a message."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = (
        rotation.tolist() if isinstance(rotation, np.ndarray) else rotation
    )
    trace = m00 + m11 + m22
    if trace > 0.0:
        k = 0.5 / math.sqrt(trace + 1.0)
        q = ((m21 - m12) * k, (m02 - m20) * k, (m10 - m01) * k, 0.25 / k)
    elif m00 > m11 and m00 > m22:
        k = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        q = (0.25 * k, (m01 + m10) / k, (m02 + m20) / k, (m21 - m12) / k)
    elif m11 > m22:
        k = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        q = ((m01 + m10) / k, 0.25 * k, (m12 + m21) / k, (m02 - m20) / k)
    else:
        k = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        q = ((m02 + m20) / k, (m12 + m21) / k, 0.25 * k, (m10 - m01) / k)
    sign = -1.0 if q[3] < 0.0 else 1.0
    norm = sign / math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return (q[0] * norm, q[1] * norm, q[2] * norm, q[3] * norm)


def _axis_rotation(direction: np.ndarray) -> np.ndarray:
    """A rotation whose z axis is ``direction`` (any unit vector)."""
    z = direction / np.linalg.norm(direction)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _tuple3(v: np.ndarray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def _rows(r: np.ndarray) -> tuple[tuple[float, float, float], ...]:
    return tuple(_tuple3(row) for row in r)


def _cylinder(
    name: str,
    frame: str,
    frame_pose: pin.SE3,
    a_base: np.ndarray,
    b_base: np.ndarray,
    radius_m: float,
    color: tuple[float, float, float],
) -> Shape:
    """A cylinder from ``a_base`` to ``b_base`` (base frame, at the reference q), fixed in
    ``frame`` whose pose there is ``frame_pose``."""
    inv = frame_pose.inverse()
    a, b = inv.act(a_base), inv.act(b_base)
    length = float(np.linalg.norm(b - a))
    return Shape(
        name,
        frame,
        "cylinder",
        (2 * radius_m, 2 * radius_m, length),
        _tuple3((a + b) / 2.0),
        _rows(_axis_rotation(b - a)),
        color,
    )


def _link_cylinders(kinematics: ArmKinematics) -> list[Shape]:
    """Links and joint housings, computed at q = 0 and expressed in their own frames."""
    poses = [pin.SE3.Identity(), *kinematics.link_poses(np.zeros(6))]
    names = [BASE_FRAME, *LINK_FRAMES]
    origin = [np.array(p.translation) for p in poses]
    axis = [np.array(p.rotation[:, 2]) for p in poses]
    link_radius = (0.06, 0.045, 0.038, 0.035, 0.035, 0.035)
    shapes = [
        # The link from joint i's axis to joint i+1's, rigid in DH frame i (base: the column).
        _cylinder(
            f"link{i}",
            names[0 if i == 1 else i],
            poses[0 if i == 1 else i],
            origin[i - 1],
            origin[i],
            link_radius[i - 1],
            ARM_GREY,
        )
        for i in range(1, 7)
    ]
    housing = ((0.06, 0.14), (0.05, 0.12), (0.045, 0.10), (0.042, 0.09), (0.042, 0.09))
    for j, (radius, length) in zip(range(2, 7), housing, strict=True):
        # Joint j turns about the z axis of DH frame j-1, at its origin.
        c, z = origin[j - 1], axis[j - 1]
        shapes.append(
            _cylinder(
                f"joint{j}",
                names[j - 1],
                poses[j - 1],
                c - z * length / 2,
                c + z * length / 2,
                radius,
                JOINT_BLUE,
            )
        )
    return shapes


_IDENTITY = _rows(np.eye(3))


def gripper_body() -> Shape:
    """The gripper's housing on the flange (fixed; the fingers move, :func:`fingers`)."""
    height = FINGER_Z_M[0]
    return Shape(
        "gripper",
        LINK_FRAMES[-1],
        "box",
        (0.075, 0.06, height),
        (0.0, 0.0, height / 2),
        _IDENTITY,
        GRIPPER_DARK,
    )


def finger_gap_m(opening: float, object_in_hand: bool) -> float:
    """The inner gap between the fingers [m] for a gripper ``opening`` (0 closed .. 1 open):
    the stroke times the opening, never narrower than the object while it is in the hand."""
    gap = GRIPPER_STROKE_M * min(max(float(opening), 0.0), 1.0) if np.isfinite(opening) else 0.0
    return max(gap, OBJECT_SIZE_M) if object_in_hand else gap


def fingers(gap_m: float) -> tuple[Shape, Shape]:
    """The two fingers, flange frame, ``gap_m`` apart along the flange's y axis."""
    z0, z1 = FINGER_Z_M
    y = gap_m / 2 + FINGER_THICKNESS_M / 2
    size = (FINGER_WIDTH_M, FINGER_THICKNESS_M, z1 - z0)
    return tuple(  # type: ignore[return-value]
        Shape(
            name,
            LINK_FRAMES[-1],
            "box",
            size,
            (0.0, sign * y, (z0 + z1) / 2),
            _IDENTITY,
            GRIPPER_DARK,
        )
        for name, sign in (("finger_left", 1.0), ("finger_right", -1.0))
    )


def arm_shapes(kinematics: ArmKinematics | None = None) -> list[Shape]:
    """Every fixed shape of the arm and the gripper housing (the fingers move: :func:`fingers`)."""
    return [*_link_cylinders(kinematics or ArmKinematics()), gripper_body()]
