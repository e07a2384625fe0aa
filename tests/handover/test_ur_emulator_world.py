"""The emulated controller without a network: its world, its RTDE fields, its determinism."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from handover.cli import main
from handover.emulator import rtde_protocol as rtde
from handover.emulator.controller import EmulatedController, Injection
from handover.emulator.truth_log import TruthLog
from handover.world.scenario import load_scenario


def _servo(controller: EmulatedController, q: np.ndarray) -> None:
    """What a client's servoJ data package leaves in the registers (command id 11)."""
    controller.write_inputs(
        {
            "input_int_register_0": 11,
            **{f"input_double_register_{i}": float(v) for i, v in enumerate(q)},
            "input_double_register_8": 0.002,
            "input_double_register_9": 0.03,
            "input_double_register_10": 300.0,
        }
    )


def _episode(seed_offset: int = 0) -> tuple[list[float], dict[str, float]]:
    """A scripted client: control script, close the gripper, carry the object towards the
    handover pose; the raw wrench of every tick and the phases the person saw."""
    scenario = load_scenario("cooperative")
    controller = EmulatedController(scenario, TruthLog(None))
    controller.start_program("def rtde_control():\n  rtde_cmd()\nend\n", 30003)
    world = controller.world
    q = world.q_home_rad.copy()
    raw: list[float] = []
    for tick in range(900):
        if tick == 50:
            world.command_gripper(True)
        if tick > 400:  # the object is held: move joint 0 along, slowly, then stop
            q = q + np.r_[0.0005 if tick < 700 else 0.0, 0, 0, 0, 0, 0]
        _servo(controller, q)
        controller.tick()
        raw.extend(np.asarray(world.state().wrench_sensor).tolist())
    return raw, dict(world.phase_start_s)


def test_the_same_commands_on_the_same_ticks_give_the_same_world_bit_for_bit() -> None:
    first, phases = _episode()
    again, _ = _episode()
    assert first == again
    assert phases["transport"] == pytest.approx(0.802)  # the first tick the held object moved
    assert "present" not in phases  # it stopped short of the handover pose


def test_every_rtde_output_field_has_a_value_of_its_type() -> None:
    controller = EmulatedController(load_scenario("heavy"), TruthLog(None))
    controller.tick()
    for name, type_name in rtde.OUTPUT_TYPES.items():
        getter = controller.getter(name)
        assert getter is not None, name
        recipe = rtde.Recipe(1, (name,), (type_name,))
        packet = recipe.pack([getter()])
        assert recipe.unpack(packet[4:])[name] is not None  # it packs and reads back
    assert controller.getter("warp_drive") is None
    assert controller.getter("output_bit_register_12") is None  # bits 0-63 come as blocks


def test_a_data_package_of_the_wrong_size_is_a_protocol_error() -> None:
    recipe = rtde.Recipe(
        2, ("input_int_register_0", "input_double_register_0"), ("INT32", "DOUBLE")
    )
    assert recipe.unpack(struct.pack(">id", 11, 0.5)) == {
        "input_int_register_0": 11,
        "input_double_register_0": 0.5,
    }
    with pytest.raises(rtde.ProtocolError, match="5 bytes of values, the recipe.s types take 12"):
        recipe.unpack(b"\x00" * 5)
    with pytest.raises(rtde.ProtocolError, match="resynchronised"):
        list(rtde.PacketReader().feed(b"\x00\x02V"))


def test_injections_parse_and_a_bad_one_is_a_usage_error(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert Injection.parse("protective_stop@grasp+0.5") == Injection(
        "protective_stop", "grasp", 0.5
    )
    assert Injection.parse("network_loss@present") == Injection("network_loss", "present", 0.0)
    assert main(["ur-emulator", "--inject", "explode@noon"]) == 2
    assert "expected KIND@ANCHOR+SECONDS" in capsys.readouterr().err
