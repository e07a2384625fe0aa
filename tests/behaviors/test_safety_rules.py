"""Safety rules: each fires on its condition only, and the monitor reports the first."""

from __future__ import annotations

import numpy as np
import pytest

from behaviors.config import SafetyLimits
from behaviors.safety import (
    Fault,
    SafetyMonitor,
    check_finite,
    check_force_limit,
    check_frozen,
    check_saturation,
    frozen_count,
)

LIMITS = SafetyLimits()
QUIET = np.array([0.1, -0.2, -12.0, 0.01, 0.02, 0.0])


def _kind(fault: Fault | None) -> str | None:
    return None if fault is None else fault.kind


def test_finite_readings_pass_and_nan_or_inf_fault() -> None:
    assert check_finite(QUIET, np.zeros(3), 0.5) is None
    assert _kind(check_finite(np.array([0, 0, np.nan, 0, 0, 0]), np.zeros(3), 0.5)) == "non_finite"
    assert _kind(check_finite(QUIET, np.array([0, -np.inf, 0]), 0.5)) == "non_finite"
    assert _kind(check_finite(QUIET, np.zeros(3), float("inf"))) == "non_finite"


@pytest.mark.parametrize(
    ("axis", "value", "saturated"),
    [(2, -47.4, False), (2, -47.5, True), (0, 50.0, True), (4, 9.4, False), (5, -9.5, True)],
)
def test_saturation_at_the_margin_of_the_range(axis: int, value: float, saturated: bool) -> None:
    w = QUIET.copy()
    w[axis] = value
    fault = check_saturation(w, LIMITS)
    assert (fault is not None and fault.kind == "saturated") is saturated


def test_force_limit() -> None:
    assert check_force_limit(40.0, LIMITS) is None
    fault = check_force_limit(40.1, LIMITS)
    assert fault is not None and str(fault) == "force_limit: contact 40.1 N > 40.0 N"


def test_frozen_counts_exact_repeats_only() -> None:
    count = frozen_count(None, QUIET, 0)
    for _ in range(10):
        count = frozen_count(QUIET, QUIET.copy(), count)
    assert count == 10 and check_frozen(count, LIMITS) is None
    assert check_frozen(frozen_count(QUIET, QUIET, count), LIMITS) is not None
    assert frozen_count(QUIET, QUIET + 1e-12, count) == 0


def test_monitor_reports_the_first_rule_and_tracks_counters() -> None:
    monitor = SafetyMonitor(LIMITS)
    rng = np.random.default_rng(3)
    for _ in range(100):
        assert monitor.update(QUIET + rng.normal(0, 0.1, 6), np.zeros(3), 0.5) is None
    nan_and_saturated = np.array([np.nan, 0, -60.0, 0, 0, 0])
    fault = monitor.update(nan_and_saturated, np.zeros(3), 0.5)
    assert fault is not None and fault.kind == "non_finite"


def test_monitor_frozen_after_eleven_identical_readings() -> None:
    monitor = SafetyMonitor(LIMITS)
    results = [monitor.update(QUIET, np.zeros(3), 0.5) for _ in range(12)]
    assert results[:11] == [None] * 11
    assert results[11] is not None and results[11].kind == "frozen"
