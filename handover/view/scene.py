"""The 3D scene in the browser (viser): the arm from the model, the object, the hand, the forces.

:class:`HandoverScene` builds the scene once: a frame node per link (``/arm/link1`` ..
``/arm/link6``) holding the shapes of :mod:`handover.view.arm_shapes`, the two fingers, the
object, the person's hand, the contact-force and pull arrows, the handover pose (axes at the
flange's goal and a ghost of the object where it is presented) and a floor grid. Then
:meth:`HandoverScene.show` moves what moved for one :class:`~handover.view.frame.ViewFrame`:
six link poses, the finger gap, the object, the hand and the arrows, in one atomic update.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin
import viser

from handover.view.arm_shapes import (
    BASE_FRAME,
    HAND_COLOR,
    LINK_FRAMES,
    OBJECT_COLOR,
    OBJECT_POINT_M,
    OBJECT_SIZE_M,
    ArmKinematics,
    Shape,
    arm_shapes,
    fingers,
    quaternion_xyzw,
)
from handover.view.feed import ViewSetup
from handover.view.frame import ViewFrame
from handover.view.placement import HAND_RADIUS_M, Arrow, Placer

CONTACT_RGB = (0.85, 0.2, 0.15)
PULL_RGB = (0.1, 0.65, 0.3)
#: Where the browser's camera starts: from the side, the robot's base on the left and the
#: handover pose in front of it (the panel floats on the right) [m].
CAMERA_POSITION_M = (0.55, -1.65, 0.9)
CAMERA_LOOK_AT_M = (0.55, 0.0, 0.25)
CAMERA_FOV_RAD = float(np.deg2rad(50.0))


def wxyz(rotation: Any) -> tuple[float, float, float, float]:
    """viser's (w, x, y, z) quaternion of a rotation matrix."""
    x, y, z, w = quaternion_xyzw(rotation)
    return (w, x, y, z)


def _node_name(shape: Shape) -> str:
    return f"/arm/{shape.frame}/{shape.name}"


class HandoverScene:
    """The scene of one viser server; :meth:`show` draws a frame."""

    def __init__(
        self,
        server: viser.ViserServer,
        setup: ViewSetup,
        kinematics: ArmKinematics | None = None,
    ) -> None:
        self.server = server
        self.kinematics = kinematics or ArmKinematics()
        self.placer = Placer(self.kinematics, setup.person_direction_xy)
        scene = server.scene
        scene.set_up_direction("+z")
        # No environment map: its HDR image costs software WebGL (no GPU) tens of seconds to
        # prefilter; the default lights and an ambient light show the shapes as well.
        scene.configure_environment_map(None)
        scene.add_light_ambient("/ambient", intensity=1.0)
        scene.add_grid(
            "/floor",
            width=2.0,
            height=2.0,
            cell_size=0.1,
            section_size=0.5,
            plane="xy",
            position=(0.3, 0.0, 0.0),
        )
        self._links: dict[str, viser.FrameHandle] = {
            name: scene.add_frame(f"/arm/{name}", show_axes=False)
            for name in (BASE_FRAME, *LINK_FRAMES)
        }
        for shape in arm_shapes(self.kinematics):
            self._add_shape(shape)
        self._fingers = [self._add_shape(s) for s in fingers(OBJECT_SIZE_M)]
        self._object = scene.add_box("/object", color=OBJECT_COLOR, dimensions=(OBJECT_SIZE_M,) * 3)
        self._hand = scene.add_icosphere(
            "/hand", radius=HAND_RADIUS_M, color=HAND_COLOR, visible=False
        )
        no_arrow = np.zeros((1, 2, 3), dtype=np.float32)
        self._contact = scene.add_arrows(
            "/contact_force",
            no_arrow,
            CONTACT_RGB,
            shaft_radius=0.005,
            head_radius=0.012,
            head_length=0.025,
            visible=False,
        )
        self._pull = scene.add_arrows(
            "/pull",
            no_arrow,
            PULL_RGB,
            shaft_radius=0.005,
            head_radius=0.012,
            head_length=0.025,
            visible=False,
        )
        if setup.handover_position_m is not None:
            rotation = pin.rpy.rpyToMatrix(*(setup.orientation_rpy or (np.pi, 0.0, 0.0)))
            goal = pin.SE3(np.asarray(rotation), np.array(setup.handover_position_m))
            scene.add_frame(
                "/handover_pose",
                axes_length=0.08,
                axes_radius=0.004,
                wxyz=wxyz(goal.rotation),
                position=goal.translation,
            )
            scene.add_box(
                "/handover_pose/object",
                color=OBJECT_COLOR,
                dimensions=(OBJECT_SIZE_M,) * 3,
                opacity=0.3,
                position=OBJECT_POINT_M,
            )
        server.initial_camera.position = CAMERA_POSITION_M
        server.initial_camera.look_at = CAMERA_LOOK_AT_M
        server.initial_camera.up = (0.0, 0.0, 1.0)
        server.initial_camera.fov = CAMERA_FOV_RAD

    def _add_shape(self, shape: Shape) -> viser.SceneNodeHandle:
        scene = self.server.scene
        if shape.kind == "cylinder":
            return scene.add_cylinder(
                _node_name(shape),
                radius=shape.size_m[0] / 2,
                height=shape.size_m[2],
                color=shape.color,
                wxyz=wxyz(shape.rotation),
                position=shape.position_m,
            )
        return scene.add_box(
            _node_name(shape),
            color=shape.color,
            dimensions=shape.size_m,
            wxyz=wxyz(shape.rotation),
            position=shape.position_m,
        )

    def show(self, frame: ViewFrame) -> None:
        """Move everything to where ``frame`` has it."""
        placement = self.placer.place(frame)
        with self.server.atomic():
            for name, transform in zip(LINK_FRAMES, placement.link_transforms, strict=True):
                handle = self._links[name]
                handle.position = transform[:3, 3]
                handle.wxyz = wxyz(transform[:3, :3])
            gap = placement.finger_gap_m
            for finger, shape in zip(self._fingers, fingers(gap), strict=True):
                finger.position = shape.position_m
            self._object.position = placement.object_position_m
            self._object.wxyz = wxyz(placement.object_rotation)
            self._hand.visible = placement.hand_position_m is not None
            if placement.hand_position_m is not None:
                self._hand.position = placement.hand_position_m
            _set_arrow(self._contact, placement.contact_force)
            _set_arrow(self._pull, placement.pull)


def _set_arrow(handle: viser.ArrowsHandle, arrow: Arrow | None) -> None:
    handle.visible = arrow is not None
    if arrow is not None:
        points = np.stack([arrow.tail_m, arrow.tail_m + arrow.vector_m])[None, :, :]
        handle.points = points.astype(np.float32)
