"""The Pinocchio UR5e against UR's DH table computed independently in numpy."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from robot.errors import ParameterError
from robot.model import (
    NO_LOAD,
    ROBOTIQ_2F85,
    UR5E_COMS_M,
    UR5E_MASSES_KG,
    InertialParams,
    UR5eModel,
    dh_forward_kinematics,
    dh_link_transforms,
)

CONFIGS = [
    np.zeros(6),
    np.array([0.0, -math.pi / 2, 0.0, -math.pi / 2, 0.0, 0.0]),
    np.array([0.3, -1.2, 1.5, -1.9, -1.57, 0.4]),
    np.array([-2.5, 0.7, -2.2, 3.0, 1.1, -5.0]),
    np.array([6.0, -6.0, 2.0, -0.5, 4.0, 1.0]),
]


def _gravity_from_dh(q: np.ndarray, tool: InertialParams) -> np.ndarray:
    """sum_i m_i * 9.81 * e_z . (dp_com_i/dq) with geometric Jacobians of the DH chain."""
    poses = dh_link_transforms(q)
    origins = [np.zeros(3)] + [t[:3, 3] for t in poses]
    axes = [np.array([0.0, 0.0, 1.0])] + [t[:3, 2] for t in poses]
    bodies = [
        (m, poses[i], np.array(c))
        for i, (m, c) in enumerate(zip(UR5E_MASSES_KG, UR5E_COMS_M, strict=True))
    ]
    bodies.append((tool.mass_kg, poses[5], np.array(tool.com_m)))
    tau = np.zeros(6)
    for idx, (mass, pose, com_local) in enumerate(bodies):
        last_joint = min(idx, 5)
        com = pose[:3, :3] @ com_local + pose[:3, 3]
        for j in range(last_joint + 1):
            jv = np.cross(axes[j], com - origins[j])
            tau[j] += mass * 9.81 * jv[2]
    return tau


@pytest.mark.parametrize("q", CONFIGS)
def test_flange_pose_equals_dh_product(q: np.ndarray) -> None:
    model = UR5eModel()
    expected = dh_forward_kinematics(q)
    assert np.allclose(model.flange_pose(q).homogeneous, expected, atol=1e-9, rtol=0)
    sensor = model.frame_pose(q, model.sensor_frame_id).homogeneous
    assert np.allclose(sensor, expected, atol=1e-9, rtol=0)


def test_tcp_is_offset_along_flange_z() -> None:
    model = UR5eModel(tcp_offset_m=0.2)
    q = CONFIGS[2]
    flange = dh_forward_kinematics(q)
    tcp = model.frame_pose(q, model.tcp_frame_id).homogeneous
    assert np.allclose(tcp[:3, 3], flange[:3, 3] + 0.2 * flange[:3, 2], atol=1e-12)


def test_reach_at_zero_matches_datasheet() -> None:
    # At q = 0 the arm is stretched out: |x| = 0.425 + 0.3922 m along the DH base x axis.
    p = dh_forward_kinematics(np.zeros(6))[:3, 3]
    assert p[0] == pytest.approx(-(0.425 + 0.3922))


@pytest.mark.parametrize("q", CONFIGS)
@pytest.mark.parametrize("tool", [NO_LOAD, ROBOTIQ_2F85])
def test_gravity_torques_match_dh_jacobians(q: np.ndarray, tool: InertialParams) -> None:
    model = UR5eModel(tool=tool)
    assert np.allclose(model.gravity_torques_nm(q), _gravity_from_dh(q, tool), atol=1e-9)


def test_with_load_adds_the_payload_and_leaves_the_original() -> None:
    base = UR5eModel()
    load = InertialParams(1.0, (0.0, 0.02, 0.1), (1e-3, 1e-3, 1e-3, 0.0, 0.0, 0.0))
    loaded = base.with_load(load)
    q = CONFIGS[2]
    expected = _gravity_from_dh(q, ROBOTIQ_2F85.combined(load))
    assert np.allclose(loaded.gravity_torques_nm(q), expected, atol=1e-9)
    assert np.allclose(base.gravity_torques_nm(q), _gravity_from_dh(q, ROBOTIQ_2F85), atol=1e-9)


def test_inertial_params_round_trip_through_pinocchio_vector() -> None:
    body = InertialParams(0.7, (0.01, -0.02, 0.09), (2e-3, 3e-3, 1.5e-3, 1e-4, -2e-4, 5e-5))
    v = body.to_vector()
    assert v[0] == pytest.approx(0.7)
    assert np.allclose(v[1:4], 0.7 * np.array(body.com_m))
    back = InertialParams.from_vector(v)
    assert back.mass_kg == pytest.approx(body.mass_kg)
    assert np.allclose(back.com_m, body.com_m, atol=1e-12)
    assert np.allclose(back.inertia_kgm2, body.inertia_kgm2, atol=1e-12)
    assert np.allclose(v, pin.Inertia.FromDynamicParameters(v).toDynamicParameters())


def test_a_solid_cube_has_pinocchios_box_inertia() -> None:
    cube = InertialParams.solid_cube(1.5, (0.01, 0.0, 0.06), 0.08)
    box = pin.Inertia.FromBox(1.5, 0.08, 0.08, 0.08)
    np.testing.assert_allclose(cube.to_pin().inertia, box.inertia, rtol=1e-12)
    assert cube.com_m == (0.01, 0.0, 0.06)


def test_combined_mass_and_centre_of_mass() -> None:
    a = InertialParams(1.0, (0.0, 0.0, 0.1))
    b = InertialParams(3.0, (0.0, 0.0, 0.2))
    c = a.combined(b)
    assert c.mass_kg == pytest.approx(4.0)
    assert c.com_m[2] == pytest.approx((0.1 + 0.6) / 4.0)
    # Two point masses 0.1 m apart gain the parallel-axis inertia m1 m2 / M * d^2.
    assert c.inertia_kgm2[0] == pytest.approx(3.0 / 4.0 * 0.01)
    assert a.combined(NO_LOAD) == a


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"mass_kg": -0.1}, "mass_kg"),
        ({"mass_kg": float("nan")}, "mass_kg"),
        ({"mass_kg": 1.0, "com_m": (0.0, float("inf"), 0.0)}, "com_m"),
        ({"mass_kg": 1.0, "inertia_kgm2": (-1e-3, 1e-3, 1e-3, 0.0, 0.0, 0.0)}, "inertia_kgm2"),
        ({"mass_kg": 1.0, "inertia_kgm2": (1e-3, 1e-3, 5e-3, 0.0, 0.0, 0.0)}, "inertia_kgm2"),
    ],
)
def test_invalid_inertial_params_raise_parameter_error(kwargs: dict, field: str) -> None:
    with pytest.raises(ParameterError) as info:
        InertialParams(**kwargs)
    assert info.value.field == field


def test_bad_vector_and_tcp_offset_raise() -> None:
    with pytest.raises(ParameterError):
        InertialParams.from_vector(np.zeros(9))
    with pytest.raises(ParameterError):
        UR5eModel(tcp_offset_m=-0.1)


def test_limits_are_read_only() -> None:
    model = UR5eModel()
    assert np.all(model.q_max_rad == 2 * math.pi)
    with pytest.raises(ValueError):
        model.dq_max_rad_s[0] = 10.0
