"""``handover train``: train the streaming detector's model.

By default on the generated dataset (simulated subjects, the seed and sizes fixed), which
reproduces the model shipped in perception/models/default_detector.pt; with ``--data DIR`` on
a folder of labelled recordings (CSV ``t,fx,fy,fz[,tx,ty,tz],label`` with a label on every
sample, or the folder ``handover dataset`` writes), split by subject (or by file when the
folder has no manifest). ``--torques`` trains a model of force and torque (the detector then
needs the whole 6-vector wrench). Progress goes to stderr; the model file goes to ``--out``
(default ``detector.pt``) with a readable copy of its header beside it (``.json``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from handover.commands.checks import json_text, out_file, seed

NAME = "train"
HELP = "train the gesture detector's model (generated data, or --data DIR of labelled CSVs)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", type=Path, metavar="DIR", help="folder of labelled recordings")
    parser.add_argument(
        "--out", type=Path, default=Path("detector.pt"), metavar="PATH", help="model file to write"
    )
    parser.add_argument("--seed", type=seed, default=0, metavar="S", help="random seed (default 0)")
    parser.add_argument(
        "--epochs", type=int, metavar="N", help="training epochs (default: the shipped model's)"
    )
    parser.add_argument(
        "--windows",
        type=int,
        metavar="N",
        help="training windows per label (default: the shipped model's, 16000)",
    )
    parser.add_argument(
        "--torques",
        action="store_true",
        help="a model of force and torque (6 channels; the shipped model uses force only)",
    )
    parser.add_argument(
        "--moving-arm",
        type=int,
        default=0,
        metavar="N",
        help="add N recordings of the simulated arm moving (realistic errors, through the "
        "loop's compensation; nobody touching or one gesture each) to the training split "
        "(default 0: the shipped model's data)",
    )
    parser.add_argument("--json", action="store_true", help="print the model header as JSON")


def run(args: argparse.Namespace) -> int:
    import dataclasses

    from handover.errors import UserError
    from perception.dataset import load_dataset_dir
    from perception.models.detector_training import (
        DataConfig,
        TrainingConfig,
        held_out_subject_counts,
        subject_keys,
        train_on_generated,
        train_on_recordings,
    )

    if args.out.suffix != ".pt":
        raise UserError(f"--out {args.out}: a model file ends in .pt")
    out_file(args.out)
    if args.epochs is not None and not 1 <= args.epochs <= 1000:
        raise UserError(f"--epochs {args.epochs}: expected 1..1000")
    if args.windows is not None and not 10 <= args.windows <= 1_000_000:
        raise UserError(f"--windows {args.windows}: expected 10..1000000")

    def progress(message: str) -> None:
        sys.stderr.write(f"handover train: {message}\n")
        sys.stderr.flush()

    config = TrainingConfig(seed=args.seed, input_channels=6 if args.torques else 3)
    if args.epochs is not None:
        config = dataclasses.replace(config, epochs=args.epochs)
    if args.windows is not None:
        per_eval = max(10, args.windows // 6)
        config = dataclasses.replace(config, train_per_class=args.windows, eval_per_class=per_eval)
    if not 0 <= args.moving_arm <= 10_000:
        raise UserError(f"--moving-arm {args.moving_arm}: expected 0..10000")
    extra = []
    if args.moving_arm:
        from handover.moving_arm import training_recordings

        progress(f"recording {args.moving_arm} transports and retreats of the simulated arm")
        extra = training_recordings(args.moving_arm, args.seed)
    extra_source = {"moving_arm": args.moving_arm, "seeds": f"{args.seed} * 100000 + 50000 + i"}
    if args.data is None:
        model = train_on_generated(config, DataConfig(), progress, extra, extra_source)
    else:
        recordings = load_dataset_dir(args.data)
        progress(f"{len(recordings)} recordings from {args.data}")
        source: dict[str, object] = {"data": str(args.data), "files": [r.name for r in recordings]}
        test_subjects, val_subjects = held_out_subject_counts(len(set(subject_keys(recordings))))
        if extra:
            source["extra_train"] = extra_source
        model = train_on_recordings(
            recordings, config, test_subjects, val_subjects, source, progress, extra
        )
    model.save(args.out)
    args.out.with_suffix(".json").write_text(model.header.to_json() + "\n", encoding="utf-8")
    progress(f"wrote {args.out} and {args.out.with_suffix('.json')}")
    if args.json:
        sys.stdout.write(json_text(json.loads(model.header.to_json())))
    else:
        print(f"{args.out}: test accuracy {model.header.accuracy['test']:.3f}")
    return 0
