"""Every cycle bounded: no planning on the cycle whose output needs it, one step of planning
and one chart event per cycle at most, the same episode with planning ahead; and
``handover bench --json``.

A test clock (:class:`CycleCounter`, the loop's probe) counts each cycle's CPU time, chart
events and planning steps over two simulated episodes that between them enter every operating
state but ``regrasp`` (a failed take, which the simulated takers do not do: the chart tests
cover it). The CPU budget is generous, far above the 1 ms goal (``handover bench`` measures
that): it catches a whole solve or a burst of chart events landing in one cycle, not noise.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from behaviors.controller import ControllerOutputs
from behaviors.states import OPERATING, ChartState
from handover import episode
from handover.cli import main
from handover.episode import EpisodeOptions, load_controller_config, run_episode
from handover.loop import HandoverLoop
from handover.record.cycle import CycleRecord
from handover.world.scenario import load_scenario
from robot.ik import solve_ik

#: [us] of CPU per cycle: generous (the goal is 1 ms; a shared machine stalls for tens).
GENEROUS_BUDGET_US = 200_000.0

_TOUR = """
name = "tour"
seed = 5
time_limit_s = 40.0
expect = "released"
[payload]
mass_kg = 0.6
com_m = [0.0, 0.0, 0.05]
[handover]
position_m = [0.45, -0.35, 0.35]
[[taker.actions]]
phase = "transport"
at_s = 0.8
gesture = "bump"
force_n = 15.0
direction = [0.0, 1.0, 0.0]
duration_s = 0.3
[[taker.actions]]
at_s = 1.0
gesture = "tap"
force_n = 10.0
direction = [-0.8, 0.6, 0.0]
duration_s = 0.04
[[taker.actions]]
at_s = 3.0
gesture = "grab"
force_n = 8.0
[[taker.actions]]
at_s = 4.0
gesture = "let_go"
[[taker.actions]]
at_s = 4.1
gesture = "touch"
force_n = 6.0
direction = [-1.0, 0.0, 0.0]
duration_s = 1.0
[[taker.actions]]
at_s = 6.5
gesture = "grab"
force_n = 8.0
[[taker.actions]]
at_s = 7.0
gesture = "take_load"
share = 0.9
rise_s = 0.4
"""

#: Kept after a short present timeout (1 s), bumped on the way home.
_TOUR_KEPT = """
name = "tour_kept"
seed = 5
time_limit_s = 20.0
expect = "kept"
[payload]
mass_kg = 0.6
com_m = [0.0, 0.0, 0.05]
[handover]
position_m = [0.45, -0.35, 0.35]
[[taker.actions]]
phase = "transport"
at_s = 4.8
gesture = "bump"
force_n = 15.0
direction = [0.0, 1.0, 0.0]
duration_s = 0.3
"""


class CycleCounter:
    """The test clock: each cycle's CPU time [us], chart events and planning steps."""

    def __init__(self) -> None:
        self.cpu_us: list[float] = []
        self.sends: list[int] = []
        self.planned: list[bool] = []
        self.records: list[CycleRecord] = []
        self.outputs: list[ControllerOutputs] = []
        self._c0 = 0

    def begin(self) -> None:
        self._c0 = time.thread_time_ns()

    def mark(self, stage: str) -> None:
        if stage == "record" and len(self.cpu_us) < len(self.records):
            self.cpu_us.append((time.thread_time_ns() - self._c0) / 1000.0)

    def end(
        self, record: CycleRecord, outputs: ControllerOutputs | None, moved: bool, planned: bool
    ) -> None:
        assert outputs is not None
        self.records.append(record)
        self.outputs.append(outputs)
        self.sends.append(len(outputs.events_sent))
        self.planned.append(planned)


def _run(
    tmp_path: Path, text: str, monkeypatch: pytest.MonkeyPatch, present_s: float | None = None
) -> tuple[dict[str, Any], CycleCounter, HandoverLoop]:
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    config = load_controller_config(None)
    if present_s is not None:
        config = dataclasses.replace(
            config, timeouts=dataclasses.replace(config.timeouts, present_s=present_s)
        )
    loops: list[HandoverLoop] = []
    build = episode.build_loop

    def keep(*args: Any, **kwargs: Any) -> HandoverLoop:
        loops.append(build(*args, **kwargs))
        return loops[-1]

    monkeypatch.setattr(episode, "build_loop", keep)
    counter = CycleCounter()
    options = EpisodeOptions(controller=config, write=False, progress=False, probe=counter)
    summary = run_episode(load_scenario(path), options)
    return summary, counter, loops[0]


@pytest.fixture(scope="module")
def tours(
    tmp_path_factory: pytest.TempPathFactory,
) -> list[tuple[dict[str, Any], CycleCounter, HandoverLoop]]:
    monkeypatch = pytest.MonkeyPatch()
    try:
        tmp = tmp_path_factory.mktemp("tours")
        return [
            _run(tmp, _TOUR, monkeypatch),
            _run(tmp, _TOUR_KEPT, monkeypatch, present_s=1.0),
        ]
    finally:
        monkeypatch.undo()


def test_the_tours_enter_every_operating_state_but_regrasp(tours: list) -> None:
    entered = {str(s["state"]) for summary, _, _ in tours for s in summary["states"]}
    assert entered >= {str(s) for s in OPERATING - {ChartState.REGRASP, ChartState.IDLE}}
    assert [summary["outcome"] for summary, _, _ in tours] == ["released", "kept"]


def test_no_cycle_exceeds_the_budget_nor_sends_or_plans_more_than_once(tours: list) -> None:
    for _, counter, _ in tours:
        assert len(counter.cpu_us) == len(counter.records)
        assert max(counter.cpu_us) < GENEROUS_BUDGET_US
        assert max(counter.sends) <= 1  # faults and stops aside, none here
        # A planning step never shares a cycle with a chart event or a classifier hop.
        for sends, planned, record in zip(
            counter.sends, counter.planned, counter.records, strict=True
        ):
            if planned:
                assert sends == 0 and record.probabilities is None


def test_no_move_takes_a_goal_solved_on_its_own_cycle(tours: list) -> None:
    for _, _, loop in tours:
        taken = [entry for entry in loop.planner.log if entry.taken_cycle >= 0]
        assert len(taken) >= 2  # the transport and the retreat at least
        assert all(entry.finished_cycle < entry.taken_cycle for entry in taken)


def test_transport_and_retreat_start_on_the_cycle_they_are_asked_for(tours: list) -> None:
    """Solved ahead while the arm rested: the motion starts on the chart's cycle, the cue's
    motion (a goal nobody knew) a few cycles later, after its solve, with the arm holding."""
    for _, counter, _ in tours:
        for k, out in enumerate(counter.outputs):
            moves = [m for m in out.motions if type(m).__name__ == "MoveTo"]
            if not moves:
                continue
            q_before, q_now = counter.records[k - 1].q_cmd_rad, counter.records[k].q_cmd_rad
            if moves[0].reason.startswith("come closer"):
                assert np.array_equal(q_now, q_before)  # holds while its goal is solved
                later = next(
                    j
                    for j in range(k + 1, len(counter.records))
                    if not np.array_equal(counter.records[j].q_cmd_rad, q_now)
                )
                assert 1 < later - k < 20
            else:
                assert not np.array_equal(q_now, q_before), moves[0].reason


def test_a_goal_solved_ahead_is_the_solve_its_own_cycle_would_have_made(tours: list) -> None:
    _, _, loop = tours[0]
    rotation = loop.planner._rotation
    checked = 0
    for entry in loop.planner.log:
        if entry.taken_cycle < 0 or entry.key not in loop.planner._solved:
            continue
        seed = np.frombuffer(entry.key.seed, dtype=float)
        target = pin.SE3(rotation, np.asarray(entry.key.position_base_m))
        ahead = loop.planner.take(entry.key, entry.taken_cycle)
        assert np.array_equal(ahead, solve_ik(loop.model, target, seed))
        checked += 1
    assert checked >= 2


def test_the_same_seed_gives_the_same_episode_with_planning_ahead(
    tours: list, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    summary, counter, _ = _run(tmp_path, _TOUR, monkeypatch)
    first_summary, first, _ = tours[0]
    assert summary["states"] == first_summary["states"]
    assert summary["events"] == first_summary["events"]
    assert len(counter.records) == len(first.records)
    for a, b in zip(counter.records, first.records, strict=True):
        assert np.array_equal(a.q_cmd_rad, b.q_cmd_rad)
        assert np.array_equal(a.wrench_raw_sensor, b.wrench_raw_sensor)


def test_bench_json_returns_every_key(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "--scenario", "sensor_fault", "--repeat", "1", "--json"]) == 0
    figures = json.loads(capsys.readouterr().out)
    for key in (
        "cycle_cpu_us",
        "transitions_cpu_us",
        "stages_cpu_us",
        "bare_cpu_us",
        "ratio",
        "rtf",
        "cnn_infer_us",
    ):
        assert key in figures, key
    assert set(figures["cycle_cpu_us"]) == {"p50", "p99", "p999", "max"}
    assert set(figures["stages_cpu_us"]) == {
        "read",
        "compensate",
        "detect",
        "decide",
        "plan",
        "command",
        "record",
    }
    for stage in figures["stages_cpu_us"].values():
        assert set(stage) == {"mean", "p99", "max"} and stage["max"] >= stage["mean"] >= 0.0
    assert set(figures["bare_cpu_us"]) == {
        "rnea_frames",
        "ruckig_update",
        "network_forward",
        "chart_send",
    }
    assert all(v > 0.0 for v in figures["bare_cpu_us"].values())
    assert {"acquire", "transport", "present", "engaged", "fault"} <= set(
        figures["transitions_cpu_us"]
    )
    assert figures["ratio"] > 1.0 and figures["rtf"] > 0.0
    assert "overruns" not in figures  # only with --realtime
    c = figures["cycle_cpu_us"]
    assert c["p50"] <= c["p99"] <= c["p999"] <= c["max"]
