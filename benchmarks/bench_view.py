"""The demo's cycle figures with and without the live viewer (``handover demo --view``).

Runs one scenario ``--repeat`` times each way, alternating (the machine's speed drifts over
tens of seconds), the episode written as the demo writes it (MCAP in the writer process and the
timeline). With the viewer: a real viewer process (viser) fed every 16th cycle, and a websocket
client connected to it that reads everything it sends, as a browser would (``--no-client``:
none; a real browser's rendering is the user's machine's load, not the loop's). Prints, per
mode, the median over the runs of the controller's compute per cycle on the thread's CPU
clock and the wall clock (p50, p99, max), the cycles over the budget (half the 2 ms period),
the real-time factor, and the frames the feed sent and dropped.

    .venv/bin/python benchmarks/bench_view.py [--scenario cooperative] [--repeat 3]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from behaviors.controller import ControllerOutputs
from handover.episode import EpisodeOptions, episode_metadata, load_controller_config, run_episode
from handover.record.cycle import CycleRecord
from handover.view.feed import ViewSetup
from handover.view.live import LiveViewer
from handover.world.scenario import Scenario, load_scenario

#: Half the 2 ms period: no cycle may take longer (architecture, principle 8) [us].
BUDGET_US = 1000.0

#: A websocket client that reads and discards what the viewer sends (a browser's traffic).
_CLIENT = """
import sys, viser
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect
with connect(sys.argv[1], subprotocols=["viser-v" + viser.__version__], max_size=None) as ws:
    ws.recv(); print("connected", flush=True)
    try:
        while True:
            ws.recv()
    except ConnectionClosed:
        pass
"""


class _OverBudget:
    """Counts the cycles whose compute exceeded the budget, by the wall clock and by the
    thread's CPU clock (an observer: it only reads)."""

    def __init__(self) -> None:
        self.wall = 0
        self.cpu = 0

    def __call__(self, record: CycleRecord, outputs: ControllerOutputs) -> bool:
        self.wall += record.compute_us > BUDGET_US
        self.cpu += record.compute_cpu_us > BUDGET_US
        return False


def _client(url: str) -> subprocess.Popen[str]:
    ws_url = url.replace("http://", "ws://")
    process = subprocess.Popen(
        [sys.executable, "-c", _CLIENT, ws_url], stdout=subprocess.PIPE, text=True
    )
    assert process.stdout is not None
    if process.stdout.readline().strip() != "connected":
        raise RuntimeError("the websocket client did not connect")
    return process


def _run(scenario: Scenario, out: Path, view: bool, client: bool) -> dict[str, Any]:
    over = _OverBudget()
    options = EpisodeOptions(out_dir=out, progress=False, observer=over)
    if not view:
        summary = run_episode(scenario, options)
        return {**summary, "over_wall": over.wall, "over_cpu": over.cpu, "sent": 0, "dropped": 0}
    config = load_controller_config(None)
    viewer = LiveViewer(ViewSetup.from_metadata(episode_metadata(scenario, config)), port=0)
    reader = _client(viewer.url) if client else None
    try:
        time.sleep(1.0)  # the client's first burst (the scene) is over before the episode
        options = EpisodeOptions(out_dir=out, progress=False, observer=over, viewer=viewer.feed)
        summary = run_episode(scenario, options)
        sent, dropped = viewer.feed.sent, viewer.feed.dropped
    finally:
        viewer.close()
        if reader is not None:
            reader.terminate()
            reader.wait()
    return {
        **summary,
        "over_wall": over.wall,
        "over_cpu": over.cpu,
        "sent": sent,
        "dropped": dropped,
    }


def _median(runs: list[dict[str, Any]], *keys: str) -> float:
    values = []
    for run in runs:
        value: Any = run
        for key in keys:
            value = value[key]
        values.append(float(value))
    return statistics.median(values)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="cooperative")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--no-client", action="store_true", help="no websocket client")
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    runs: dict[bool, list[dict[str, Any]]] = {False: [], True: []}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeat):
            for view in (False, True) if k % 2 == 0 else (True, False):
                out = Path(tmp) / f"{'view' if view else 'plain'}-{k}"
                runs[view].append(_run(scenario, out, view, not args.no_client))
    print(f"{args.scenario}, median of {args.repeat} runs each (cycle compute in us)")
    header = "mode            cpu p50  cpu p99  cpu max  wall p99  wall max  >1 ms cpu/wall"
    print(header + "    rtf  frames sent/dropped")
    for view, name in ((False, "without --view"), (True, "with --view")):
        r = runs[view]
        cpu = [_median(r, "cycle_cpu_us", p) for p in ("p50", "p99", "max")]
        wall = [_median(r, "cycle_time_us", p) for p in ("p99", "max")]
        print(
            f"{name:<15} {cpu[0]:7.1f}  {cpu[1]:7.1f}  {cpu[2]:7.1f}  "
            f"{wall[0]:8.1f}  {wall[1]:8.1f}  "
            f"{_median(r, 'over_cpu'):8.0f}/{_median(r, 'over_wall'):<5.0f}  "
            f"{_median(r, 'rtf'):5.2f}  "
            f"{_median(r, 'sent'):.0f}/{_median(r, 'dropped'):.0f}"
        )
    same = all(
        a[key] == b[key]
        for a, b in zip(runs[False], runs[True], strict=True)
        for key in ("outcome", "states", "events", "release_latency_s")
    )
    print(f"same outcome, states, events and latency with and without: {same}")


if __name__ == "__main__":
    main()
