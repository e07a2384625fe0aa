"""The detector on a moving arm: false onsets with nobody touching, and touches during motion.

Each seed records one transport (home to the shipped scenarios' handover pose) and one
retreat of the simulated UR5e carrying a 1 kg object, through the loop's compensation
(:func:`handover.moving_arm.record_moving_arm`; ``errors = "realistic"`` unless
``--errors ideal``), and runs the shipped detector over it twice: with the motion state
(what the loop hands it) and with forces only (what ``handover classify`` gets from a CSV of
forces). Printed:

- **nobody touching** (seeds ``0 .. --seeds - 1``): onsets per 10 minutes of motion (every
  onset of the recording, its rests included, over its seconds of motion), the share of the
  detector's 20 ms hops during motion at which its current gesture is no contact, and, for
  forces only, the contacts held for more than 2 s;
- **people touching** (seeds ``1000 + ...``): one gesture from perception's touch generator
  (a random person, the end effector's surface) during the transport and one during the
  retreat, cycling tap, touch, grab, slip, bump: per gesture the share with an onset naming
  it within 1 s of its labelled start (a bump counts as a touch), the contact onset latency
  (labelled start to the first onset of any gesture; median and p95), and for bumps the
  time from the true contact force crossing 8 N to the chart's bump event
  (:class:`behaviors.bump_rule.BumpRule` on the detector's onsets and the compensated force).

``--residual-scale`` multiplies the hose swing's mass (the slow residual) and
``--vibration-scale`` the vibration's amplitude: the "where it breaks" sweep
(``--sweep``) runs the nobody-touching and touching sets at several scales and writes
docs/moving_arm_breaks.png.

Run: ``.venv/bin/python benchmarks/bench_moving_detector.py [--seeds 200] [--workers 2]``
"""

from __future__ import annotations

import argparse
import math
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from typing import Any

import numpy as np

from behaviors.bump_rule import BumpRule
from handover.moving_arm import AppliedTouch, MovingArmRecording, record_moving_arm
from handover.world.sim_params import load_sim_params
from perception.detector import GestureDetector
from perception.gestures import Gesture
from perception.touch import END_EFFECTOR, draw_subject, synthesize
from perception.touch.touch import HoldStyle, TouchParams, touch

HANDOVER_M = (0.45, -0.35, 0.35)  # the shipped scenarios' handover pose
GESTURES = ("tap", "touch", "grab", "slip", "bump")
BUMP_N = 8.0
HOP = 10  # samples per 20 ms hop
#: Where the motions run in the recording [s]: the transport from 0.5 s, the retreat after.
TRANSPORT_TOUCH_S = (0.7, 2.2)
RETREAT_TOUCH_S = (4.2, 5.6)


def sim_params(errors: str, residual_scale: float, vibration_scale: float) -> Any:
    params = load_sim_params()
    params = replace(params, sensor=replace(params.sensor, errors=errors))
    r = params.error_ranges
    ranges = replace(
        r,
        swing_kg=(r.swing_kg[0] * residual_scale, r.swing_kg[1] * residual_scale),
        vibration_n_per_m_s2=(
            r.vibration_n_per_m_s2[0] * vibration_scale,
            r.vibration_n_per_m_s2[1] * vibration_scale,
        ),
    )
    return replace(params, error_ranges=ranges)


def draw_touch(kind: str, rng: np.random.Generator, start_s: float) -> AppliedTouch:
    """One contact of ``kind`` by a random person, from ``start_s``."""
    if kind == "bump":
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        params = TouchParams(
            force_n=float(rng.uniform(10.0, 20.0)),
            duration_s=float(rng.uniform(0.1, 0.4)),
            direction=(float(direction[0]), float(direction[1]), float(direction[2])),
            point_m=(0.0, 0.0, 0.16),
            style=HoldStyle(rise_s=0.05, release_s=0.05),
        )
        return AppliedTouch(start_s, touch(params, rng), "bump")
    subject = draw_subject(int(rng.integers(10_000)), rng)
    trace = synthesize(subject.draw(Gesture(kind), rng, END_EFFECTOR), rng)
    return AppliedTouch(start_s, trace, kind)


def run_detector(
    detector: GestureDetector, rec: MovingArmRecording, with_motion: bool
) -> dict[str, Any]:
    """Onsets (time, gesture), the bump events, the no-contact share of the moving hops and
    the contacts held over 2 s, for one pass over ``rec``."""
    detector.reset(baseline_n=(0.0, 0.0, 0.0))
    bump = BumpRule(BUMP_N)
    onsets: list[tuple[float, str]] = []
    bumps: list[float] = []
    nc_hops = hops = long_contacts = 0
    contact_since: float | None = None
    wrench = rec.wrench_contact_sensor[:, :3]
    force_norm = np.linalg.norm(wrench, axis=1).tolist()
    motion = rec.motion
    moving = rec.moving.tolist()
    for i, t in enumerate(rec.t_s.tolist()):
        events = detector.push(t, wrench[i], motion[i] if with_motion else None)
        explained = detector.explained_n
        send = False
        for e in events:
            if e.kind == "onset":
                onsets.append((t, e.gesture.value))
                if not e.revision and bump.onset(force_norm[i], explained):
                    send = True
        if bump.step(force_norm[i], detector.in_contact, explained) or send:
            bumps.append(t)
        if moving[i] and i % HOP == 0:
            hops += 1
            nc_hops += detector.current is Gesture.NO_CONTACT
        if detector.in_contact:
            contact_since = t if contact_since is None else contact_since
            if t - contact_since > 2.0:
                long_contacts += 1
                contact_since = math.inf
        else:
            contact_since = None
    return {
        "onsets": onsets,
        "bumps": bumps,
        "nc_hops": nc_hops,
        "hops": hops,
        "long_contacts": long_contacts,
    }


def slow_rms_n(rec: MovingArmRecording) -> float:
    """The compensated force's slow residual during motion [N]: RMS per axis (mean of the
    three) in 0.2-2.5 Hz (zero-phase Butterworth), as a real arm's figure is quoted."""
    from scipy import signal

    b, a = signal.butter(2, (0.2, 2.5), btype="band", fs=500.0)
    f = rec.wrench_contact_sensor[:, :3]
    slow = signal.filtfilt(b, a, f - f.mean(axis=0), axis=0)[rec.moving]
    return float(np.sqrt(np.mean(slow**2, axis=0)).mean())


def quiet_job(args: tuple[int, str, float, float]) -> dict[str, Any]:
    seed, errors, rs, vs = args
    rec = record_moving_arm(seed, HANDOVER_M, sim_params(errors, rs, vs))
    detector = GestureDetector.default()
    out: dict[str, Any] = {"moving_s": rec.moving_s, "slow_rms": slow_rms_n(rec)}
    out["motion"] = run_detector(detector, rec, True)
    out["forces"] = run_detector(detector, rec, False)
    return out


def touch_job(args: tuple[int, str, float, float]) -> dict[str, Any]:
    seed, errors, rs, vs = args
    rng = np.random.default_rng([seed, 2712])
    first = GESTURES[(2 * seed) % len(GESTURES)]
    second = GESTURES[(2 * seed + 1) % len(GESTURES)]
    a = draw_touch(first, rng, float(rng.uniform(*TRANSPORT_TOUCH_S)))
    b = draw_touch(second, rng, float(rng.uniform(*RETREAT_TOUCH_S)))
    touches = (a,) if a.start_s + a.trace.offset_s + 0.5 > b.start_s else (a, b)
    rec = record_moving_arm(seed, HANDOVER_M, sim_params(errors, rs, vs), touches=touches)
    detector = GestureDetector.default()
    return {
        "touches": score_touches(rec, run_detector(detector, rec, True)),
        "forces": score_touches(rec, run_detector(detector, rec, False)),
    }


def score_touches(rec: MovingArmRecording, result: dict[str, Any]) -> list[dict[str, Any]]:
    """Per applied touch: right gesture named within 1 s, contact onset latency [s], and for
    a bump the delay from the true force crossing 8 N to the bump event [s]."""
    true_norm = np.linalg.norm(rec.contact_true_sensor_n, axis=1)
    scored = []
    for kind, onset_s, offset_s in rec.touches:
        window = [(t, g) for t, g in result["onsets"] if onset_s - 0.02 <= t <= offset_s + 0.5]
        named = "touch" if kind == "bump" else kind
        right = any(g == named and t <= onset_s + 1.0 for t, g in window)
        latency = window[0][0] - onset_s if window else math.inf
        bump_latency = None
        if kind == "bump":
            cross = np.flatnonzero((true_norm >= BUMP_N) & (rec.t_s >= onset_s - 0.01))
            if cross.size:
                t_cross = float(rec.t_s[cross[0]])
                later = [t for t in result["bumps"] if t >= onset_s - 0.02]
                bump_latency = later[0] - t_cross if later else math.inf
        scored.append(
            {"kind": kind, "right": right, "latency": latency, "bump_latency": bump_latency}
        )
    return scored


def pct(values: list[float], q: float) -> float:
    """The q-th percentile (nearest rank: a never-found touch counts as infinitely late)."""
    return float(np.percentile(values, q, method="inverted_cdf")) if values else math.nan


def quiet_figures(results: list[dict[str, Any]], key: str) -> dict[str, float]:
    moving_s = sum(r["moving_s"] for r in results)
    onsets = sum(len(r[key]["onsets"]) for r in results)  # every onset event, revisions too
    hops = sum(r[key]["hops"] for r in results)
    nc = sum(r[key]["nc_hops"] for r in results)
    return {
        "moving_min": moving_s / 60.0,
        "onsets": onsets,
        "onsets_per_10min": onsets / moving_s * 600.0,
        "no_contact_share": nc / max(hops, 1),
        "long_contacts": sum(r[key]["long_contacts"] for r in results),
    }


def touch_figures(
    results: list[dict[str, Any]], key: str = "touches"
) -> dict[str, dict[str, float]]:
    rows = [t for r in results for t in r[key]]
    out: dict[str, dict[str, float]] = {}
    for kind in GESTURES:
        mine = [t for t in rows if t["kind"] == kind]
        lat = [t["latency"] for t in mine]
        fig = {
            "n": len(mine),
            "recall": sum(t["right"] for t in mine) / max(len(mine), 1),
            "found": sum(math.isfinite(x) for x in lat) / max(len(mine), 1),
            "latency_p50_ms": 1000 * pct(lat, 50),
            "latency_p95_ms": 1000 * pct(lat, 95),
        }
        if kind == "bump":
            bl = [t["bump_latency"] for t in mine if t["bump_latency"] is not None]
            fig["bump_p50_ms"] = 1000 * pct(bl, 50)
            fig["bump_max_ms"] = 1000 * max(bl) if bl else math.nan
        out[kind] = fig
    lat_all = [t["latency"] for t in rows]
    out["all"] = {
        "n": len(rows),
        "latency_p50_ms": 1000 * pct(lat_all, 50),
        "latency_p95_ms": 1000 * pct(lat_all, 95),
    }
    return out


def run_set(
    pool: ProcessPoolExecutor,
    seeds: int,
    errors: str,
    rs: float,
    vs: float,
    touches: bool,
    quiet_too: bool = True,
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    quiet = []
    if quiet_too:
        jobs = [(s, errors, rs, vs) for s in range(seeds)]
        quiet = list(pool.map(quiet_job, jobs, chunksize=2))
    touched: list[dict[str, Any]] = []
    if touches:
        jobs = [(1000 + s, errors, rs, vs) for s in range(seeds)]
        touched = list(pool.map(touch_job, jobs, chunksize=2))
    return quiet, touched


def print_figures(quiet: list[dict[str, Any]], touched: list[dict[str, Any]]) -> None:
    for key, name in (("motion", "with motion state"), ("forces", "forces only")):
        if not quiet:
            break
        q = quiet_figures(quiet, key)
        print(
            f"nobody touching, {name}: {q['onsets']} onsets in {q['moving_min']:.1f} min of "
            f"motion = {q['onsets_per_10min']:.2f} per 10 min; no contact on "
            f"{100 * q['no_contact_share']:.2f} % of moving hops; contacts held > 2 s: "
            f"{q['long_contacts']}"
        )
    for key, name in (("touches", "with motion state"), ("forces", "forces only")):
        if not touched:
            break
        print(f"people touching the moving arm, {name}:")
        figs = touch_figures(touched, key)
        for kind in GESTURES:
            f = figs[kind]
            extra = (
                f"; force 8 N -> bump event p50 {f['bump_p50_ms']:.0f} ms, max "
                f"{f['bump_max_ms']:.0f} ms"
                if kind == "bump"
                else ""
            )
            print(
                f"  {kind:5s} n={f['n']:3d}: right gesture within 1 s {100 * f['recall']:.1f} %, "
                f"any onset {100 * f['found']:.1f} %, contact onset p50 "
                f"{f['latency_p50_ms']:.0f} ms, p95 {f['latency_p95_ms']:.0f} ms{extra}"
            )
        a = figs["all"]
        print(
            f"  all   n={a['n']:3d}: contact onset p50 {a['latency_p50_ms']:.0f} ms, "
            f"p95 {a['latency_p95_ms']:.0f} ms"
        )


def sweep(pool: ProcessPoolExecutor, seeds: int, out: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    residual_scales = (0.0, 1.0, 2.0, 3.0, 6.0)  # swing_kg stays within its 2 kg bound
    vibration_scales = (0.0, 1.0, 5.0, 20.0)
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5))
    for col, (label, scales) in enumerate(
        (("residual", residual_scales), ("vibration", vibration_scales))
    ):
        xs, onsets, forces_onsets, recalls = [], [], [], {g: [] for g in GESTURES[:4]}
        for scale in scales:
            rs, vs = (scale, 1.0) if label == "residual" else (1.0, scale)
            quiet, touched = run_set(pool, seeds, "realistic", rs, vs, True)
            rms = float(np.mean([r["slow_rms"] for r in quiet]))
            q, qf = quiet_figures(quiet, "motion"), quiet_figures(quiet, "forces")
            t = touch_figures(touched)
            xs.append(rms if label == "residual" else vs)
            onsets.append(q["onsets_per_10min"])
            forces_onsets.append(qf["onsets_per_10min"])
            for g in recalls:
                recalls[g].append(100 * t[g]["recall"])
            print(
                f"{label} x{scale}: slow residual {rms:.2f} N RMS; onsets/10 min "
                f"{q['onsets_per_10min']:.1f} (forces only {qf['onsets_per_10min']:.1f}); "
                + ", ".join(f"{g} {recalls[g][-1]:.0f} %" for g in recalls),
                flush=True,
            )
        xlabel = (
            "slow residual during motion, RMS per axis 0.2-2.5 Hz [N]"
            if label == "residual"
            else "vibration amplitude, x the error model's range"
        )
        ax = axes[0][col]
        ax.plot(xs, onsets, "o-", label="with motion state")
        ax.plot(xs, forces_onsets, "s--", label="forces only")
        ax.axhline(1.0, color="grey", lw=0.8, ls=":")
        ax.set_ylabel("onsets per 10 min of motion, nobody touching")
        ax.set_xlabel(xlabel)
        ax.set_yscale("symlog", linthresh=1.0)
        ax.legend()
        ax = axes[1][col]
        for g, values in recalls.items():
            ax.plot(xs, values, "o-", label=g)
        ax.set_ylabel("right gesture within 1 s [%]")
        ax.set_xlabel(xlabel)
        ax.set_ylim(0, 100)
        ax.legend()
    fig.suptitle(f"The detector on a moving arm: where it breaks ({seeds} seeds per point)")
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    print(f"wrote {out}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=200)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--errors", default="realistic", choices=("realistic", "ideal"))
    parser.add_argument("--residual-scale", type=float, default=1.0)
    parser.add_argument("--vibration-scale", type=float, default=1.0)
    parser.add_argument("--no-touches", action="store_true")
    parser.add_argument("--no-quiet", action="store_true", help="only the touching set")
    parser.add_argument("--sweep", metavar="PNG", help="the where-it-breaks sweep, to PNG")
    args = parser.parse_args()
    start = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        if args.sweep:
            sweep(pool, args.seeds, args.sweep)
            return
        quiet, touched = run_set(
            pool,
            args.seeds,
            args.errors,
            args.residual_scale,
            args.vibration_scale,
            not args.no_touches,
            not args.no_quiet,
        )
    print(
        f"moving arm, errors = {args.errors!r}, residual x{args.residual_scale}, vibration "
        f"x{args.vibration_scale}, {args.seeds} seeds; {time.strftime('%Y-%m-%d')}, "
        f"{time.perf_counter() - start:.0f} s"
    )
    print_figures(quiet, touched)


if __name__ == "__main__":
    main()
