"""ChartState names the chart's states, and the packages name them only through it.

The enum must list exactly the chart's leaf states (a renamed state fails here, not in a
summary), its groups must mean what the chart does with them, and no module of handover/ or
behaviors/ (besides the enum and the chart definition) may compare or name a chart state by
a string literal: that is what made renaming a state a matter of grepping.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from behaviors import states
from behaviors.chart import HandoverChart
from behaviors.controller import _accepting_states
from behaviors.states import ChartState

ROOT = Path(__file__).resolve().parents[2]
#: Where a state id may stand as a literal: the enum itself, and the chart whose ids it lists.
EXEMPT = {ROOT / "behaviors" / "states.py", ROOT / "behaviors" / "chart.py"}
STATE_IDS = frozenset(s.value for s in ChartState)
#: State ids that are also scenario phases or outcomes (``"present"``, ``"fault"``...): a
#: literal of these is a chart state only where it meets a name that says "state".
SHARED_IDS = frozenset({"transport", "present", "fault"})


def _leaf_ids() -> set[str]:
    return {str(s.id) for s in HandoverChart.states_map.values() if s.is_atomic}


def test_the_enum_lists_exactly_the_charts_leaf_states() -> None:
    assert {s.value for s in ChartState} == _leaf_ids()


def test_a_member_is_its_id_as_a_string() -> None:
    assert ChartState.RELEASING == "releasing" and f"{ChartState.RELEASING}" == "releasing"
    assert {"releasing": 1}[ChartState.RELEASING] == 1


def test_the_groups_mean_what_the_chart_does() -> None:
    accepts = _accepting_states()
    finals = {str(s.id) for s in HandoverChart.states_map.values() if s.final}
    assert states.FINAL == finals
    assert states.MOVING == accepts["arrived"]
    assert states.PAUSED == accepts["contact_cleared"]
    assert states.OFFERING | states.HANDLING - {ChartState.ENGAGED} <= accepts["grab"]
    assert states.NO_DRIFT_TRACKING >= states.HANDLING | {ChartState.RELEASING}
    assert not states.FINAL & (states.MOVING | states.HANDING_OVER | states.BEFORE_LOAD_MODEL)


# -- no state id as a literal ------------------------------------------------------------------


def _names_a_state(node: ast.AST) -> bool:
    """An expression whose name says it holds a chart state (``x.state``, ``chart_state``,
    ``self._state``, ``s["state"]``)."""
    if isinstance(node, ast.Name):
        return "state" in node.id.lower()
    if isinstance(node, ast.Attribute):
        return "state" in node.attr.lower()
    if isinstance(node, ast.Subscript):
        key = node.slice
        return isinstance(key, ast.Constant) and key.value == "state"
    return False


def _literals(node: ast.AST) -> list[str]:
    """The string constants of ``node``: itself, or the elements of a tuple, list or set."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return [node.value]
    if isinstance(node, ast.Tuple | ast.List | ast.Set):
        return [v for e in node.elts for v in _literals(e)]
    return []


def state_literals(source: str) -> list[tuple[int, str]]:
    """(line, id) of every chart state id that ``source`` compares or names as a literal.

    A literal counts in a comparison (or membership test), a set, a frozenset or a dict's
    keys, assigned to a state-named target or passed as a state-named keyword argument. An
    id that is also a phase or an outcome counts only beside a state-named expression or
    among ids that are only states."""
    found: list[tuple[int, str]] = []

    def flag(node: ast.AST, values: list[str], state_context: bool) -> None:
        # A group with one id that is only a state is a group of states: all of it counts.
        state_context = state_context or any(v in STATE_IDS - SHARED_IDS for v in values)
        for v in values:
            if v in STATE_IDS and (state_context or v not in SHARED_IDS):
                found.append((getattr(node, "lineno", 0), v))

    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Compare):
            operands = [node.left, *node.comparators]
            named = any(_names_a_state(o) for o in operands)
            for o in operands:
                flag(o, _literals(o), named)
        elif isinstance(node, ast.Set):
            flag(node, _literals(node), False)
        elif isinstance(node, ast.Dict):
            flag(node, [v for k in node.keys if k is not None for v in _literals(k)], False)
        elif isinstance(node, ast.Call) and getattr(node.func, "id", None) == "frozenset":
            for arg in node.args:
                flag(node, _literals(arg), False)
        elif isinstance(node, ast.Assign | ast.AnnAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            if node.value is not None and any(_names_a_state(t) for t in targets):
                flag(node, _literals(node.value), True)
        if isinstance(node, ast.Call):
            for kw in node.keywords:
                if kw.arg is not None and "state" in kw.arg.lower():
                    flag(node, _literals(kw.value), True)
    return sorted(set(found))


@pytest.mark.parametrize(
    ("snippet", "flagged"),
    [
        ('if outputs.state == "releasing": pass', ["releasing"]),
        ('ok = record.chart_state in ("transport", "present")', ["present", "transport"]),
        ('ok = s["state"] != "fault"', ["fault"]),
        ('HANDLING = frozenset({"engaged", "grab_lapsed"})', ["engaged", "grab_lapsed"]),
        ('COLOURS = {"verify": "#fff"}', ["verify"]),
        ('self._state = "idle"', ["idle"]),
        ('Deadline(state="present", event="x", t_s=0.0)', ["present"]),
        ('ok = where == "slipping"', ["slipping"]),
        ('MOVING = frozenset({"transport", "approach"})', ["approach", "transport"]),
        # scenario phases, outcomes and chart events are not chart states
        ('ok = phase == "transport"', []),
        ('ok = summary["outcome"] == "fault"', []),
        ('ok = outcome in ("released", "kept", "fault")', []),
        ('PHASES = ("present", "transport")', []),
        ('chart.send("gripper_closed")', []),
        ('log("entering releasing")', []),
    ],
)
def test_the_literal_check_tells_states_from_phases_and_outcomes(
    snippet: str, flagged: list[str]
) -> None:
    assert [v for _, v in state_literals(snippet)] == sorted(flagged)


def test_no_module_compares_or_names_a_chart_state_by_a_literal() -> None:
    offenders = []
    for package in ("handover", "behaviors"):
        for path in sorted((ROOT / package).rglob("*.py")):
            if path in EXEMPT:
                continue
            for line, value in state_literals(path.read_text()):
                offenders.append(f"{path.relative_to(ROOT)}:{line}: {value!r}")
    assert not offenders, "use behaviors.states.ChartState:\n" + "\n".join(offenders)
