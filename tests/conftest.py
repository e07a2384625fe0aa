"""Test-wide settings: headless plotting, deterministic hypothesis profile."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")

from hypothesis import settings  # noqa: E402

settings.register_profile("ci", max_examples=60, deadline=None, derandomize=True)
settings.load_profile("ci")


# --- UR controller emulators for the ur-rtde tests ------------------------------------------
# ur-rtde connects to fixed ports, so every emulator gets an address of its own in 127/8 (all
# loopback on Linux), unique per test process so that parallel or leftover sockets never
# collide. Each runs in a child process (ur-rtde keeps the GIL while it connects) and is
# stopped when its test ends.

import itertools  # noqa: E402
import threading  # noqa: E402
from collections.abc import Callable, Iterator  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import pytest  # noqa: E402

_ADDRESSES = itertools.count(2)


def next_loopback_address() -> str:
    """An address in 127/8 that no other emulator of this test run uses."""
    n = next(_ADDRESSES)
    return f"127.{100 + os.getpid() % 100}.{n // 250}.{n % 250 + 1}"


def realtime_permitted() -> bool:
    """Whether this process may use SCHED_FIFO (checked on a throwaway thread)."""
    allowed: list[bool] = []

    def probe() -> None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
            allowed.append(True)
        except (AttributeError, OSError):
            allowed.append(False)

    thread = threading.Thread(target=probe)
    thread.start()
    thread.join()
    return allowed[0]


@pytest.fixture
def free_loopback_address() -> str:
    """A loopback address nothing listens on."""
    return next_loopback_address()


@pytest.fixture(scope="session")
def realtime_ok() -> bool:
    """Whether the tests may run the emulator and the control loop under SCHED_FIFO."""
    return realtime_permitted()


@pytest.fixture
def ur_emulator(tmp_path: Path) -> Iterator[Callable[..., Any]]:
    """Start emulators: ``ur_emulator(scenario="heavy", powered=False, ...)`` returns a started
    :class:`handover.emulator.process.EmulatorProcess`; all are closed after the test."""
    pytest.importorskip("rtde_receive", reason="ur-rtde (the real extra) is not installed")
    from handover.emulator.emulator import EmulatorConfig
    from handover.emulator.process import EmulatorProcess

    started: list[EmulatorProcess] = []

    def start(**overrides: Any) -> EmulatorProcess:
        overrides.setdefault("out_dir", tmp_path / f"emulator-{len(started)}")
        config = EmulatorConfig(host=next_loopback_address(), **overrides)
        emulator = EmulatorProcess(config)
        started.append(emulator)
        return emulator.start()

    yield start
    for emulator in started:
        emulator.close()
