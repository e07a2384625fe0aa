"""The pose-dependent residual along the handover route, learned at start-up with nothing held.

On a real arm the compensated force of the gripper alone is not zero as the arm moves: the
cable and hose pull differently in each pose, the tool's mass and centre of mass are known
only roughly, the sensor's mounting is a little off. Most of that is a function of the pose
and repeats whenever the arm passes the same pose. The controller's motions near a person
all run along one route (home to the handover pose and back, jerk-limited in joint space),
so a start-up run along that route with the gripper empty shows that residual, and the
compensation can subtract it in transport and retreat.

:class:`RouteMapLearner` collects, each cycle of the run, the joints, the raw reading and the
model's load wrench (the compensator's
:attr:`~robot.compensation.WristCompensator.last_load_wrench`); :meth:`RouteMapLearner.fit`
returns the :class:`RouteMap`: the residual in bins of the route's progress, out and back
averaged. It uses only what a real arm gives (joints and raw wrench).

What it holds: the tool-only part of the pose-dependent residual along the route (cable,
tool's mass and centre of mass, the mounting's effect on the tool's weight) and the
repeatable part of the motion's own residual at those speeds. What it cannot hold: the
object's share of those errors (it is learned empty), and what does not repeat.

Off the route (a cue step, a stop) the map is read at the nearest progress along it: near the
route that is what the pose's residual is; far from it the map knows nothing better.
"""

from __future__ import annotations

import numpy as np

from robot.errors import ParameterError

#: Progress bins along the route (a bin spans 1/32 of it: ~2 cm of a 0.6 m route); each
#: bin's mean is then smoothed with its neighbours (weights 1/4, 1/2, 1/4): the map's own
#: noise is about 0.01 N per axis with the sensor's 0.15 N, out and back at the shipped speeds.
BINS = 32


class RouteMap:
    """The residual wrench [N, Nm] (6,) in the sensor frame along the joint-space segment
    ``q_from_rad`` -> ``q_to_rad``, as ``table`` (bins + 1, 6) at evenly spaced progress."""

    def __init__(self, q_from_rad: np.ndarray, q_to_rad: np.ndarray, table: np.ndarray) -> None:
        a = np.array(q_from_rad, dtype=float).reshape(6)
        b = np.array(q_to_rad, dtype=float).reshape(6)
        t = np.array(table, dtype=float)
        span = b - a
        length2 = float(span @ span)
        if length2 < 1e-8 or t.ndim != 2 or t.shape[1] != 6 or len(t) < 2:
            raise ParameterError("table", t.shape, "expected a route of some length, (n, 6)")
        self.q_from_rad, self.q_to_rad = a, b
        self.table = t
        self.table.setflags(write=False)
        self._direction = span / length2  # progress = (q - a) . direction
        self._offset = float(a @ self._direction)
        self._last = len(t) - 1

    def progress(self, q_rad: np.ndarray) -> float:
        """Where ``q_rad`` lies along the route: 0 at its start, 1 at its end (clipped)."""
        s = float(self._direction.dot(q_rad)) - self._offset
        return min(max(s, 0.0), 1.0)

    def at(self, q_rad: np.ndarray) -> np.ndarray:
        """The route's residual (6,) at the progress nearest ``q_rad`` (linear between bins)."""
        x = self.progress(q_rad) * self._last
        i = min(int(x), self._last - 1)
        w = x - i
        row = self.table[i]
        return row + w * (self.table[i + 1] - row)


class RouteMapLearner:
    """Collects one start-up run along the route (out and back, nothing held)."""

    def __init__(self, q_from_rad: np.ndarray, q_to_rad: np.ndarray, bins: int = BINS) -> None:
        self._shape = RouteMap(q_from_rad, q_to_rad, np.zeros((bins + 1, 6)))
        self._bins = int(bins)
        self._q: list[np.ndarray] = []
        self._raw: list[np.ndarray] = []
        self._model: list[np.ndarray] = []

    def add(self, q_rad: np.ndarray, raw_sensor: np.ndarray, model_sensor: np.ndarray) -> None:
        """One cycle: joints [rad], raw reading and model load wrench [N, Nm] (sensor frame)."""
        self._q.append(np.array(q_rad, dtype=float))
        self._raw.append(np.array(raw_sensor, dtype=float))
        self._model.append(np.array(model_sensor, dtype=float))

    @property
    def q_to_rad(self) -> np.ndarray:
        """The route's far end [rad] (6,)."""
        return self._shape.q_to_rad.copy()

    @property
    def samples(self) -> int:
        return len(self._q)

    def fit(self, bias: np.ndarray) -> RouteMap:
        """The map of ``raw - bias - model`` along the route: each bin the mean of its
        samples (out and back together), empty bins filled from their neighbours, smoothed."""
        if self.samples < 4 * self._bins:
            raise ParameterError("samples", self.samples, f"expected >= {4 * self._bins}")
        residual = np.asarray(self._raw) - np.asarray(bias, dtype=float) - np.asarray(self._model)
        progress = np.array([self._shape.progress(q) for q in self._q])
        index = np.minimum(np.rint(progress * self._bins).astype(int), self._bins)
        table = _smoothed(_bin_means(index, residual, self._bins + 1))
        return RouteMap(self._shape.q_from_rad, self._shape.q_to_rad, table)


def _bin_means(index: np.ndarray, values: np.ndarray, bins: int) -> np.ndarray:
    """Mean of ``values`` (n, 6) per bin (bins, 6); a bin without samples takes the nearest
    filled bin's mean."""
    sums = np.zeros((bins, values.shape[1]))
    np.add.at(sums, index, values)
    counts = np.bincount(index, minlength=bins).astype(float)
    filled = np.flatnonzero(counts > 0)
    means = np.zeros_like(sums)
    means[filled] = sums[filled] / counts[filled, None]
    for i in np.flatnonzero(counts == 0):
        means[i] = means[filled[np.argmin(np.abs(filled - i))]]
    return means


def _smoothed(table: np.ndarray) -> np.ndarray:
    """``table`` (bins, 6) with each row averaged with its neighbours (1/4, 1/2, 1/4; the
    end rows with themselves in place of the missing neighbour)."""
    padded = np.concatenate((table[:1], table, table[-1:]))
    return 0.25 * padded[:-2] + 0.5 * padded[1:-1] + 0.25 * padded[2:]
