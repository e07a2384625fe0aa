"""Replay a recorded episode through the controller: what would it have done?

:func:`replay_episode` feeds the recorded readings (joints, raw wrench, gripper) back into a
fresh :class:`~handover.loop.HandoverLoop` through :class:`PlaybackBackend`, so the detector,
the chart and the release gate run again, offline, possibly with another configuration
(``--config``). Two sources:

- ``raw`` (default): the raw wrench and the joints, compensated again (the recorded zeroing
  cycles zero the sensor again);
- ``contact``: the recorded contact wrench as it is (compensation skipped), for logs whose
  raw stream is not trusted or not wanted.

A log cut short (its writer killed before finishing it) replays up to where it ends
(``log_end`` says where); a log of an episode stopped by a signal replays with the stop
requested at the recorded time, so its decisions compare with the recording's.

The recording is open-loop: it shows what the arm and the person did under the *recorded*
controller. Until the replayed controller first decides differently (say, releases earlier
under a lower threshold) the replay is exact; after that, the readings no longer answer its
commands, so its later steps are indicative. The person's ground truth of a simulated
episode (``/truth``: when they grabbed and took the load) is kept, so latencies and the
verdict at the replayed release are judged against it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from behaviors.config import ControllerConfig
from behaviors.states import ChartState
from handover.clock import SimClock
from handover.config import from_mapping
from handover.drive import ZERO_CYCLES, drive
from handover.episode import HOME_POSITION_M, build_loop, load_controller_config
from handover.episode_tracker import EpisodeTracker
from handover.errors import UserError
from handover.loop import HandoverLoop, rotation_from_rpy
from handover.record.cycle import CycleRecord
from handover.record.reader import EpisodeLog, read_episode
from robot.backend import BackendContext, RobotState
from robot.compensation import ContactWrench
from robot.model import ROBOTIQ_2F85, InertialParams, UR5eModel

Source = Literal["raw", "contact"]


class PlaybackBackend(BackendContext):
    """A :class:`~robot.backend.Backend` that plays a recorded episode back, one cycle per
    ``sync()``; commands are kept (``commands``) but move nothing."""

    def __init__(self, log: EpisodeLog) -> None:
        if len(log.t_s) < 2:
            raise UserError(f"{log.path}: too short to replay ({len(log.t_s)} cycles)")
        self.period_s = float(np.median(np.diff(log.t_s)))
        self._states: list[RobotState] = list(log.robot_states())
        self.index = 0
        self.gripper_commands: list[tuple[float, bool]] = []

    @property
    def cycles(self) -> int:
        return len(self._states)

    def read(self) -> RobotState:
        return self._states[min(self.index, len(self._states) - 1)]

    def command_joints(self, q_target_rad: np.ndarray) -> None:
        del q_target_rad  # the recording moved as it moved

    def set_gripper(self, closed: bool) -> None:
        self.gripper_commands.append((self.read().t_s, bool(closed)))

    def sync(self) -> None:
        self.index += 1

    def close(self) -> None:
        self.index = len(self._states)


class RecordedContact:
    """A :class:`~handover.loop.Compensator` that hands back the recorded contact wrench of
    each cycle (and the sensor's pose at its recorded joints) instead of compensating."""

    def __init__(
        self, log: EpisodeLog, backend: PlaybackBackend, poses: list[tuple[np.ndarray, np.ndarray]]
    ) -> None:
        self._wrench = log.wrench_contact_sensor
        self._backend = backend
        #: The recorded motion state by cycle index (cycles the detector read).
        index = {t: i for i, t in enumerate(log.t_s.tolist())}
        self._motion: dict[int, list[float]] = {
            index[t]: row
            for t, row in zip(log.motion_t_s.tolist(), log.motion.tolist(), strict=True)
            if t in index
        }
        self._poses = poses
        #: The sensor's pose (base frame) of the cycle last handed out, as the compensator's.
        self.rotation_base_sensor, self.sensor_position_base_m = poses[0]

    def update(
        self,
        q_rad: np.ndarray,
        dq_rad_s: np.ndarray,
        ddq_rad_s2: np.ndarray,
        wrench_raw_sensor: np.ndarray,
        contact_free: bool = False,
    ) -> ContactWrench:
        i = min(self._backend.index, len(self._wrench) - 1)
        w = np.nan_to_num(self._wrench[i])
        r, self.sensor_position_base_m = self._poses[i]
        self.rotation_base_sensor = r
        return ContactWrench(w, r @ w[:3], float(np.linalg.norm(w[:3])), r)

    def rezero(self) -> np.ndarray:
        return np.zeros(6)  # the recorded contact is already zeroed

    def motion_state(self) -> list[float] | None:
        """The motion state recorded with this cycle (None where none was)."""
        return self._motion.get(min(self._backend.index, len(self._wrench) - 1))

    def set_load(self, load: InertialParams) -> None:
        del load  # the recorded contact was compensated with the recorded loads


@dataclass(frozen=True)
class _EpisodeMeta:
    scenario: str
    handover_position_m: tuple[float, float, float]
    orientation_rpy: tuple[float, float, float]
    home_position_m: tuple[float, float, float]


def _meta(log: EpisodeLog) -> tuple[_EpisodeMeta, dict[str, Any] | None]:
    episode = log.metadata.get("setup")
    if not isinstance(episode, dict):
        raise UserError(f"{log.path}: no 'setup' metadata (not written by handover demo)")
    meta = _EpisodeMeta(
        scenario=str(episode.get("scenario", log.path.stem)),
        handover_position_m=_vec3(episode, "handover_position_m", log.path),
        orientation_rpy=_vec3(episode, "orientation_rpy", log.path),
        home_position_m=_vec3(episode, "home_position_m", log.path, HOME_POSITION_M),
    )
    controller = episode.get("controller")
    return meta, controller if isinstance(controller, dict) else None


def _vec3(
    data: dict[str, Any], key: str, path: Path, default: tuple[float, ...] | None = None
) -> tuple[float, float, float]:
    value = data.get(key, default)
    if not (isinstance(value, list | tuple) and len(value) == 3):
        raise UserError(f"{path}: episode metadata {key!r} is not a 3-vector: {value!r}")
    return (float(value[0]), float(value[1]), float(value[2]))


class _RecordedTruth:
    """The recorded person's ground truth (not the recorded gripper's) for each cycle's
    record: a :class:`~handover.drive.World` that does nothing else, except request the stop
    of an episode a signal stopped (``stop``: the loop and the cycle time that took it)."""

    def __init__(
        self, log: EpisodeLog, stop: tuple[HandoverLoop, float, str] | None = None
    ) -> None:
        self._stop = stop
        self._t = np.array([t for t, _ in log.truth])
        self._truth = [
            {
                "holding": bool(d.get("holding")),
                "grab_active": bool(d.get("grab_active")),
                "take_start_s": d.get("take_start_s"),
            }
            for _, d in log.truth
        ]

    def truth(self, t_s: float) -> dict[str, Any] | None:
        """The last recorded truth at or before ``t_s`` [s] (None before the first)."""
        if not self._truth:
            return None
        i = int(np.searchsorted(self._t, t_s, side="right")) - 1
        return self._truth[i] if i >= 0 else None

    def after_cycle(self, record: CycleRecord) -> None:
        """The recording moved as it moved; a recorded stop is requested for its cycle."""
        if self._stop is not None:
            loop, t_stop_s, reason = self._stop
            if record.t_s >= t_stop_s - 1.5 * loop.backend.period_s:  # the cycle before it
                loop.request_stop(reason)
                self._stop = None


def replay_episode(
    path: str | Path, config_path: Path | None = None, source: Source = "raw"
) -> dict[str, Any]:
    """Re-run detector, chart and gate over the episode at ``path``; return a summary with the
    demo's keys where they apply, plus ``recorded`` (the original's) and ``same_decisions``."""
    log = read_episode(path)
    meta, recorded_config = _meta(log)
    if config_path is not None:
        config = load_controller_config(config_path)
    elif recorded_config is not None:
        config = from_mapping(ControllerConfig, recorded_config, source=f"{path} (metadata)")
    else:
        config = load_controller_config(None)
    backend = PlaybackBackend(log)
    model = UR5eModel(tool=ROBOTIQ_2F85)
    compensator = None  # compensate the raw wrench again
    if source == "contact":
        sensor = model.sensor_frame_id
        poses = [model.frame_pose(q, sensor) for q in log.q_rad]
        compensator = RecordedContact(
            log, backend, [(np.array(p.rotation), np.array(p.translation)) for p in poses]
        )
    loop = build_loop(
        backend,
        model,
        config,
        meta.handover_position_m,
        rotation_from_rpy(meta.orientation_rpy),
        home_position_m=meta.home_position_m,
        compensator=compensator,
    )
    tracker = EpisodeTracker()
    recorded = log.summary
    t_stop = recorded.get("t_interrupted")
    stop = None
    if isinstance(t_stop, int | float):
        stop = (loop, float(t_stop), str(recorded.get("interrupted_by", "stop")))
    world = _RecordedTruth(log, stop)
    duration_s = (backend.cycles - ZERO_CYCLES) * backend.period_s
    drive(loop, SimClock(backend.period_s), duration_s, tracker, world)
    summary: dict[str, Any] = {"scenario": meta.scenario, "source": source}
    summary.update(tracker.summary(loop, duration_s, float("nan")))
    summary.pop("rtf", None)
    summary["log_end"] = log.end
    summary["recorded"] = {
        k: recorded.get(k) for k in ("outcome", "t_release_cmd", "release_latency_s")
    }
    if recorded:
        recorded_states = [s["state"] for s in recorded.get("states", [])]
        recorded_release = recorded.get("t_release_cmd")
    else:  # a log cut short has no summary: its /chart/state messages say what was decided
        recorded_states = log.state_names
        releasing = [t for t, state in log.states if state == ChartState.RELEASING]
        recorded_release = round(releasing[0], 4) if releasing else None
    summary["same_decisions"] = bool(
        recorded_states
        and [s["state"] for s in summary["states"]] == recorded_states
        and summary["t_release_cmd"] == recorded_release
    )
    return summary
