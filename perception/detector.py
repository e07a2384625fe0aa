"""The streaming gesture detector: compensated contact force in, onset/offset events out.

Every 500 Hz sample goes into a ring buffer holding the last window (600 ms by default); every
hop (20 ms by default) the classifier labels the window minus the no-contact baseline. Its
training labels describe the window's *end* (what is happening now). Two signals turn that
stream into events:

* a cheap **contact gate** on the low-passed force magnitude above a slowly tracked baseline,
  with thresholds that follow the sensor's own noise level and hysteresis (on above
  ``max(contact_on_n, noise_k_on x RMS)`` for ``gate_on_samples`` samples, off below
  ``max(contact_off_n, noise_k_off x RMS)`` for ``gate_off_hold_s``): it times a contact's
  onset and offset within a few milliseconds;
* the **classifier** decides whether and *which* gesture. When the gate fires, the window is
  classified at once; unless the network vetoes (no contact), the onset carries its most
  likely contact gesture. A first guess may be revised (every gesture begins like a tap): an
  offset of the guess and an onset of the revision at the same time, both ``revision=True``.
  Between touch, grab and slip the detector compares the network's shares of the three,
  smoothed over the last hops (``evidence_tau_s``, 40 ms): a one-hop flicker changes nothing,
  a steady lead of ``switch_margin`` changes the gesture at once.
  A network that keeps seeing no contact while the gate is held on re-zeroes the gate (the
  baseline moved); a confident network also opens a contact the gate missed (a grab whose
  finger forces cancel).

One gesture gives one onset and one offset, plus a revision pair per change of mind.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Protocol

import numpy as np

from perception.errors import ParameterError, PerceptionError
from perception.gestures import LABELS, Gesture, GestureEvent
from perception.motion import MotionResidual, MotionResidualConfig

_CONTACT_KINDS = (Gesture.TAP, Gesture.TOUCH, Gesture.GRAB, Gesture.SLIP)
_SUSTAINED = (Gesture.TOUCH, Gesture.GRAB, Gesture.SLIP)
_IDX = {g: LABELS.index(g.value) for g in Gesture}
_SUSTAINED_IDX = [_IDX[g] for g in _SUSTAINED]


class DetectorInputError(PerceptionError, ValueError):
    """A pushed sample is not finite, has the wrong shape, or goes back in time."""


class WindowClassifier(Protocol):
    """What the detector needs of a model: windows of sensor-frame force in, probabilities out.

    A model may also declare ``input_channels = 6`` to receive force and torque [N, Nm]
    (:class:`perception.models.detector_model.DetectorModel` does); the default is 3, force.
    """

    @property
    def window_samples(self) -> int: ...

    @property
    def sample_rate_hz(self) -> float: ...

    def predict_proba(self, windows_sensor_n: np.ndarray) -> np.ndarray:
        """Return (N, 5) class probabilities in :data:`LABELS` order for (N, W, C) windows of
        contact force [N] (the pushed samples minus the detector's no-contact baseline)."""
        ...


@dataclass(frozen=True, kw_only=True)
class DetectorConfig:
    """Hysteresis and timing of the detector (forces in newtons, times in seconds)."""

    hop_s: float = 0.02  # classifier period
    lowpass_tau_s: float = 0.004  # gate's low-pass of the force (white-noise rejection)
    baseline_tau_s: float = 2.0  # gate's baseline tracking while out of contact (drift)
    noise_tau_s: float = 2.0  # gate's noise-level tracking while out of contact
    contact_on_n: float = 0.3  # gate on: |low-passed force - baseline| above this floor ...
    noise_k_on: float = 3.0  # ... and above this many times its RMS out of contact ...
    gate_on_samples: int = 3  # ... for this many consecutive samples
    contact_off_n: float = 0.2  # gate off: below this floor or noise_k_off RMS ...
    noise_k_off: float = 2.0
    gate_off_hold_s: float = 0.05  # ... for this long
    veto_p: float = 0.5  # a gate onset needs p(no_contact) below this (vetoes noise spikes)
    pending_max_s: float = 0.2  # gate on this long with the network vetoing: re-zero the gate
    tap_max_s: float = 0.1  # a contact that outlasts this is no tap
    revise_p: float = 0.5  # early revision of a first-guess tap: p(gesture) at least ...
    revise_hops: int = 1  # ... for this many consecutive hops
    switch_margin: float = 0.1  # change between touch/grab/slip: smoothed share above the
    switch_hops: int = 1  # current's by this much, for this many consecutive hops
    evidence_tau_s: float = 0.04  # smoothing of the touch/grab/slip shares changes compare
    release_fraction: float = 0.6  # no change while the force is below this share of its peak
    net_onset_p: float = 0.85  # the network opens a contact the gate missed: p(contact) ...
    net_onset_hops: int = 4  # ... for this many consecutive hops
    net_release_p: float = 0.5  # contact ends when the gate is off and p(no_contact) >= this
    max_gate_off_s: float = 1.0  # ... or, for a gate-opened contact, when off this long anyway
    stale_p: float = 0.8  # gate on, but p(no_contact) >= this ...
    stale_s: float = 0.2  # ... for this long: the baseline moved; end the contact, re-zero
    rezero_s: float = 0.1  # a re-zero's new baseline: the mean of this much of the last samples
    # A moving arm (docs/detector.md): the force its motion explains, added to the gate's
    # on threshold (and this share of it to the off threshold).
    motion_per_inertial_n: float = 0.25  # [N per N] of the inertial force's decaying peak
    motion_per_speed_n: float = 1.0  # [N per m/s] of the flange speed's decaying peak
    motion_decay_s: float = 1.0  # the peaks' decay time constant (the hose's swing)
    motion_off_share: float = 0.7

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ParameterError(f.name, value, "must be a positive finite number")
        if self.contact_off_n > self.contact_on_n:
            raise ParameterError("contact_off_n", self.contact_off_n, "must be <= contact_on_n")
        if self.noise_k_off > self.noise_k_on:
            raise ParameterError("noise_k_off", self.noise_k_off, "must be <= noise_k_on")
        for name in (
            "veto_p",
            "revise_p",
            "switch_margin",
            "net_onset_p",
            "net_release_p",
            "stale_p",
            "release_fraction",
            "motion_off_share",
        ):
            if getattr(self, name) > 1.0:
                raise ParameterError(name, getattr(self, name), "is a probability, <= 1")


class GestureDetector:
    """Causal gesture detector over the compensated contact force in the sensor frame.

    ``push(t_s, force_sensor_n)`` once per sample (500 Hz); it returns the events that sample
    caused (usually none). ``current`` is the gesture now in progress, ``last_probabilities``
    the classifier's latest output (for logging), ``last_window_t_s`` the time of its window end,
    ``n_windows`` the number of windows classified since the last reset.
    """

    def __init__(
        self, model: WindowClassifier, config: DetectorConfig | None = None, **overrides: float
    ) -> None:
        base = config if config is not None else DetectorConfig()
        if overrides:
            kwargs = {f.name: getattr(base, f.name) for f in fields(base)}
            kwargs.update(overrides)
            base = DetectorConfig(**kwargs)
        self.config = base
        self.model = model
        self._w = int(model.window_samples)
        self._dt_s = 1.0 / float(model.sample_rate_hz)
        self._hop_samples = max(1, round(base.hop_s / self._dt_s))
        self._a_lp = 1.0 - math.exp(-self._dt_s / base.lowpass_tau_s)
        self._a_base = 1.0 - math.exp(-self._dt_s / base.baseline_tau_s)
        self._a_noise = 1.0 - math.exp(-self._dt_s / base.noise_tau_s)
        self._off_hold = max(1, round(base.gate_off_hold_s / self._dt_s))
        self._rezero_samples = max(1, round(base.rezero_s / self._dt_s))
        self._a_ev = 1.0 - math.exp(-self._hop_samples * self._dt_s / base.evidence_tau_s)
        self._c = int(getattr(model, "input_channels", 3))  # 3: force; 6: force and torque
        self._buf = np.zeros((self._w, self._c), dtype=np.float32)  # ring buffer, as pushed
        self._window = np.zeros((self._w, self._c), dtype=np.float32)  # what the network sees
        self._predict_window = getattr(model, "predict_window", None)
        self.motion = MotionResidual(
            MotionResidualConfig(
                per_inertial_n=base.motion_per_inertial_n,
                per_speed_n=base.motion_per_speed_n,
                decay_s=base.motion_decay_s,
            ),
            self._dt_s,
        )
        self.reset()

    @classmethod
    def default(cls, config: DetectorConfig | None = None, **overrides: float) -> GestureDetector:
        """Return a detector running the model shipped in the package."""
        from perception.models.detector_model import load_default_detector_model

        return cls(load_default_detector_model(), config, **overrides)

    # -- state ---------------------------------------------------------------------------------

    def reset(self, baseline_n: tuple[float, float, float] | None = None) -> None:
        """Forget the signal and any gesture in progress (no events are emitted).

        ``baseline_n``: the no-contact force [N] (sensor frame) the signal starts from, when
        the caller knows it, e.g. ``(0, 0, 0)`` for a compensation just re-zeroed or given a
        new load; the first window is padded with it. None: take the first sample as the
        baseline (a recording whose offset is unknown). One noisy first sample as the baseline
        is a step of that sample's noise against every later sample, which the network can
        take for a grab (its finger forces cancel to a small net step).
        """
        self._start_n = None if baseline_n is None else [float(v) for v in baseline_n]
        if self._start_n is not None and (
            len(self._start_n) != 3 or not all(math.isfinite(v) for v in self._start_n)
        ):
            raise DetectorInputError(f"baseline_n must be 3 finite forces, got {baseline_n}")
        self._n = 0
        self._idx = 0
        self._t_last = -math.inf
        self._lp = [0.0, 0.0, 0.0]
        self._base = [0.0, 0.0, 0.0]
        self._torque = [0.0, 0.0, 0.0]
        self._base_torque = [0.0, 0.0, 0.0]
        # Start deaf (a threshold of noise_k_on x contact_on_n) and learn the noise level. The
        # thresholds start from that noise estimate too: starting them at the bare floors
        # (0.3 / 0.2 N) let a sensor noisier than 0.2 N keep its low-passed magnitude above
        # the off threshold, so the noise was never learnt and the noise itself held a contact
        # open for good (a simulated UR5e with 0.27-0.3 N of noise paused in transport for ever).
        cfg = self.config
        self._noise_ms = cfg.contact_on_n**2  # [N^2]
        self._on_n = max(cfg.contact_on_n, cfg.noise_k_on * cfg.contact_on_n)
        self._off_n = max(cfg.contact_off_n, cfg.noise_k_off * cfg.contact_on_n)
        self._gate = False
        self._above = 0
        self._below = 0
        self._gate_off_since: float | None = None
        self._since_hop = 0
        self.current = Gesture.NO_CONTACT
        self._contact_t0 = 0.0
        self._pending_t: float | None = None
        self._stale_since: float | None = None
        self._peak_n = 0.0
        self._opened_by_net = False
        self._streak_gesture: Gesture | None = None
        self._streak = 0
        self._net_streak = 0
        self._ev = np.full(3, 1.0 / 3.0)
        self._ev_fresh = True
        self.last_probabilities = np.zeros(len(LABELS), dtype=np.float64)
        self.last_probabilities[_IDX[Gesture.NO_CONTACT]] = 1.0
        self.last_window_t_s = math.nan
        self.n_windows = 0
        self.gate_magnitude_n = 0.0
        self.motion.reset()
        #: The force [N] the arm's motion explains (0 without motion state, or still).
        self.explained_n = 0.0

    @property
    def in_contact(self) -> bool:
        return self.current is not Gesture.NO_CONTACT

    def window_sensor_n(self) -> np.ndarray:
        """Return the last window, oldest sample first, (W, C) sensor-frame force [N] (C = 3),
        or force and torque [N, Nm] (C = 6), as pushed (a copy)."""
        return np.concatenate((self._buf[self._idx :], self._buf[: self._idx]))

    # -- the per-sample path ---------------------------------------------------------------------

    def push(
        self,
        t_s: float,
        force_sensor_n: np.ndarray,
        motion: np.ndarray | list[float] | None = None,
    ) -> tuple[GestureEvent, ...]:
        """Add one sample at ``t_s`` [s]: 3 forces [N], or a 6-vector wrench [N, Nm] (a model
        of force only uses its forces; a model of force and torque needs all 6).

        ``motion``: the robot's motion state at this sample, 4 floats in
        :data:`perception.motion.MOTION_COLUMNS` order (inertial force [N], sensor frame; flange
        speed [m/s]), or None (unknown: the still-arm behaviour). The contact gate's
        thresholds then rise by the force the motion explains (:attr:`explained_n`), and a
        moving arm's contact needs the gate (docs/detector.md, "A moving arm").

        Returns the events this sample caused, in order (empty most of the time).
        """
        if motion is not None:
            mv = motion if isinstance(motion, list) else np.asarray(motion, float).tolist()
            if len(mv) != 4 or not math.isfinite(mv[0] + mv[1] + mv[2] + mv[3]):
                raise DetectorInputError(f"motion must be 4 finite floats at t = {t_s} s: {mv}")
            self.explained_n = self.motion.update(mv[0], mv[1], mv[2], mv[3])
        f = np.asarray(force_sensor_n, dtype=np.float64).reshape(-1)
        if f.shape[0] not in (3, 6) or f.shape[0] < self._c:
            raise DetectorInputError(
                f"force_sensor_n must have {'6' if self._c == 6 else '3 or 6'} values, "
                f"got {f.shape[0]}"
            )
        values = f[: self._c].tolist()
        fx, fy, fz = values[0], values[1], values[2]
        if not math.isfinite(math.fsum(values)) and not all(math.isfinite(v) for v in values):
            raise DetectorInputError(f"force_sensor_n is not finite at t = {t_s} s: {f}")
        if not t_s > self._t_last:
            raise DetectorInputError(f"t_s must increase: {t_s} after {self._t_last}")
        self._t_last = t_s
        if self._c == 6:
            self._torque = values[3:]
        if self._n == 0:
            # Pad the first window with the baseline (the first sample unless the caller gave
            # one): no step at the window's start.
            start = self._start_n if self._start_n is not None else [fx, fy, fz]
            start_torque = [0.0, 0.0, 0.0] if self._start_n is not None else list(self._torque)
            self._buf[:] = start + start_torque if self._c == 6 else start
            self._lp = list(start)
            self._base = list(start)
            self._base_torque = start_torque
        self._n += 1
        # One row per sample; the window is put in order when it is classified (every hop).
        self._buf[self._idx] = values
        self._idx = self._idx + 1 if self._idx + 1 < self._w else 0

        events: list[GestureEvent] = []
        self._since_hop += 1
        hop = self._since_hop >= self._hop_samples
        if self._update_gate(t_s, fx, fy, fz) and not self.in_contact:
            # Classify now, off the hop schedule: a short tap may be over by the next hop.
            self._pending_t = t_s
            self._classify(t_s, scheduled=hop)
            self._decide(t_s, events)
        elif hop:
            self._classify(t_s)
            self._decide(t_s, events)
        if hop:
            self._since_hop = 0
        return tuple(events)

    def _update_gate(self, t_s: float, fx: float, fy: float, fz: float) -> bool:
        """Advance the contact gate; return True on the sample it switches on."""
        a, lp, base = self._a_lp, self._lp, self._base
        lp[0] += a * (fx - lp[0])
        lp[1] += a * (fy - lp[1])
        lp[2] += a * (fz - lp[2])
        dx, dy, dz = lp[0] - base[0], lp[1] - base[1], lp[2] - base[2]
        m = math.sqrt(dx * dx + dy * dy + dz * dz)
        self.gate_magnitude_n = m
        if m > self._peak_n:
            self._peak_n = m
        cfg = self.config
        if not self._gate:
            if not self.in_contact and m < self._off_n + cfg.motion_off_share * self.explained_n:
                b = self._a_base
                base[0] += b * dx
                base[1] += b * dy
                base[2] += b * dz
                if self._c == 6:
                    bt, tq = self._base_torque, self._torque
                    bt[0] += b * (tq[0] - bt[0])
                    bt[1] += b * (tq[1] - bt[1])
                    bt[2] += b * (tq[2] - bt[2])
                self._noise_ms += self._a_noise * (m * m - self._noise_ms)
                rms = math.sqrt(self._noise_ms)
                self._on_n = max(cfg.contact_on_n, cfg.noise_k_on * rms)
                self._off_n = max(cfg.contact_off_n, cfg.noise_k_off * rms)
            on_n = self._on_n + self.explained_n  # a moving arm: above what the motion explains
            self._above = self._above + 1 if m > on_n else 0
            if self._above >= cfg.gate_on_samples:
                self._gate, self._below, self._gate_off_since = True, 0, None
                return True
        else:
            off_n = self._off_n + cfg.motion_off_share * self.explained_n
            self._below = self._below + 1 if m < off_n else 0
            if self._below >= self._off_hold:
                self._gate, self._above, self._gate_off_since = False, 0, t_s
        return False

    def _rezero(self, t_s: float) -> None:
        """Take the mean of the last ``rezero_s`` of samples as the no-contact baseline.

        Not the gate's low-passed force (4 ms): a tap's ringing swings it by newtons from one
        sample to the next, and a baseline taken from one instant of it is that far off the
        force at rest. The gate then never closed and the network, reading the offset as a
        steady touch, never said no contact: one subject's recording went deaf for its last
        36 s (every later tap, grab and slip missed). The network has seen no contact for
        ``stale_s`` (or vetoed a contact for ``pending_max_s``) before a re-zero, so these
        samples are at rest; noise and ringing average out.
        """
        n = min(self._n, self._w, self._rezero_samples)
        i = self._idx
        recent = (
            self._buf[i - n : i] if n <= i else np.concatenate((self._buf[i - n :], self._buf[:i]))
        )
        mean = recent.astype(np.float64).mean(axis=0).tolist()
        self._base = mean[:3]
        self._base_torque = mean[3:6] if self._c == 6 else list(self._torque)
        self._gate, self._above, self._gate_off_since = False, 0, t_s

    def _classify(self, t_s: float, scheduled: bool = True) -> None:
        # The network sees the contact force: the window minus the gate's no-contact baseline.
        base = self._base + self._base_torque if self._c == 6 else self._base
        base32 = np.asarray(base, dtype=np.float32)
        i, window = self._idx, self._window
        np.subtract(self._buf[i:], base32, out=window[: self._w - i])
        np.subtract(self._buf[:i], base32, out=window[self._w - i :])
        if self._predict_window is not None:
            p = self._predict_window(window)
        else:
            p = np.asarray(self.model.predict_proba(window[np.newaxis]), dtype=np.float64)[0]
        self.last_probabilities = p
        if scheduled:
            self.last_window_t_s = t_s
            self.n_windows += 1

    # -- the event logic ---------------------------------------------------------------------------

    def _event(self, t_s: float, kind: str, g: Gesture, p: float, rev: bool) -> GestureEvent:
        return GestureEvent(t_s, kind, g, float(p), rev)  # type: ignore[arg-type]

    def _contact_confidence(self, g: Gesture) -> float:
        p = self.last_probabilities
        contact = 1.0 - p[_IDX[Gesture.NO_CONTACT]]
        return float(p[_IDX[g]] / contact) if contact > 1e-9 else 0.0

    def _open(self, t_s: float, g: Gesture) -> GestureEvent:
        self.current = g
        self._peak_n = self.gate_magnitude_n
        self._pending_t = None
        self._opened_by_net = not self._gate
        self._contact_t0 = t_s
        self._ev_fresh = True
        self._streak_gesture, self._streak = None, 0
        if not self._gate:
            self._gate_off_since = t_s
        return self._event(t_s, "onset", g, self._contact_confidence(g), False)

    def _close(self, t_s: float) -> GestureEvent:
        g = self.current
        self._stale_since = None
        self.current = Gesture.NO_CONTACT
        self._streak_gesture, self._streak, self._net_streak = None, 0, 0
        return self._event(t_s, "offset", g, float(self.last_probabilities[_IDX[g]]), False)

    def _revise(self, t_s: float, g: Gesture, events: list[GestureEvent]) -> None:
        old = self.current
        p = self.last_probabilities
        events.append(self._event(t_s, "offset", old, p[_IDX[old]], True))
        events.append(self._event(t_s, "onset", g, self._contact_confidence(g), True))
        self.current = g
        self._streak_gesture, self._streak = None, 0

    def _update_evidence(self, p: np.ndarray) -> np.ndarray:
        """Return the smoothed shares of touch, grab and slip (:data:`_SUSTAINED` order) among
        the three, after folding in ``p``; a fresh contact starts from ``p``'s shares."""
        q = p[_SUSTAINED_IDX]
        q = q / max(float(q.sum()), 1e-9)
        if self._ev_fresh:
            self._ev, self._ev_fresh = q, False
        else:
            self._ev = self._ev + self._a_ev * (q - self._ev)
        return self._ev

    def _decide(self, t_s: float, events: list[GestureEvent]) -> None:
        cfg, p = self.config, self.last_probabilities
        best = max(_SUSTAINED, key=lambda g: p[_IDX[g]])
        if self._pending_t is not None:
            # The gate saw a contact: the first guess once the network has seen a little of it.
            age_s = t_s - self._pending_t
            if p[_IDX[Gesture.NO_CONTACT]] < cfg.veto_p:
                events.append(self._open(t_s, max(_CONTACT_KINDS, key=lambda g: p[_IDX[g]])))
            elif not self._gate:
                self._pending_t = None  # a spike the network did not believe
            elif age_s >= cfg.pending_max_s:
                self._pending_t = None  # a step of the baseline, not a contact: re-zero
                self._rezero(t_s)
            return
        if not self.in_contact:
            # A contact the gate did not see (net force cancelled): the network alone opens it.
            contact_p = 1.0 - p[_IDX[Gesture.NO_CONTACT]]
            # On a moving arm only above what the motion explains: its residual is what the
            # network takes for a grab whose finger forces cancel.
            full = self._n >= self._w and self.gate_magnitude_n >= self.explained_n
            self._net_streak = self._net_streak + 1 if full and contact_p >= cfg.net_onset_p else 0
            if self._net_streak >= cfg.net_onset_hops:
                self._net_streak = 0
                events.append(self._open(t_s, best))
            return
        p_nc = p[_IDX[Gesture.NO_CONTACT]]
        if self._gate:
            # A gate held on by a moved baseline while the network sees nothing: re-zero.
            if p_nc < cfg.stale_p:
                self._stale_since = None
            elif self._stale_since is None:
                self._stale_since = t_s
            if self._stale_since is not None and t_s - self._stale_since >= cfg.stale_s:
                events.append(self._close(t_s))
                self._rezero(t_s)
                return
        else:
            self._stale_since = None
            off_s = t_s - (self._gate_off_since if self._gate_off_since is not None else t_s)
            stuck = not self._opened_by_net and off_s >= cfg.max_gate_off_s
            if p_nc >= cfg.net_release_p or stuck:
                events.append(self._close(t_s))
                return
        age_s = t_s - self._contact_t0
        ev = self._update_evidence(p)
        if self.current is Gesture.TAP:
            if best is self._streak_gesture and p[_IDX[best]] >= cfg.revise_p:
                self._streak += 1
            else:
                self._streak_gesture = best
                self._streak = 1 if p[_IDX[best]] >= cfg.revise_p else 0
            tap_like = p[_IDX[Gesture.TAP]] + p[_IDX[Gesture.NO_CONTACT]]
            outlasted = age_s >= cfg.tap_max_s and self._gate and tap_like < 0.5
            if self._streak >= cfg.revise_hops or outlasted:
                self._revise(t_s, best, events)
            return
        releasing = self.gate_magnitude_n < cfg.release_fraction * self._peak_n
        k_best = int(np.argmax(ev))
        best = _SUSTAINED[k_best]
        margin = ev[k_best] - ev[_SUSTAINED.index(self.current)]
        if best is not self.current and margin >= cfg.switch_margin and not releasing:
            self._streak = self._streak + 1 if best is self._streak_gesture else 1
            self._streak_gesture = best
            if self._streak >= cfg.switch_hops:
                self._revise(t_s, best, events)
        else:
            self._streak_gesture, self._streak = None, 0
