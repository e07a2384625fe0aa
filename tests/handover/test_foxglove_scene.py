"""The episode log's Foxglove 3D topics: standard schema names, messages that decode to
Foxglove's fields, link transforms that are the arm's forward kinematics at the logged q."""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from mcap.reader import make_reader

from handover.record.reader import read_episode
from handover.view.arm_shapes import OBJECT_POINT_M
from robot.model import dh_link_transforms

#: Foxglove's field names (foxglove/schemas, schemas/jsonschema) of the messages written.
FRAME_TRANSFORM_FIELDS = {
    "timestamp",
    "parent_frame_id",
    "child_frame_id",
    "translation",
    "rotation",
}
SCENE_ENTITY_FIELDS = {
    "timestamp",
    "frame_id",
    "id",
    "lifetime",
    "frame_locked",
    "metadata",
    "arrows",
    "cubes",
    "spheres",
    "cylinders",
    "lines",
    "triangles",
    "texts",
    "models",
}
PRIMITIVE_FIELDS = {
    "arrows": {"pose", "shaft_length", "shaft_diameter", "head_length", "head_diameter", "color"},
    "cubes": {"pose", "size", "color"},
    "spheres": {"pose", "size", "color"},
    "cylinders": {"pose", "size", "bottom_scale", "top_scale", "color"},
}
LINKS = [f"link{i}" for i in range(1, 7)]


@pytest.fixture(scope="module")
def foxglove(short_handover_log: Path) -> dict[str, Any]:
    """The log's channels, schemas and decoded messages by topic, with their log times."""
    messages: dict[str, list[tuple[int, dict[str, Any]]]] = defaultdict(list)
    schemas: dict[str, tuple[str, str, dict[str, Any]]] = {}
    with short_handover_log.open("rb") as fh:
        reader = make_reader(fh)
        for schema, channel, message in reader.iter_messages():
            assert schema is not None
            schemas[channel.topic] = (
                schema.name,
                channel.message_encoding,
                json.loads(schema.data),
            )
            messages[channel.topic].append((message.log_time, json.loads(message.data)))
    return {"messages": messages, "schemas": schemas, "log": read_episode(short_handover_log)}


def _declared(value: Any, schema: dict[str, Any], where: str) -> None:
    """Every field of ``value`` is declared by ``schema``, recursively."""
    if isinstance(value, dict) and "properties" in schema:
        for key, item in value.items():
            assert key in schema["properties"], f"{where}.{key} not in the schema"
            _declared(item, schema["properties"][key], f"{where}.{key}")
    elif isinstance(value, list) and "items" in schema:
        for item in value:
            _declared(item, schema["items"], f"{where}[]")


def test_the_3d_topics_carry_foxglove_schema_names(foxglove: dict[str, Any]) -> None:
    schemas = foxglove["schemas"]
    assert schemas["/tf"][:2] == ("foxglove.FrameTransforms", "json")
    assert schemas["/scene/arm"][:2] == ("foxglove.SceneUpdate", "json")
    assert schemas["/scene/handover"][:2] == ("foxglove.SceneUpdate", "json")
    for topic in ("/tf", "/scene/arm", "/scene/handover"):
        assert schemas[topic][2]["title"] == schemas[topic][0]
        for _, message in foxglove["messages"][topic]:
            _declared(message, schemas[topic][2], topic)


def test_link_transforms_are_the_forward_kinematics_at_the_logged_q(
    foxglove: dict[str, Any],
) -> None:
    log = foxglove["log"]
    tf = foxglove["messages"]["/tf"]
    cycles = len(log.t_s)
    assert len(tf) == pytest.approx(cycles / 10, abs=1)  # 50 Hz at 500 Hz
    q_at = {round(t * 1e9): q for t, q in zip(log.t_s, log.q_rad, strict=True)}
    for log_time, message in tf[:: max(len(tf) // 25, 1)]:
        transforms = message["transforms"]
        assert [t["child_frame_id"] for t in transforms] == LINKS
        expected = dh_link_transforms(q_at[log_time])  # the plain DH product, not Pinocchio
        for transform, pose in zip(transforms, expected, strict=True):
            assert set(transform) == FRAME_TRANSFORM_FIELDS
            assert transform["parent_frame_id"] == "base"
            stamp = transform["timestamp"]
            assert stamp["sec"] * 1_000_000_000 + stamp["nsec"] == log_time
            t = transform["translation"]
            np.testing.assert_allclose([t["x"], t["y"], t["z"]], pose[:3, 3], atol=2e-6)
            r = transform["rotation"]
            quaternion = pin.Quaternion(r["w"], r["x"], r["y"], r["z"])
            np.testing.assert_allclose(quaternion.normalized().matrix(), pose[:3, :3], atol=1e-5)


def _entities(message: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {e["id"]: e for e in message["entities"]}


def test_scene_entities_have_foxglove_fields_and_follow_the_episode(
    foxglove: dict[str, Any],
) -> None:
    log = foxglove["log"]
    arm = foxglove["messages"]["/scene/arm"]
    scene = foxglove["messages"]["/scene/handover"]
    # Once a second, and when the fingers moved (the gripper closing on the object, opening).
    assert log.duration_s <= len(arm) <= log.duration_s + 1 + len(log.gripper_t_s)
    assert len(scene) == len(foxglove["messages"]["/tf"])
    links = _entities(arm[0][1])
    assert {e["frame_id"] for e in links.values()} == {"base", *LINKS}
    assert all(e["frame_locked"] for e in links.values())
    assert sum(len(e["cylinders"]) for e in links.values()) == 11  # 6 links, 5 joints
    assert len(links["gripper/link6"]["cubes"]) == 2  # the fingers
    gaps = {
        round(e["cubes"][0]["pose"]["position"]["y"], 4)
        for _, m in arm
        for e in m["entities"]
        if e["id"] == "gripper/link6"
    }
    assert len(gaps) > 2  # they open and close
    for _, message in [arm[0], *scene]:
        assert message["deletions"] == []
        for entity in message["entities"]:
            assert set(entity) == SCENE_ENTITY_FIELDS
            for kind, fields in PRIMITIVE_FIELDS.items():
                for primitive in entity[kind]:
                    assert set(primitive) == fields
                    assert set(primitive["color"]) == {"r", "g", "b", "a"}
                    assert set(primitive["pose"]) == {"position", "orientation"}
    q_at = {round(t * 1e9): q for t, q in zip(log.t_s, log.q_rad, strict=True)}
    truth_t = [t for t, _ in log.truth]
    hand_seen = arrow_seen = False
    for log_time, message in scene:
        entities = _entities(message)
        i = int(np.searchsorted(truth_t, log_time / 1e9, side="right")) - 1
        truth = log.truth[i][1] if i >= 0 else {}
        cube = entities["object"]["cubes"][0]["pose"]["position"]
        if truth.get("object_attached"):  # in the gripper: at the fingertips
            flange = dh_link_transforms(q_at[log_time])[-1]
            point = flange[:3, :3] @ np.array(OBJECT_POINT_M) + flange[:3, 3]
            np.testing.assert_allclose([cube["x"], cube["y"], cube["z"]], point, atol=2e-6)
        hands = entities["hand"]["spheres"]
        assert bool(hands) == bool(truth.get("actions") or truth.get("holding"))
        hand_seen |= bool(hands)
        arrow_seen |= bool(entities["contact_force"]["arrows"])
    assert hand_seen and arrow_seen
