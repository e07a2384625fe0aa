"""One rule for user errors: a bad file, field, flag, output place, CSV row, MCAP chunk or
model file is one line on stderr naming it (and the field or line, the value, what was
expected), exit code 2, before anything runs. One row per input, as a user gives it."""

from __future__ import annotations

import json
import random
import re
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from handover.cli import main
from handover.config import SIM_CONFIGS
from handover.episode import EpisodeOptions, run_episode
from handover.world.scenario import load_scenario

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "perception"))

from state_file_craft import TensorSpec, state_file_bytes  # noqa: E402

COOPERATIVE = (SIM_CONFIGS / "scenarios" / "cooperative.toml").read_text()
CONTROLLER = (SIM_CONFIGS / "controller.toml").read_text()


def _scenario(tmp: Path, old: str = "", new: str = "", extra: str = "") -> str:
    text = COOPERATIVE.replace(old, new) if old else COOPERATIVE
    assert not old or old in COOPERATIVE
    path = tmp / "scenario.toml"
    path.write_text(text + extra)
    return str(path)


def _controller(tmp: Path, old: str, new: str) -> str:
    assert old in CONTROLLER
    path = tmp / "controller.toml"
    path.write_text(CONTROLLER.replace(old, new))
    return str(path)


def _file(tmp: Path, name: str, data: bytes) -> str:
    path = tmp / name
    path.write_bytes(data)
    return str(path)


def _csv(tmp: Path, rows: list[str], name: str = "rec.csv") -> str:
    return _file(tmp, name, ("t,fx,fy,fz\n" + "\n".join(rows) + "\n").encode())


def _steady(n: int = 1000) -> list[str]:
    return [f"{i / 500:.4f},0.1,0.0,0.0" for i in range(n)]


def _with(rows: list[str], i: int, row: str) -> list[str]:
    rows = list(rows)
    rows[i] = row
    return rows


def _jump(rows: list[str], at: int, t_s: float) -> list[str]:
    return rows[:at] + [f"{t_s + k / 500},0.1,0.0,0.0" for k in range(len(rows) - at)]


_GRAB = 'gesture = "grab"\nforce_n = 8.0'
_FAULT = '\n[[faults]]\nat_s = 1.0\nkind = "spike"\nduration_s = 0.05\nmagnitude = {}\n'

#: (id, builder of the argv in a temporary folder, what the one line must say)
Row = tuple[str, Callable[[Path], list[str]], str]
ROWS: list[Row] = [
    # -- files: scenario and controller configuration
    (
        "scenario-missing",
        lambda t: ["demo", "--scenario", str(t / "no.toml")],
        "no such scenario file",
    ),
    (
        "scenario-folder",
        lambda t: ["demo", "--scenario", _mkdir(t / "d.toml")],
        "d.toml: .*is a folder",
    ),
    (
        "scenario-binary",
        lambda t: ["demo", "--scenario", _file(t, "b.toml", bytes(range(128, 256)) * 3)],
        r"b.toml: \(line 1\): not UTF-8 text \(byte 0x80",
    ),
    (
        "scenario-latin1",
        lambda t: [
            "demo",
            "--scenario",
            _file(t, "l.toml", 'name = "caf\xe9"\n'.encode("latin-1")),
        ],
        r"l.toml: \(line 1\): not UTF-8 text \(byte 0xe9 at offset 11\)",
    ),
    (
        "scenario-syntax",
        lambda t: ["demo", "--scenario", _scenario(t, extra="\nmass_kg = = 1\n")],
        r"scenario.toml: \(syntax\): .*line",
    ),
    (
        "scenario-unknown-field",
        lambda t: ["demo", "--scenario", _scenario(t, "mass_kg = 0.5", "mass_kg = 0.5\nmas = 1")],
        r"scenario.toml: payload.mas: unknown field",
    ),
    (
        "scenario-missing-field",
        lambda t: ["demo", "--scenario", _scenario(t, "seed = 1\n", "")],
        r"scenario.toml: seed: missing required field",
    ),
    (
        "scenario-wrong-type",
        lambda t: ["demo", "--scenario", _scenario(t, "mass_kg = 0.5", 'mass_kg = "heavy"')],
        r"scenario.toml: payload.mass_kg: expected a number, got string 'heavy'",
    ),
    (
        "com-nan",
        lambda t: ["demo", "--scenario", _scenario(t, "com_m = [0.0,", "com_m = [nan,")],
        r"scenario.toml: payload.com_m\[0\]: expected a finite number, got nan",
    ),
    (
        "orientation-nan",
        lambda t: [
            "demo",
            "--scenario",
            _scenario(
                t,
                "position_m = [0.45, -0.35, 0.35]",
                "position_m = [0.45, -0.35, 0.35]\norientation_rpy = [nan, 0.0, 0.0]",
            ),
        ],
        r"scenario.toml: handover.orientation_rpy\[0\]: expected a finite number, got nan",
    ),
    (
        "point-nan",
        lambda t: [
            "demo",
            "--scenario",
            _scenario(t, _GRAB, _GRAB + "\npoint_m = [nan, 0.0, 0.0]"),
        ],
        r"scenario.toml: taker.actions\[0\].point_m\[0\]: expected a finite number, got nan",
    ),
    (
        "point-1e6",
        lambda t: [
            "demo",
            "--scenario",
            _scenario(t, _GRAB, _GRAB + "\npoint_m = [1e6, 0.0, 0.0]"),
        ],
        r"scenario.toml: taker.actions\[0\].point_m: each coordinate must be within 0.3 m "
        r"\(got \(1000000.0, 0.0, 0.0\)\)",
    ),
    (
        "position-on-the-axis",
        lambda t: ["demo", "--scenario", _scenario(t, "[0.45, -0.35, 0.35]", "[0.0, 0.0, 0.5]")],
        r"scenario.toml: handover.position_m: expected a position off the base's vertical",
    ),
    (
        "position-near-the-axis",
        lambda t: ["demo", "--scenario", _scenario(t, "[0.45, -0.35, 0.35]", "[0.05, 0.0, 0.5]")],
        r"scenario.toml: handover.position_m: 0.050 m from the base's vertical axis, expected at",
    ),
    (
        "position-unreachable",
        lambda t: [
            "demo",
            "--scenario",
            _scenario(
                t,
                "position_m = [0.45, -0.35, 0.35]",
                "position_m = [0.364, 0.535, -0.329]\norientation_rpy = [0.0, -0.45, 0.72]",
            ),
        ],
        r"scenario.toml: handover.position_m: not reachable by the UR5e's flange",
    ),
    (
        "fault-magnitude-1e300",
        lambda t: ["demo", "--scenario", _scenario(t, extra=_FAULT.format("1e300"))],
        r"scenario.toml: faults\[0\].magnitude: expected at most 500 N either way .*got 1e\+300",
    ),
    (
        "fault-time-inf",
        lambda t: [
            "demo",
            "--scenario",
            _scenario(t, extra=_FAULT.format("1.0").replace("at_s = 1.0", "at_s = inf")),
        ],
        r"scenario.toml: faults\[0\].at_s: expected a finite number, got inf",
    ),
    (
        "force-limit-1e9",
        lambda t: [
            "demo",
            "--config",
            _controller(t, "force_limit_n = 40.0", "force_limit_n = 1e9"),
        ],
        r"controller.toml: safety.force_limit_n: expected at most 86.6 N .*got 1000000000.0",
    ),
    (
        "config-nan",
        lambda t: ["demo", "--config", _controller(t, "dwell_s = 0.02", "dwell_s = nan")],
        r"controller.toml: gate.dwell_s: expected a finite number, got nan",
    ),
    (
        "config-binary",
        lambda t: ["demo", "--config", _file(t, "c.toml", b"\xff\xfe\x00garbage")],
        r"c.toml: \(line 1\): not UTF-8 text",
    ),
    (
        "config-folder",
        lambda t: ["demo", "--config", _mkdir(t / "cfg")],
        r"cfg: \(file\): is a folder",
    ),
    # -- flags and output places
    (
        "seed-negative",
        lambda t: ["demo", "--seed", "-1"],
        r"argument --seed: -1: expected an integer 0",
    ),
    ("seed-text", lambda t: ["sim-check", "--seed", "abc"], r"argument --seed: 'abc': expected an"),
    (
        "out-is-a-file",
        lambda t: ["demo", "--out", _file(t, "f", b"x")],
        r"--out .*/f: exists and is not a folder",
    ),
    (
        "out-unwritable",
        lambda t: ["demo", "--out", "/proc/no/run"],
        r"--out /proc/no/run: cannot write there",
    ),
    (
        "out-under-a-file",
        lambda t: ["tune", "--out", _file(t, "g", b"x") + "/run"],
        r"--out .*/g/run: .*/g exists and is not a folder",
    ),
    (
        "dataset-out-file",
        lambda t: ["dataset", "--out", _file(t, "h", b"x")],
        r"--out .*h: exists and",
    ),
    (
        "compare-out-file",
        lambda t: ["compare", "--out", _file(t, "i", b"x")],
        r"--out .*i: exists and",
    ),
    (
        "calibrate-out-folder",
        lambda t: ["calibrate", "--out", _mkdir(t / "o")],
        r"--out .*o: is a folder",
    ),
    (
        "train-out-no-folder",
        lambda t: ["train", "--out", str(t / "none" / "m.pt")],
        r"--out .*m.pt: folder .*none does not exist",
    ),
    (
        "classify-input-missing",
        lambda t: ["classify", "--input", str(t / "x.csv")],
        r"--input .*: no such file",
    ),
    (
        "classify-input-folder",
        lambda t: ["classify", "--input", _mkdir(t / "x")],
        r"--input .*: is a folder",
    ),
    (
        "classify-input-latin1",
        lambda t: ["classify", "--input", _file(t, "l.csv", b"t,fx,fy,fz\n0,0,0,0\xe9\n")],
        r"l.csv: not a UTF-8 text file \(byte offset 18\)",
    ),
    (
        "replay-folder",
        lambda t: ["replay", _mkdir(t / "log.mcap")],
        r"log.mcap: is a folder, expected an episode log",
    ),
    (
        "replay-not-mcap",
        lambda t: ["replay", _file(t, "e.mcap", b"t,fx,fy,fz\n")],
        r"e.mcap: not a readable episode MCAP \(no MCAP magic at its start\)",
    ),
    (
        "tune-episodes-zero",
        lambda t: ["tune", "--episodes", "0"],
        r"--episodes must be 1\.\.100000 \(got 0\)",
    ),
    (
        "tune-workers-many",
        lambda t: ["tune", "--workers", "100000"],
        r"--workers 100000: at most \d+ on this machine",
    ),
    # -- CSV rows
    (
        "csv-1e308",
        lambda t: ["classify", "--input", _csv(t, _with(_steady(), 500, "1.0,1e308,0,0"))],
        r"rec.csv, line 502, column 'fx': 1e\+308 N is past the physical bound of 10000 N",
    ),
    (
        "csv-time-jump-1e6",
        lambda t: ["classify", "--input", _csv(t, _jump(_steady(), 500, 1e6))],
        r"rec.csv, line 502, column 't': time jumps by 999999.* s \(from 0.998 to 1000000.0\)",
    ),
    (
        "csv-two-rows-1e6-apart",
        lambda t: ["classify", "--input", _csv(t, ["0,0,0,0", "1e6,0,0,0"])],
        r"rec.csv, column 't': sampled at 1e-06 Hz \(median step\), expected 50-20000 Hz",
    ),
    (
        "csv-time-1e300",
        lambda t: ["classify", "--input", _csv(t, ["0,0,0,0", "1e300,0,0,0"])],
        r"rec.csv, line 3, column 't': 1e\+300 s is past the physical bound of 1e\+10 s",
    ),
    (
        "csv-nan",
        lambda t: ["classify", "--input", _csv(t, _with(_steady(), 10, "0.02,nan,0,0"))],
        r"rec.csv, line 12, column 'fx': not finite: 'nan'",
    ),
    (
        "csv-text",
        lambda t: ["classify", "--input", _csv(t, _with(_steady(), 10, "0.02,high,0,0"))],
        r"rec.csv, line 12, column 'fx': not a number: 'high'",
    ),
    (
        "csv-time-back",
        lambda t: ["classify", "--input", _csv(t, _with(_steady(), 10, "0.001,0,0,0"))],
        r"rec.csv, line 12, column 't': time does not increase",
    ),
    (
        "csv-nul",
        lambda t: ["classify", "--input", _file(t, "n.csv", b"t,fx,fy,fz\n0,0\x00,0,0\n")],
        r"n.csv, line 2: not a text file \(a NUL byte\)",
    ),
    # -- model files
    (
        "model-negative-stride",
        lambda t: [
            "classify",
            "--input",
            _csv(t, _steady()),
            "--model",
            _file(
                t,
                "m.pt",
                state_file_bytes(
                    {"w": TensorSpec("0", (100, 100), (-1000, 1), 2999)},
                    {"0": np.zeros(3000, np.float32)},
                ),
            ),
        ],
        r"m.pt: not a readable model file \(a tensor's stride \(-1000, 1\)",
    ),
]


def _mkdir(path: Path) -> str:
    path.mkdir()
    return str(path)


@pytest.mark.parametrize(("argv_of", "expected"), [r[1:] for r in ROWS], ids=[r[0] for r in ROWS])
def test_a_bad_input_is_one_line_and_exit_2(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    argv_of: Callable[[Path], list[str]],
    expected: str,
) -> None:
    argv = argv_of(tmp_path)
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors (a flag's type)
        code = exc.code
    assert code == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert re.search(expected, lines[0]), lines[0]
    assert "Traceback" not in captured.err and captured.out == ""


# -- MCAP: an episode log a user damages, cuts or hands to classify ---------------------------
@pytest.fixture(scope="module")
def episode_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("episode")
    options = EpisodeOptions(out_dir=out, progress=False, plot=False)
    run_episode(load_scenario("cooperative"), options)
    return out / "episode.mcap"


def _damaged_chunk(log: Path, tmp: Path) -> Path:
    """The log with 16 bytes flipped in the middle of a chunk's compressed data."""
    data = bytearray(log.read_bytes())
    rng = random.Random(4)
    start = data.index(b"lz4", len(data) // 3) + 3 + 8 + 64  # inside that chunk's data
    for k in range(16):
        data[start + k] ^= rng.randrange(1, 256)
    bad = tmp / "damaged.mcap"
    bad.write_bytes(bytes(data))
    return bad


@pytest.mark.parametrize("command", ["replay", "classify"])
def test_a_damaged_chunk_is_one_line_naming_the_file(
    episode_log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], command: str
) -> None:
    bad = _damaged_chunk(episode_log, tmp_path)
    argv = ["replay", str(bad)] if command == "replay" else ["classify", "--input", str(bad)]
    assert main(argv) == 2
    line = capsys.readouterr().err.strip()
    assert "\n" not in line and str(bad) in line
    assert re.search(r"damaged|not a readable", line), line


def test_replay_of_a_log_cut_before_its_first_records_is_one_line(
    episode_log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(episode_log.read_bytes()[:12])
    assert main(["replay", str(cut)]) == 2
    assert "cut short before its first records" in capsys.readouterr().err


def test_classify_reads_the_demos_episode_log(
    episode_log: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["classify", "--input", str(episode_log), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    grabs = [e for e in result["events"] if e["gesture"] == "grab" and e["kind"] == "onset"]
    assert grabs and 4.5 < grabs[0]["t"] < 6.0  # the cooperative taker grabs at 4.7 s


def test_classify_json_is_strict_json_whatever_the_network_says(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # The largest force a recording may hold: the network's numbers stay JSON.
    rows = _with(_steady(), 500, "1.0,10000,-10000,10000")
    assert main(["classify", "--input", _csv(tmp_path, rows), "--json"]) == 0
    text = capsys.readouterr().out
    assert "NaN" not in text and "Infinity" not in text
    json.loads(text)
