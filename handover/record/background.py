"""The episode log's writing process: JSON encoding and MCAP chunks off the control loop.

Encoding four JSON messages a cycle and compressing chunks costs about 90 us of every 2 ms
cycle in-process: the largest single cost of a simulated episode, and on a real arm a stall
the 500 Hz loop should not carry. :class:`WriterProcess` moves it to a child process: the
loop's side turns each :class:`~handover.record.cycle.CycleRecord` into plain Python values
and pickles them (a few microseconds), sends them in batches of :data:`BATCH_CYCLES` over a
pipe, and the child runs the in-process :class:`~handover.record.writer.EpisodeRecorder` on
them. Each cycle pickles its own values, so the cycle that sends a batch only joins bytes and
writes them: no cycle pickles a whole batch (docs/realtime.md). The file
is byte-identical to writing in-process (a test compares them); nothing of the simulation
depends on the child, so an episode is as deterministic as one written in-process.

Failure handling: the child ignores SIGINT (the parent's ``close`` finishes the file after a
Ctrl-C); if the parent dies, the pipe's end-of-file makes the child finish the file; an error
in the child (disk full) reaches the parent as :class:`~handover.errors.WriterProcessError`
on the next batch or at ``close``.
"""

from __future__ import annotations

import itertools
import multiprocessing
import pickle
import signal
from collections.abc import Mapping
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np

from handover.errors import WriterProcessError
from handover.record.cycle import CycleRecord

#: Cycles per message to the child: 50 ms of the loop, about 4 KB (a pipe holds 64 KB). Each
#: cycle pickles its own values: a whole batch pickled on one cycle (250 cycles, 40 KB) made
#: that cycle 1-3 ms long, over the budget of a 2 ms cycle.
BATCH_CYCLES = 25
_PROTOCOL = pickle.HIGHEST_PROTOCOL


def pack(record: CycleRecord) -> tuple[Any, ...]:
    """``record`` as plain values (lists of floats pickle far faster than small arrays)."""
    return (
        record.t_s,
        record.q_rad.tolist(),
        record.dq_rad_s.tolist(),
        record.q_cmd_rad.tolist(),
        record.wrench_raw_sensor.tolist(),
        record.wrench_contact_sensor.tolist(),
        record.force_contact_base_n.tolist(),
        record.held_mass_kg,
        record.gripper,
        record.gripper_opening,
        record.gripper_cmd_closed,
        record.compute_us,
        record.chart_state,
        record.probabilities,
        record.events,
        record.gate,
        record.truth,
        record.notes,
        record.compute_cpu_us,
    )


def unpack(row: tuple[Any, ...]) -> CycleRecord:
    """The :class:`CycleRecord` :func:`pack` made ``row`` from (the same values, bit for bit)."""
    (t_s, q, dq, q_cmd, raw, contact, base, held, gripper, opening, cmd_closed, compute_us) = row[
        :12
    ]
    chart_state, probabilities, events, gate, truth, notes, compute_cpu_us = row[12:]
    return CycleRecord(
        t_s=t_s,
        q_rad=np.array(q),
        dq_rad_s=np.array(dq),
        q_cmd_rad=np.array(q_cmd),
        wrench_raw_sensor=np.array(raw),
        wrench_contact_sensor=np.array(contact),
        force_contact_base_n=np.array(base),
        held_mass_kg=held,
        gripper=gripper,
        gripper_opening=opening,
        gripper_cmd_closed=cmd_closed,
        compute_us=compute_us,
        chart_state=chart_state,
        probabilities=probabilities,
        events=events,
        gate=gate,
        truth=truth,
        notes=notes,
        compute_cpu_us=compute_cpu_us,
    )


def _serve(conn: Connection, parent_end: Connection | None, path: str, fast_append: bool) -> None:
    """The child: write what arrives until ``close`` or the parent's end of file."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if parent_end is not None:
        parent_end.close()  # a forked child holds a copy: without this, no EOF if the parent dies
    from handover.record.writer import EpisodeRecorder

    reply: tuple[str, str | None] = ("ok", None)
    try:
        with EpisodeRecorder(path, fast_append=fast_append, background=False) as recorder:
            conn.send(("ready", None))
            while True:
                try:
                    kind, payload, sizes = conn.recv()
                except EOFError:
                    break  # the parent is gone: finish the file with what arrived
                if kind == "cycles":  # the cycles' pickled rows, one after the other
                    data, start = memoryview(payload), 0
                    for end in sizes:
                        recorder.write(unpack(pickle.loads(data[start:end])))
                        start = end
                elif kind == "metadata":
                    recorder.write_metadata(payload)
                else:
                    break
    except Exception as exc:  # reported to the parent, which raises it
        reply = ("error", f"{type(exc).__name__}: {exc}")
    try:
        conn.send(reply)
    except OSError:
        pass  # the parent is gone
    conn.close()


#: Seconds to wait for the child to have opened the file (a spawned child imports first).
READY_TIMEOUT_S = 60.0


def _context(start_method: str | None) -> Any:
    """``start_method``, or fork where the platform has it (no re-import: the child starts in
    milliseconds). A process holding sockets or threads of its own (the real arm's RTDE
    connection) should ask for "spawn": a forked child would inherit the sockets."""
    if start_method is None:
        methods = multiprocessing.get_all_start_methods()
        start_method = "fork" if "fork" in methods else "spawn"
    return multiprocessing.get_context(start_method)


class WriterProcess:
    """The parent's handle on the child that writes ``path``; see the module docstring.

    The constructor returns once the child has opened the file, so the loop never waits for
    a child that is still starting."""

    def __init__(
        self, path: Path, fast_append: bool = True, start_method: str | None = None
    ) -> None:
        self.path = path
        context = _context(start_method)
        parent_end, child_end = context.Pipe()
        forked = context.get_start_method() == "fork"
        self._process = context.Process(
            target=_serve,
            args=(child_end, parent_end if forked else None, str(path), fast_append),
            name="episode-recorder",
            daemon=True,
        )
        self._process.start()
        child_end.close()
        self._conn: Connection | None = parent_end
        self._batch: list[bytes] = []
        try:
            ready = parent_end.poll(READY_TIMEOUT_S) and parent_end.recv()
        except (EOFError, OSError):
            ready = None
        if not ready or ready[0] != "ready":
            note = ready[1] if ready and ready[0] == "error" else "it did not start"
            self._conn = None
            parent_end.close()
            self._process.join(timeout=5.0)
            raise WriterProcessError(f"{path}: the recorder process failed: {note}")

    def write(self, record: CycleRecord) -> None:
        """Queue one cycle (pickled now); a full batch goes to the child."""
        self._batch.append(pickle.dumps(pack(record), _PROTOCOL))
        if len(self._batch) >= BATCH_CYCLES:
            self._flush()

    def write_metadata(self, metadata: Mapping[str, Any]) -> None:
        """Send metadata records (after the cycles queued before them)."""
        self._flush()
        self._send(("metadata", dict(metadata), ()))

    def close(self) -> None:
        """Send what is queued, let the child finish the file and wait for it."""
        if self._conn is None:
            return
        try:
            self._flush()
            self._send(("close", None, ()))
            reply = self._conn.recv()
        except (EOFError, OSError, WriterProcessError) as exc:
            reply = ("error", self._exit_note(exc))
        finally:
            conn, self._conn = self._conn, None
            conn.close()
            self._process.join(timeout=30.0)
        if reply[0] != "ok":
            raise WriterProcessError(f"{self.path}: the recorder process failed: {reply[1]}")

    def _flush(self) -> None:
        if self._batch:
            batch, self._batch = self._batch, []
            ends = tuple(itertools.accumulate(map(len, batch)))  # where each row ends
            self._send(("cycles", b"".join(batch), ends))

    def _send(self, message: tuple[str, Any, tuple[int, ...]]) -> None:
        assert self._conn is not None
        try:
            self._conn.send(message)
        except OSError as exc:  # the child is gone; its reason, if it sent one, comes first
            raise WriterProcessError(
                f"{self.path}: the recorder process failed: {self._exit_note(exc)}"
            ) from exc

    def _exit_note(self, exc: BaseException) -> str:
        """The child's own error message if it sent one, else how it ended."""
        conn = self._conn
        try:
            if conn is not None and conn.poll(0.5):
                kind, note = conn.recv()
                if kind == "error":
                    return str(note)
        except (EOFError, OSError):
            pass
        self._process.join(timeout=1.0)
        return f"{type(exc).__name__} (writer exit code {self._process.exitcode})"
