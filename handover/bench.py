"""What a control cycle costs, by stage and by library call: the figures of ``handover bench``.

:class:`StageProbe` is the loop's optional :class:`~handover.loop.CycleProbe`: it reads the
thread's CPU clock (``time.thread_time_ns``, about 1 us a call here, so only when
benchmarking) at the end of each stage of every control cycle (read, compensate, detect,
decide, plan, command, record: the log written and the summary's facts included; the
simulated world's own step is not the controller's and is left out) and notes which library
calls the cycle made: Pinocchio's RNEA and frame kinematics (compensation), a Ruckig update,
a network forward (a classifier hop), chart sends.

:func:`bare_library_us` times those library calls alone, in the same process, with inputs
like the episode's; :func:`bench_figures` pools every cycle of every run into the JSON keys
of ``handover bench --json`` (docs/realtime.md explains each).
"""

from __future__ import annotations

import math
import os
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from behaviors.controller import ControllerOutputs
from handover.record.cycle import CycleRecord

#: The stages of a cycle as ``handover bench`` reports them (``stages_cpu_us``).
STAGES = ("read", "compensate", "detect", "decide", "plan", "command", "record")
_INDEX = {name: i for i, name in enumerate(STAGES)}
#: The library calls whose bare cost the ratio compares against (``bare_cpu_us``).
LIBRARY_CALLS = ("rnea_frames", "ruckig_update", "network_forward", "chart_send")


@dataclass
class _Cycle:
    stages_ns: list[int]
    state_entered: str | None
    calls: tuple[int, int, int, int]  # rnea_frames, ruckig_update, network_forward, chart_send


@dataclass
class StageProbe:
    """Per-stage CPU time of every control cycle of one episode (see the module doc)."""

    clock: Callable[[], int] = time.thread_time_ns
    cycles: list[_Cycle] = field(default_factory=list)
    _stages: list[int] = field(default_factory=lambda: [0] * len(STAGES))
    _last: int = 0
    _pending: tuple[str | None, tuple[int, int, int, int]] | None = None

    def begin(self) -> None:
        self._flush()
        self._stages = [0] * len(STAGES)
        self._last = self.clock()

    def mark(self, stage: str) -> None:
        now = self.clock()
        i = _INDEX.get(stage)
        if i is not None:  # other marks (the simulated world) are not the cycle's
            self._stages[i] += now - self._last
        self._last = now

    def end(
        self, record: CycleRecord, outputs: ControllerOutputs | None, moved: bool, planned: bool
    ) -> None:
        compensated = math.isfinite(float(record.wrench_contact_sensor[0]))
        sends = len(outputs.events_sent) if outputs is not None else 0
        calls = (int(compensated), int(moved), int(record.probabilities is not None), sends)
        state = str(record.chart_state) if record.chart_state is not None else None
        self._pending = (state, calls)

    def finish(self) -> None:
        """Close the last cycle (after the episode)."""
        self._flush()

    def _flush(self) -> None:
        if self._pending is not None:
            state, calls = self._pending
            self.cycles.append(_Cycle(self._stages, state, calls))
            self._pending = None


def _mean_us(samples_ns: Sequence[int]) -> float:
    return statistics.fmean(samples_ns) / 1000.0 if samples_ns else math.nan


def _time_ns(fn: Callable[[], object], repeat: int) -> list[int]:
    clock = time.thread_time_ns
    out = []
    for _ in range(repeat):
        c0 = clock()
        fn()
        out.append(clock() - c0)
    return out


def bare_library_us(repeat: int = 200) -> dict[str, list[int]]:
    """Each library call of a cycle timed alone [ns per call, one sample per call]: RNEA with
    the frame regressor and kinematics as the compensation calls them, a Ruckig update mid
    motion, the detector network's forward on one window, and a chart send (each of a whole
    handover's transitions, on fresh charts)."""
    import pinocchio as pin
    import ruckig

    from behaviors.chart import HandoverChart
    from behaviors.config import ControllerConfig
    from perception.models.detector_model import load_default_detector_model
    from robot.model import ROBOTIQ_2F85, UR5eModel

    model = UR5eModel(tool=ROBOTIQ_2F85)
    data = model.model.createData()
    fid = model.sensor_frame_id
    q = np.array([3.3, -1.6, 2.3, -2.2, -1.57, -1.4])
    dq = np.full(6, 0.1)
    ddq = np.full(6, 0.05)
    theta = ROBOTIQ_2F85.to_vector()

    def rnea_frames() -> None:
        pin.rnea(model.model, data, q, dq, ddq)
        pin.frameBodyRegressor(model.model, data, fid).dot(theta)
        pin.forwardKinematics(model.model, data, q)
        pin.updateFramePlacement(model.model, data, fid)

    otg = ruckig.Ruckig(6, 0.002)
    inp, out = ruckig.InputParameter(6), ruckig.OutputParameter(6)
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [0.5] * 6, [1.0] * 6, [5.0] * 6
    inp.current_position = q.tolist()
    inp.target_position = (q + 0.5).tolist()

    def ruckig_update() -> None:
        if otg.update(inp, out) == ruckig.Result.Finished:
            inp.current_position = q.tolist()
            inp.current_velocity = [0.0] * 6
            inp.current_acceleration = [0.0] * 6
            return
        out.pass_to_input(inp)

    net = load_default_detector_model()
    window = np.random.default_rng(0).normal(0.0, 0.2, (net.window_samples, net.input_channels))
    window32 = window.astype(np.float32)

    def network_forward() -> None:
        net.predict_window(window32)

    config = ControllerConfig()
    sequence = ("start", "object_held", "arrived", "grab", "release", "gripper_opened")
    sends: list[int] = []
    clock = time.thread_time_ns
    for _ in range(max(1, repeat // len(sequence))):
        chart = HandoverChart(config, (0.35, 0.2, 0.25), (0.45, -0.35, 0.35))
        for event in sequence:
            c0 = clock()
            chart.send_at(event, 1.0)
            sends.append(clock() - c0)
    return {
        "rnea_frames": _time_ns(rnea_frames, repeat),
        "ruckig_update": _time_ns(ruckig_update, repeat),
        "network_forward": _time_ns(network_forward, repeat),
        "chart_send": sends,
    }


def _stats(values_us: np.ndarray, keys: Sequence[str]) -> dict[str, float]:
    out: dict[str, float] = {}
    for key in keys:
        if key == "mean":
            out[key] = float(values_us.mean())
        elif key == "max":
            out[key] = float(values_us.max())
        else:
            q = {"p50": 50.0, "p99": 99.0, "p999": 99.9}[key]
            out[key] = float(np.percentile(values_us, q))
    return {k: round(v, 1) for k, v in out.items()}


def bench_figures(
    probes: Sequence[StageProbe],
    summaries: Sequence[dict[str, Any]],
    bare_ns: dict[str, list[int]],
    realtime: bool,
) -> dict[str, Any]:
    """The ``handover bench --json`` object from every run's probe and summary."""
    cycles = [c for p in probes for c in p.cycles]
    stages = np.array([c.stages_ns for c in cycles], dtype=float) / 1000.0  # (n, 7) [us]
    total = stages.sum(axis=1)
    entries: dict[str, float] = {}
    for c, t in zip(cycles, total, strict=True):
        if c.state_entered is not None:
            entries[c.state_entered] = max(entries.get(c.state_entered, 0.0), float(t))
    calls = np.array([c.calls for c in cycles], dtype=float).mean(axis=0)  # per cycle
    bare = {name: _mean_us(bare_ns[name]) for name in LIBRARY_CALLS}
    library_us = sum(bare[name] * float(n) for name, n in zip(LIBRARY_CALLS, calls, strict=True))
    figures: dict[str, Any] = {
        "runs": len(summaries),
        "cycles": len(cycles),
        "passed": sum(bool(s.get("passed")) for s in summaries),
        "cycle_cpu_us": _stats(total, ("p50", "p99", "p999", "max")),
        "transitions_cpu_us": {k: round(v, 1) for k, v in sorted(entries.items())},
        "stages_cpu_us": {
            name: _stats(stages[:, i], ("mean", "p99", "max")) for i, name in enumerate(STAGES)
        },
        "bare_cpu_us": {k: round(v, 2) for k, v in bare.items()},
        "calls_per_cycle": {
            k: round(float(n), 4) for k, n in zip(LIBRARY_CALLS, calls, strict=True)
        },
        "ratio": round(float(total.mean()) / library_us, 2) if library_us > 0 else None,
        "rtf": round(statistics.median(s["rtf"] for s in summaries), 2),
        "rtf_cpu": round(statistics.median(s["rtf_cpu"] for s in summaries), 2),
        "cnn_infer_us": round(float(np.percentile(bare_ns["network_forward"], 50)) / 1000.0, 1),
        "load_average": [round(v, 2) for v in os.getloadavg()],
    }
    if realtime:
        figures["overruns"] = sum(int(s.get("clock", {}).get("overruns", 0)) for s in summaries)
    return figures
