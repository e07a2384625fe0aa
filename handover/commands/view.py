"""``handover view``: an episode log in 3D in the browser, with a time slider."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

NAME = "view"
HELP = "play an episode log back in 3D in the browser (viser): arm, object, hand, forces"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "log",
        nargs="?",
        type=Path,
        default=None,
        metavar="LOG.mcap",
        help="an episode log (default: the newest runs/*/episode.mcap here)",
    )
    parser.add_argument(
        "--host", default="127.0.0.1", help="address to serve on (default 127.0.0.1)"
    )
    parser.add_argument(
        "--port", type=int, default=8080, help="port (default 8080; taken: the next free one)"
    )


def newest_log(root: Path = Path("runs")) -> Path | None:
    """The most recently written ``runs/*/episode.mcap``, if any."""
    logs = sorted(root.glob("*/episode.mcap"), key=lambda p: p.stat().st_mtime)
    return logs[-1] if logs else None


def run(args: argparse.Namespace) -> int:
    from handover.errors import UserError
    from handover.view.live import check_address, require_viser

    require_viser("handover view")
    check_address(args.host, args.port)
    path = args.log or newest_log()
    if path is None:
        raise UserError("no LOG.mcap given and no runs/*/episode.mcap here")
    from handover.record.reader import read_episode
    from handover.view.playback import LogPlayback
    from handover.view.server import Viewer

    playback = LogPlayback(read_episode(path))
    viewer = Viewer(args.host, args.port, playback.setup)
    sys.stderr.write(
        f"handover view: {path} ({playback.duration_s:.2f} s) at {viewer.url} (Ctrl-C to stop)\n"
    )
    sys.stderr.flush()
    try:
        viewer.play(playback)
    except KeyboardInterrupt:
        pass
    finally:
        viewer.close()
    return 0
