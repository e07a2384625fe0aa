"""A test kit for the handover behaviour: unit tests of the chart and the controller.

For an integrator who changes a threshold, a timeout or the chart and wants a fast test that
the handover still does what it should (README, "Testing behaviour changes"). Everything here
is deterministic and runs without the simulator, in milliseconds:

- the chart alone, by events: :func:`chart_in` (a fresh chart in any operating state along
  :data:`EVENT_PATHS`), :func:`send` (one event; the motion commands and load change it left),
  :func:`gate_verdict` (the verdict a ``release`` carries);
- every transition as data: :func:`chart_transitions`, :func:`table_transitions` (a golden
  transition table read back), :func:`drive_transition` (through one, its guard arranged);
- the controller cycle by cycle: :class:`ControllerRig` (a scripted arm, gripper and held
  mass; gesture events; any reading overridden for a cycle; :meth:`ControllerRig.reach` any
  state by name), and what it did: states visited, commands issued, the gate's verdicts;
  :meth:`ControllerRig.assert_path` checks the states as a scenario's ``expect_states`` and
  ``forbid_states`` do (:func:`path_difference`);
- the configuration from a :class:`~behaviors.config.ControllerConfig` or a controller.toml
  path (:func:`controller_config`).

Running scenario files (the simulator, ``handover demo``) belongs to ``handover``:
:mod:`handover.scenario_tests`.
"""

from behaviors.state_path import path_difference
from behaviors.testing.chart_paths import (
    EVENT_PATHS,
    HANDOVER_M,
    HOME_M,
    chart_in,
    gate_verdict,
    new_chart,
    send,
)
from behaviors.testing.config_source import ConfigSource, controller_config, load_controller_toml
from behaviors.testing.rig import DT_S, PAYLOAD_KG, ROUTES, ControllerRig
from behaviors.testing.transitions import (
    EVENT_ARGS,
    GUARD_SETUPS,
    GuardSetup,
    Transition,
    chart_transitions,
    drive_transition,
    table_transitions,
)

__all__ = [
    "DT_S",
    "EVENT_ARGS",
    "EVENT_PATHS",
    "GUARD_SETUPS",
    "HANDOVER_M",
    "HOME_M",
    "PAYLOAD_KG",
    "ROUTES",
    "ConfigSource",
    "ControllerRig",
    "GuardSetup",
    "Transition",
    "chart_in",
    "chart_transitions",
    "controller_config",
    "drive_transition",
    "gate_verdict",
    "load_controller_toml",
    "new_chart",
    "path_difference",
    "send",
    "table_transitions",
]
