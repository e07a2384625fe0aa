"""The UR5e as a Pinocchio model, built from Universal Robots' published DH table and masses.

Kinematics and link masses/centres of mass come from UR's own table for the UR5e
(``/work/shared/ur5e-facts.md``), *not* the ROS description (whose masses differ). The base
frame is UR's DH base frame (the ROS ``base_link`` is rotated by pi about z from it).

Link inertias: UR publishes none for the UR5e (it calls them negligible). Each link gets the
inertia of a uniform solid cylinder of the link's mass, sized like the link it stands for:

- links 2 and 3 (upper arm, forearm): rods of radius 0.045 m / 0.035 m whose length is the
  DH ``|a|`` (0.425 m / 0.3922 m), along the link frame's x axis (the axis from one joint to
  the next);
- links 1, 4, 5 (the shoulder and wrist housings): cylinders of radius 0.06 m / 0.045 m /
  0.045 m and length 0.12 m / 0.10 m / 0.10 m along the link frame's y axis (for DH
  alpha = +-pi/2 that is the axis of the joint turning the link: the housing's axis);
- link 6 (the flange disc): radius 0.045 m, 0.03 m thick, along z.

The radii are estimates of the arm's housings and tubes by eye (size-3 joints about
0.12 m across, wrist joints about 0.09 m), not measured figures. This gives 0.008 kg m^2
(shoulder), 0.125 / 0.037 kg m^2 (upper arm / forearm about their transverse axes) and
1-2e-3 kg m^2 for the wrist links: the right order of magnitude, which is all the
simulator needs. Link inertias never reach
the wrist sensor: it only feels what hangs after it (tool and payload).

Tool and payload bodies (the gripper, the held object) are attached rigidly to the flange
*after* the force-torque sensor (frame ``ft_sensor``, coincident with the flange: the UR's
built-in sensor is the flange), so the wrench the sensor measures is the wrench needed to
move those bodies. Gravity is Pinocchio's default, (0, 0, -9.81) m/s^2 in the base frame.

Names of frames, used throughout the packages: a vector says the frame of its axes last
(``force_contact_base_n``: in base axes); a rotation says both, target first:
``rotation_base_sensor`` is the 3x3 ``R`` with ``v_base = R @ v_sensor`` (the sensor's
orientation in the base frame; ``R.T`` maps the other way); ``sensor_position_base_m`` is
the sensor's origin in the base frame.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from robot.errors import ParameterError

#: Standard DH table of the UR5e: (d [m], a [m], alpha [rad]) per joint.
UR5E_DH: tuple[tuple[float, float, float], ...] = (
    (0.1625, 0.0, math.pi / 2),
    (0.0, -0.425, 0.0),
    (0.0, -0.3922, 0.0),
    (0.1333, 0.0, math.pi / 2),
    (0.0997, 0.0, -math.pi / 2),
    (0.0996, 0.0, 0.0),
)

#: Link masses [kg] (UR's table).
UR5E_MASSES_KG: tuple[float, ...] = (3.761, 8.058, 2.846, 1.37, 1.3, 0.365)

#: Link centres of mass [m], each in its DH link frame (UR's table).
UR5E_COMS_M: tuple[tuple[float, float, float], ...] = (
    (0.0, -0.02561, 0.00193),
    (0.2125, 0.0, 0.11336),
    (0.15, 0.0, 0.0265),
    (0.0, -0.0018, 0.01634),
    (0.0, 0.0018, 0.01634),
    (0.0, 0.0, -0.001159),
)

#: Solid-cylinder stand-ins for the link inertias: (radius [m], length [m], axis) per link.
UR5E_LINK_CYLINDERS: tuple[tuple[float, float, str], ...] = (
    (0.06, 0.12, "y"),
    (0.045, 0.425, "x"),
    (0.035, 0.3922, "x"),
    (0.045, 0.10, "y"),
    (0.045, 0.10, "y"),
    (0.045, 0.03, "z"),
)

#: Joint torque limits [Nm] (UR: 150 Nm for the size-3 joints, 28 Nm for the wrist).
UR5E_MAX_TORQUE_NM: tuple[float, ...] = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)

GRAVITY_M_S2 = 9.81


def cylinder_inertia(
    mass_kg: float, radius_m: float, length_m: float, axis: str
) -> tuple[float, float, float, float, float, float]:
    """Inertia of a uniform solid cylinder about its centre: (ixx, iyy, izz, 0, 0, 0) [kg m^2]."""
    axial = 0.5 * mass_kg * radius_m**2
    transverse = mass_kg * (3.0 * radius_m**2 + length_m**2) / 12.0
    if axis == "x":
        return (axial, transverse, transverse, 0.0, 0.0, 0.0)
    if axis == "y":
        return (transverse, axial, transverse, 0.0, 0.0, 0.0)
    if axis == "z":
        return (transverse, transverse, axial, 0.0, 0.0, 0.0)
    raise ParameterError("axis", axis, "expected 'x', 'y' or 'z'")


@dataclass(frozen=True)
class InertialParams:
    """A rigid body's inertial parameters, expressed in the flange (= sensor) frame.

    ``com_m`` is the centre of mass in the flange frame [m]; ``inertia_kgm2`` is
    (ixx, iyy, izz, ixy, ixz, iyz) about the centre of mass, in flange axes [kg m^2].
    """

    mass_kg: float
    com_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia_kgm2: tuple[float, float, float, float, float, float] = (0.0,) * 6

    def __post_init__(self) -> None:
        if not math.isfinite(self.mass_kg) or self.mass_kg < 0.0:
            raise ParameterError("mass_kg", self.mass_kg, "must be finite and >= 0")
        if len(self.com_m) != 3 or not all(math.isfinite(c) for c in self.com_m):
            raise ParameterError("com_m", self.com_m, "must be 3 finite numbers [m]")
        if len(self.inertia_kgm2) != 6 or not all(math.isfinite(v) for v in self.inertia_kgm2):
            raise ParameterError("inertia_kgm2", self.inertia_kgm2, "must be 6 finite numbers")
        eig = np.linalg.eigvalsh(self._inertia_matrix())
        scale = max(1e-9, float(np.max(np.abs(eig))))
        if eig[0] < -1e-9 * scale:
            raise ParameterError(
                "inertia_kgm2", self.inertia_kgm2, "must be positive semi-definite"
            )
        # A physical body's principal moments obey the triangle inequality.
        if eig[0] + eig[1] < eig[2] - 1e-6 * scale:
            raise ParameterError(
                "inertia_kgm2", self.inertia_kgm2, "principal moments violate I1 + I2 >= I3"
            )

    def _inertia_matrix(self) -> np.ndarray:
        ixx, iyy, izz, ixy, ixz, iyz = self.inertia_kgm2
        return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]], dtype=float)

    def to_pin(self) -> pin.Inertia:
        """The same body as a ``pin.Inertia`` in the flange frame."""
        return pin.Inertia(
            float(self.mass_kg), np.array(self.com_m, dtype=float), self._inertia_matrix()
        )

    def to_vector(self) -> np.ndarray:
        """Pinocchio's dynamic parameters (10,): m, m*c, then the inertia about the frame
        origin (Ixx, Ixy, Iyy, Ixz, Iyz, Izz), as ``pin.Inertia.toDynamicParameters`` gives."""
        return np.asarray(self.to_pin().toDynamicParameters(), dtype=float).copy()

    @classmethod
    def solid_cube(
        cls, mass_kg: float, com_m: tuple[float, float, float], side_m: float
    ) -> InertialParams:
        """A uniform solid cube of ``mass_kg`` and side ``side_m`` [m] centred on ``com_m``
        (flange frame): ``m s^2 / 6`` about each axis through its centre [kg m^2]."""
        i = mass_kg * side_m**2 / 6.0
        return cls(mass_kg, com_m, (i, i, i, 0.0, 0.0, 0.0))

    @classmethod
    def from_pin(cls, inertia: pin.Inertia) -> InertialParams:
        """Parameters of a ``pin.Inertia`` expressed in the flange frame."""
        mass = float(inertia.mass)
        if mass <= 0.0:
            return cls(0.0)
        com = tuple(float(c) for c in inertia.lever)
        i = [[float(v) for v in row] for row in np.asarray(inertia.inertia, dtype=float)]
        return cls(
            mass,
            (com[0], com[1], com[2]),
            (i[0][0], i[1][1], i[2][2], i[0][1], i[0][2], i[1][2]),
        )

    @classmethod
    def from_vector(cls, vector: np.ndarray) -> InertialParams:
        """Inverse of :meth:`to_vector`; raises ParameterError for a non-physical vector."""
        v = np.asarray(vector, dtype=float).reshape(-1)
        if v.shape != (10,) or not np.all(np.isfinite(v)):
            raise ParameterError("vector", vector, "expected 10 finite dynamic parameters")
        if v[0] < 0.0:
            raise ParameterError("mass_kg", float(v[0]), "must be >= 0")
        if v[0] == 0.0:
            return cls(0.0)
        return cls.from_pin(pin.Inertia.FromDynamicParameters(v))

    def combined(self, other: InertialParams) -> InertialParams:
        """The rigid union of two bodies, both in the flange frame."""
        if other.mass_kg == 0.0:
            return self
        if self.mass_kg == 0.0:
            return other
        return InertialParams.from_pin(self.to_pin() + other.to_pin())


#: Default gripper: a Robotiq 2F-85-like body, 0.9 kg (Robotiq gives 0.925 kg), its centre of
#: mass 0.058 m out along the flange z axis (about 40 % of its 0.15 m length, the heavy
#: coupling and motor sit near the flange), inertia of a solid cylinder of radius 0.04 m and
#: length 0.13 m along z (its housing).
ROBOTIQ_2F85 = InertialParams(0.9, (0.0, 0.0, 0.058), cylinder_inertia(0.9, 0.04, 0.13, "z"))

NO_LOAD = InertialParams(0.0)


def _dh_transform(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def dh_link_transforms(q: np.ndarray) -> list[np.ndarray]:
    """Base-frame poses (4x4) of DH link frames 1..6 at ``q`` [rad], by plain numpy."""
    q = np.asarray(q, dtype=float).reshape(6)
    poses = []
    t = np.eye(4)
    for qi, (d, a, alpha) in zip(q, UR5E_DH, strict=True):
        t = t @ _dh_transform(float(qi), d, a, alpha)
        poses.append(t)
    return poses


def dh_forward_kinematics(q: np.ndarray) -> np.ndarray:
    """Flange pose (4x4 homogeneous transform) in the base frame, straight from the DH table."""
    return dh_link_transforms(q)[-1]


def _dh_fixed_part(d: float, a: float, alpha: float) -> pin.SE3:
    """The constant part Tz(d) Tx(a) Rx(alpha) of a DH link transform."""
    return pin.SE3(_dh_transform(0.0, d, a, alpha))


class UR5eModel:
    """Pinocchio model of the UR5e with a tool (and optionally a payload) on its flange.

    Joint ``i`` sits in DH frame ``i-1`` and rotates about its z axis; link ``i``'s body
    carries UR's mass and centre of mass, placed by the constant DH part of link ``i``.
    Frames ``flange``, ``ft_sensor`` (same pose) and ``tcp`` (``tcp_offset_m`` along the
    flange z) hang on joint 6.
    """

    nq = 6

    def __init__(self, tool: InertialParams = ROBOTIQ_2F85, tcp_offset_m: float = 0.15) -> None:
        if not math.isfinite(tcp_offset_m) or not 0.0 <= tcp_offset_m <= 1.0:
            raise ParameterError("tcp_offset_m", tcp_offset_m, "must be within [0, 1] m")
        self.tool = tool
        self.load = NO_LOAD
        self.tcp_offset_m = float(tcp_offset_m)
        self.q_min_rad = np.full(6, -2.0 * math.pi)
        self.q_max_rad = np.full(6, 2.0 * math.pi)
        self.dq_max_rad_s = np.full(6, math.pi)
        for arr in (self.q_min_rad, self.q_max_rad, self.dq_max_rad_s):
            arr.setflags(write=False)

        model = pin.Model()
        model.name = "ur5e"
        parent = 0
        placement = pin.SE3.Identity()
        self._link_inertias: list[pin.Inertia] = []
        for i in range(6):
            d, a, alpha = UR5E_DH[i]
            jid = model.addJoint(
                parent,
                pin.JointModelRZ(),
                placement,
                f"joint{i + 1}",
                np.array([UR5E_MAX_TORQUE_NM[i]]),
                np.array([math.pi]),
                np.array([-2.0 * math.pi]),
                np.array([2.0 * math.pi]),
            )
            fixed = _dh_fixed_part(d, a, alpha)
            radius, length, axis = UR5E_LINK_CYLINDERS[i]
            link = InertialParams(
                UR5E_MASSES_KG[i],
                UR5E_COMS_M[i],
                cylinder_inertia(UR5E_MASSES_KG[i], radius, length, axis),
            ).to_pin()
            inertia_joint = fixed.act(link)
            self._link_inertias.append(inertia_joint)
            model.appendBodyToJoint(jid, inertia_joint, pin.SE3.Identity())
            joint_frame = model.addJointFrame(jid, -1)
            model.addBodyFrame(f"link{i + 1}", jid, fixed, joint_frame)
            parent = jid
            placement = fixed
        # ``placement`` is now the DH frame 6 (the flange) in joint 6's frame.
        self._flange_in_joint6 = placement
        frame_type = pin.FrameType.OP_FRAME
        link6 = model.getFrameId("link6")
        self.flange_frame_id = model.addFrame(pin.Frame("flange", 6, link6, placement, frame_type))
        self.sensor_frame_id = model.addFrame(
            pin.Frame("ft_sensor", 6, self.flange_frame_id, placement, frame_type)
        )
        tcp = placement * pin.SE3(np.eye(3), np.array([0.0, 0.0, self.tcp_offset_m]))
        self.tcp_frame_id = model.addFrame(
            pin.Frame("tcp", 6, self.flange_frame_id, tcp, frame_type)
        )
        model.gravity = pin.Motion(np.array([0.0, 0.0, -GRAVITY_M_S2, 0.0, 0.0, 0.0]))
        self.model = model
        self._apply_flange_bodies()

    def _apply_flange_bodies(self) -> None:
        flange_load = self.tool.combined(self.load)
        self.model.inertias[6] = self._link_inertias[5] + self._flange_in_joint6.act(
            flange_load.to_pin()
        )
        self.data = self.model.createData()

    @property
    def flange_load(self) -> InertialParams:
        """Everything the sensor carries: tool plus payload, in the flange frame."""
        return self.tool.combined(self.load)

    def with_load(self, load: InertialParams) -> UR5eModel:
        """A copy whose last body carries the tool plus ``load`` (both in the flange frame)."""
        other = copy.copy(self)
        other.model = self.model.copy()
        other._link_inertias = list(self._link_inertias)
        other.load = load
        other._apply_flange_bodies()
        return other

    def frame_pose(self, q: np.ndarray, frame_id: int) -> pin.SE3:
        """Pose of frame ``frame_id`` in the base frame at ``q`` [rad]."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return pin.SE3(self.data.oMf[frame_id])

    def flange_pose(self, q: np.ndarray) -> pin.SE3:
        """Pose of the flange (= sensor) frame in the base frame at ``q`` [rad]."""
        return self.frame_pose(q, self.flange_frame_id)

    def gravity_torques_nm(self, q: np.ndarray) -> np.ndarray:
        """Joint torques [Nm] (6,) that hold the arm, tool and payload still at ``q`` [rad]."""
        tau = pin.computeGeneralizedGravity(self.model, self.data, np.asarray(q, dtype=float))
        return np.array(tau, dtype=float)
