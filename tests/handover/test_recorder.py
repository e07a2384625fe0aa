"""The episode MCAP: what the recorder writes reads back, topic by topic, in order."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from handover.errors import EpisodeFileError, RecorderClosedError, UserError, WriterProcessError
from handover.record import schemas
from handover.record.background import BATCH_CYCLES
from handover.record.cycle import CycleRecord
from handover.record.reader import read_episode
from handover.record.writer import EpisodeRecorder
from perception.gestures import LABELS, Gesture, GestureEvent

PERIOD_S = 0.002
STATES = ("idle", "acquire", "transport", "present", "release")


def _episode(n: int = 300, seed: int = 3) -> list[CycleRecord]:
    """A short synthetic episode touching every topic."""
    rng = np.random.default_rng(seed)
    records = []
    for k in range(n):
        opening = float(np.clip((k - 250) / 25.0, 0.0, 1.0))
        events: tuple[GestureEvent, ...] = ()
        if k == 120:
            events = (GestureEvent(0.2, "onset", Gesture.TAP, 0.7),)
        if k == 160:  # a revision: the tap became a touch, two events in one cycle
            events = (
                GestureEvent(0.31, "offset", Gesture.TAP, 0.6, revision=True),
                GestureEvent(0.31, "onset", Gesture.TOUCH, 0.8, revision=True),
            )
        probs = rng.dirichlet(np.ones(len(LABELS)))
        records.append(
            CycleRecord(
                t_s=k * PERIOD_S,
                q_rad=rng.normal(size=6),
                dq_rad_s=rng.normal(size=6),
                q_cmd_rad=rng.normal(size=6),
                wrench_raw_sensor=rng.normal(size=6),
                wrench_contact_sensor=rng.normal(size=6),
                force_contact_base_n=rng.normal(size=3),
                held_mass_kg=0.8,
                gripper="closed" if opening == 0.0 else ("open" if opening == 1.0 else "opening"),
                gripper_opening=opening,
                gripper_cmd_closed=k < 250,
                compute_us=float(k),
                chart_state=STATES[k // 60] if k % 30 == 0 else None,  # repeats are not news
                probabilities=dict(zip(LABELS, probs.tolist(), strict=True))
                if k % 10 == 0
                else None,
                events=events,
                gate={"force_n": float(k), "verdict": k >= 240} if k >= 200 else None,
                truth={"grab": k >= 150, "load_share": np.float64(0.5 if k >= 180 else 0.0)},
                notes=["presented"] if k == 180 else [],
            )
        )
    return records


def _write(
    path: Path, records: list[CycleRecord], fast_append: bool = True, background: bool = True
) -> None:
    with EpisodeRecorder(path, fast_append=fast_append, background=background) as rec:
        rec.write_metadata({"scenario": {"name": "synthetic", "seed": 3}})
        for r in records:
            rec.write(r)
        rec.write_metadata({"summary": {"outcome": "pending"}})
        rec.write_metadata({"summary": {"outcome": "released", "t_take_start": 0.4}})


def test_every_topic_reads_back_with_its_count_and_content(tmp_path: Path) -> None:
    records = _episode()
    path = tmp_path / "episode.mcap"
    _write(path, records)
    log = read_episode(path)
    n = len(records)
    counts = log.topic_counts
    for topic in ("/wrench/raw", "/wrench/contact", "/joint_states", "/cycle"):
        assert counts[topic] == n
    assert counts["/gesture/probabilities"] == sum(r.probabilities is not None for r in records)
    assert counts["/release_gate"] == sum(r.gate is not None for r in records)
    assert counts["/truth"] == 3  # written when it changes: start, grab, load
    assert counts["/log"] == 1
    np.testing.assert_allclose(log.t_s, [r.t_s for r in records], rtol=0, atol=1e-12)
    # repr-formatted floats round-trip exactly: a replay sees the numbers the loop saw
    np.testing.assert_array_equal(log.wrench_raw_sensor, [r.wrench_raw_sensor for r in records])
    np.testing.assert_array_equal(
        log.wrench_contact_sensor, [r.wrench_contact_sensor for r in records]
    )
    np.testing.assert_array_equal(
        log.force_contact_base_n, [r.force_contact_base_n for r in records]
    )
    np.testing.assert_array_equal(log.q_rad, [r.q_rad for r in records])
    np.testing.assert_array_equal(log.dq_rad_s, [r.dq_rad_s for r in records])
    np.testing.assert_array_equal(log.q_cmd_rad, [r.q_cmd_rad for r in records])
    np.testing.assert_array_equal(log.compute_us, [r.compute_us for r in records])
    hops = [r for r in records if r.probabilities is not None]
    assert log.probabilities.shape == (len(hops), len(LABELS))
    np.testing.assert_array_equal(
        log.probabilities,
        [[h.probabilities[lab] for lab in LABELS] for h in hops],  # type: ignore[index]
    )
    assert log.state_names == list(STATES)
    assert [t for t, _ in log.states] == pytest.approx([0.0, 0.12, 0.24, 0.36, 0.48])
    assert log.truth[1] == (pytest.approx(0.3), {"grab": True, "load_share": 0.0})
    assert log.gate[-1][1] == {"force_n": 299.0, "verdict": True}
    assert log.notes == [(pytest.approx(0.36), "presented")]
    assert log.metadata["scenario"] == {"name": "synthetic", "seed": 3}
    assert log.summary == {"outcome": "released", "t_take_start": 0.4}  # the last one wins
    assert log.duration_s == pytest.approx((n - 1) * PERIOD_S)


def test_events_keep_their_order_times_and_revision_flag(tmp_path: Path) -> None:
    path = tmp_path / "episode.mcap"
    _write(path, _episode())
    log = read_episode(path)
    assert [(e.kind, e.gesture, e.revision) for e in log.events] == [
        ("onset", Gesture.TAP, False),
        ("offset", Gesture.TAP, True),
        ("onset", Gesture.TOUCH, True),
    ]
    assert [e.t_s for e in log.events] == [0.2, 0.31, 0.31]
    np.testing.assert_allclose(log.event_emit_t_s, [0.24, 0.32, 0.32])


def test_gripper_is_written_on_change_only(tmp_path: Path) -> None:
    records = _episode()
    path = tmp_path / "episode.mcap"
    _write(path, records)
    log = read_episode(path)
    # closed for 250 cycles (1 message), then the command flips and it opens over 25 cycles
    assert log.gripper_state[0] == "closed"
    assert log.gripper_state[-1] == "open"
    assert log.gripper_opening[-1] == 1.0
    assert not log.gripper_cmd_closed[-1] and log.gripper_cmd_closed[0]
    assert len(log.gripper_state) < len(records) / 5
    assert np.all(np.diff(log.gripper_opening) >= 0.0)


def test_messages_are_strict_json_with_timestamps_and_schemas(tmp_path: Path) -> None:
    records = _episode(40)
    bad = records[5]
    bad.wrench_raw_sensor[:] = np.nan  # a sensor fault
    bad.truth = {"grab": False, "load_share": float("nan")}
    path = tmp_path / "episode.mcap"
    _write(path, records)

    def no_constants(token: str) -> None:
        raise AssertionError(f"non-JSON token {token} in a message")

    with path.open("rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None
        by_name = {s.id: s for s in summary.schemas.values()}
        for schema in by_name.values():
            assert schema.encoding == "jsonschema"
            assert json.loads(schema.data)["title"] == schema.name
        for schema, channel, message in reader.iter_messages():
            assert channel.message_encoding == "json"
            body = json.loads(message.data, parse_constant=no_constants)
            # Foxglove's FrameTransforms and SceneUpdate stamp each transform and entity.
            stamps = [body["timestamp"]] if "timestamp" in body else []
            stamps += [part["timestamp"] for part in body.get("transforms", [])]
            stamps += [part["timestamp"] for part in body.get("entities", [])]
            assert stamps, channel.topic
            for stamp in stamps:
                sec, nsec = stamp["sec"], stamp["nsec"]
                assert sec * 1_000_000_000 + nsec == message.log_time == message.publish_time
            assert schema is not None
            spec = json.loads(schema.data)
            assert set(spec.get("required", [])) <= set(body), channel.topic
            if spec.get("additionalProperties", True) is False:
                assert set(body) <= set(spec["properties"]), channel.topic
    log = read_episode(path)
    assert np.isnan(log.wrench_raw_sensor[5]).all()
    assert np.isfinite(log.wrench_raw_sensor[4]).all()
    assert log.truth[1] == (pytest.approx(0.01), {"grab": False, "load_share": None})


def test_log_is_closed_cleanly_when_the_episode_raises(tmp_path: Path) -> None:
    path = tmp_path / "episode.mcap"
    records = _episode(50)
    with pytest.raises(RuntimeError, match="loop failed"):
        with EpisodeRecorder(path) as rec:
            for r in records[:30]:
                rec.write(r)
            raise RuntimeError("loop failed")
    assert rec.closed
    with path.open("rb") as fh:
        summary = make_reader(fh).get_summary()  # the footer and summary were written
    assert summary is not None and summary.statistics is not None
    assert read_episode(path).topic_counts["/joint_states"] == 30


def test_a_closed_recorder_refuses_writes_and_closes_twice(tmp_path: Path) -> None:
    rec = EpisodeRecorder(tmp_path / "sub" / "episode.mcap")
    rec.close()
    rec.close()
    with pytest.raises(RecorderClosedError, match="closed"):
        rec.write(_episode(1)[0])
    with pytest.raises(RecorderClosedError, match="closed"):
        rec.write_metadata({"summary": {}})


def test_negative_episode_time_is_refused(tmp_path: Path) -> None:
    record = _episode(1)[0]
    record.t_s = -0.002
    with EpisodeRecorder(tmp_path / "episode.mcap") as rec, pytest.raises(ValueError, match="t_s"):
        rec.write(record)


def test_reading_a_missing_or_foreign_file_is_a_user_error(tmp_path: Path) -> None:
    with pytest.raises(EpisodeFileError, match="no such episode log"):
        read_episode(tmp_path / "missing.mcap")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    with pytest.raises(EpisodeFileError, match="not a readable episode MCAP"):
        read_episode(junk)
    foreign = tmp_path / "foreign.mcap"
    with foreign.open("wb") as fh:
        writer = Writer(fh)
        writer.start()
        writer.finish()
    with pytest.raises(UserError, match="not a haptic-handover episode log"):
        read_episode(foreign)


def test_topics_are_the_documented_ones() -> None:
    names = [t.name for t in schemas.TOPICS]
    assert names[:3] == ["/wrench/raw", "/wrench/contact", "/joint_states"]
    for required in (
        "/gripper",
        "/gesture/probabilities",
        "/gesture/events",
        "/chart/state",
        "/release_gate",
        "/truth",
    ):
        assert required in names
    assert len(set(names)) == len(names)


def test_metadata_given_as_json_text_reads_back_as_the_object(tmp_path: Path) -> None:
    path = tmp_path / "episode.mcap"
    with EpisodeRecorder(path) as rec:
        rec.write(_episode(1)[0])
        rec.write_metadata({"summary": json.dumps({"outcome": "kept"}), "note": "[not json"})
    log = read_episode(path)
    assert log.summary == {"outcome": "kept"}
    assert log.metadata["note"] == "[not json"


def test_odd_values_in_open_topics_are_written_not_fatal(tmp_path: Path) -> None:
    record = _episode(1)[0]
    record.gate = {
        "condition": Gesture.GRAB,
        "event": GestureEvent(0.1, "onset", Gesture.GRAB, confidence=float("nan")),
        "share": np.float32(0.25),
    }
    record.truth = {"actions": ("grab", "take_load"), "where": object()}
    path = tmp_path / "episode.mcap"
    with EpisodeRecorder(path) as rec:
        rec.write(record)
    log = read_episode(path)
    gate = log.gate[0][1]
    assert gate["condition"] == "grab"
    assert gate["event"]["kind"] == "onset" and gate["event"]["gesture"] == "grab"
    assert gate["event"]["confidence"] is None and gate["share"] == 0.25
    assert log.truth[0][1]["actions"] == ["grab", "take_load"]
    assert isinstance(log.truth[0][1]["where"], str)


def test_robot_states_rebuild_what_the_backend_reported(tmp_path: Path) -> None:
    records = _episode()
    path = tmp_path / "episode.mcap"
    _write(path, records)
    states = list(read_episode(path).robot_states())
    assert len(states) == len(records)
    for state, record in zip(states, records, strict=True):
        assert state.t_s == pytest.approx(record.t_s, abs=1e-12)
        np.testing.assert_array_equal(state.q_rad, record.q_rad)
        np.testing.assert_array_equal(state.dq_rad_s, record.dq_rad_s)
        np.testing.assert_array_equal(state.wrench_sensor, record.wrench_raw_sensor)
        assert state.gripper.value == record.gripper
        assert state.gripper_opening == record.gripper_opening


def test_dataclass_metadata_is_stored_as_its_fields(tmp_path: Path) -> None:
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class Payload:
        mass_kg: float
        com_m: tuple[float, float, float]

    path = tmp_path / "episode.mcap"
    with EpisodeRecorder(path) as rec:
        rec.write_metadata({"scenario": {"name": "heavy", "payload": Payload(2.0, (0, 0, 0.06))}})
    scenario = read_episode(path).metadata["scenario"]
    assert scenario == {"name": "heavy", "payload": {"mass_kg": 2.0, "com_m": [0, 0, 0.06]}}


def test_the_fast_chunk_append_writes_the_same_bytes_as_mcaps_own_add_message(
    tmp_path: Path,
) -> None:
    records = _episode()  # several 64 KiB chunks
    _write(tmp_path / "fast.mcap", records, fast_append=True)
    _write(tmp_path / "mcap.mcap", records, fast_append=False)
    fast = (tmp_path / "fast.mcap").read_bytes()
    assert fast == (tmp_path / "mcap.mcap").read_bytes()
    with (tmp_path / "fast.mcap").open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and len(summary.chunk_indexes) > 2


def test_the_writer_process_writes_the_same_bytes_as_writing_in_process(tmp_path: Path) -> None:
    records = _episode()
    records[77].wrench_raw_sensor[2] = np.nan  # a faulty reading takes the slow encoder
    _write(tmp_path / "child.mcap", records, background=True)
    _write(tmp_path / "here.mcap", records, background=False)
    assert (tmp_path / "child.mcap").read_bytes() == (tmp_path / "here.mcap").read_bytes()
    log = read_episode(tmp_path / "child.mcap")
    assert np.isnan(log.wrench_raw_sensor[77, 2])
    assert log.wrench_raw_sensor.shape == (len(records), 6)


def test_a_dead_writer_process_is_an_error_at_close_not_a_silent_loss(tmp_path: Path) -> None:
    rec = EpisodeRecorder(tmp_path / "a.mcap")
    rec.write(_episode(n=1)[0])
    assert rec._process is not None
    rec._process._process.kill()
    rec._process._process.join()
    with pytest.raises(WriterProcessError, match="recorder process failed"):
        for record in _episode() * (2 * BATCH_CYCLES // 300 + 1):  # batches sent to nobody
            rec.write(record)
        rec.close()


def test_the_log_is_finished_when_the_loop_process_dies_without_closing(tmp_path: Path) -> None:
    path = tmp_path / "crash.mcap"
    records = _episode(n=120)
    pid = os.fork()
    if pid == 0:  # the "loop": writes, then dies without close()
        rec = EpisodeRecorder(path)
        for record in records:
            rec.write(record)
        rec._process._flush()  # type: ignore[union-attr]
        os._exit(1)
    os.waitpid(pid, 0)
    for _ in range(200):  # the writer finishes the file on the pipe's end of file
        if path.stat().st_size and path.read_bytes().endswith(b"\x89MCAP0\r\n"):
            break
        time.sleep(0.05)
    log = read_episode(path)
    assert len(log.t_s) == len(records)


def test_a_spawned_writer_process_writes_the_same_bytes(tmp_path: Path) -> None:
    """The real arm's loop spawns its writer (a forked one would inherit the RTDE sockets)."""
    records = _episode(n=120)
    with EpisodeRecorder(tmp_path / "spawned.mcap", start_method="spawn") as rec:
        for record in records:
            rec.write(record)
    with EpisodeRecorder(tmp_path / "here.mcap", background=False) as rec:
        for record in records:
            rec.write(record)
    assert (tmp_path / "spawned.mcap").read_bytes() == (tmp_path / "here.mcap").read_bytes()


def test_the_writer_process_carries_every_field_of_a_cycle_record() -> None:
    """pack/unpack list the fields by hand (a generic loop costs the 500 Hz path 2.5 us): a
    field added to CycleRecord and forgotten there fails here."""
    from dataclasses import fields

    from handover.record.background import pack, unpack

    record = _episode(n=161)[160]  # a cycle with events, probabilities, gate and truth
    record.notes = ["a note"]
    record.chart_state = "present"
    record.compute_cpu_us = 123.0
    packed = pack(record)
    assert len(packed) == len(fields(CycleRecord))
    back = unpack(packed)
    for f in fields(CycleRecord):
        mine, theirs = getattr(record, f.name), getattr(back, f.name)
        if isinstance(mine, np.ndarray):
            np.testing.assert_array_equal(theirs, mine)
        else:
            assert theirs == mine, f.name
