"""``handover compare``: the paper's comparison of 11 feature-set/classifier models, rerun.

Trains the decision tree and SVM on each of the manual, PCA, ICA, ae60 and ae100 feature sets
and the CNN on the raw force windows, on the generated dataset (``make_splits``) or on a folder
of labelled recordings (``--data DIR``, split by subject), then prints the test-accuracy table
laid out like the paper's and the confusion matrices of the best tree, the best SVM and the
network. ``--out DIR`` (default: a new folder under ``runs/``) receives ``comparison.md``,
``comparison.json``, ``confusion.png``, ``accuracy.png`` and the CNN's model file ``cnn.pt``.
Progress goes to stderr; ``--json`` prints exactly one JSON object on stdout.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from handover.commands.checks import json_text, out_folder, seed

NAME = "compare"
HELP = "train and test the paper's 11 gesture models (feature sets x classifiers) on one dataset"

_FEATURE_TITLES = {
    "manual": "Manual",
    "pca": "PCA",
    "ica": "ICA",
    "ae60": "Autoencoder 60",
    "ae100": "Autoencoder 100",
    "raw": "Force data",
}
_ALGO_TITLES = {"tree": "Decision Tree", "svm": "SVM", "cnn": "NN"}
MAX_SUBJECTS = 500


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--data", type=Path, metavar="DIR", help="folder of labelled recordings (default: generate)"
    )
    parser.add_argument(
        "--quick", action="store_true", help="smaller training budgets, same code (minutes)"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    parser.add_argument("--out", type=Path, metavar="DIR", help="output folder (default runs/...)")
    parser.add_argument("--seed", type=seed, default=0, metavar="S", help="random seed (default 0)")
    parser.add_argument(
        "--subjects",
        type=int,
        default=24,
        metavar="N",
        help="generated subjects (default 24, as the paper's 24 minutes); ignored with --data",
    )


def _pct(value: float | None) -> str:
    return "-" if value is None else f"{100.0 * value:.1f} %"


def accuracy_table(result: dict[str, Any]) -> list[list[str]]:
    """Rows of the paper's Table III layout with this run's and the paper's accuracies."""
    acc, paper = result["accuracy"], result["paper_accuracy"]
    rows = [["Feature set", "Decision Tree", "SVM", "NN", "paper (tree / SVM / NN)"]]
    for feature, title in _FEATURE_TITLES.items():
        cells = [acc[feature].get(a) for a in ("tree", "svm", "cnn")]
        ref = [paper[feature].get(a) for a in ("tree", "svm", "cnn")]
        rows.append(
            [
                title,
                *(_pct(c) for c in cells),
                " / ".join("-" if r is None else f"{r:.0%}" for r in ref),
            ]
        )
    return rows


def _matrix_rows(result: dict[str, Any], key: str) -> list[list[str]]:
    labels = result["labels"]
    rows = [["actual \\ predicted", *labels]]
    for label, row in zip(labels, result["confusion"][key], strict=True):
        rows.append([label, *(str(v) for v in row)])
    return rows


def _title(key: str) -> str:
    feature, algo = key.split("/")
    return f"{_ALGO_TITLES[algo]} with {_FEATURE_TITLES[feature]}"


def _text_table(rows: list[list[str]]) -> str:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows)


def _md_table(rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(rows[0]) + " |", "|" + " --- |" * len(rows[0])]
    lines += ["| " + " | ".join(r) + " |" for r in rows[1:]]
    return "\n".join(lines)


def render(result: dict[str, Any], markdown: bool) -> str:
    """The accuracy table and the three confusion matrices, as text or markdown."""
    table = _md_table if markdown else _text_table
    head = "## " if markdown else ""
    parts = [
        f"{head}Test accuracy ({result['n_test']} windows of held-out subjects; "
        f"{result['n_train']} training, {result['n_val']} validation)",
        table(accuracy_table(result)),
        f"PCA keeps {result['pca_variance_kept']:.1%} of the training variance; autoencoder "
        "validation R^2: " + ", ".join(f"{k} {v:.3f}" for k, v in result["ae_r2"].items()),
    ]
    for role in ("tree", "svm", "network"):
        key = result["best"][role]
        parts += [f"{head}Confusion matrix: {_title(key)}", table(_matrix_rows(result, key))]
    return "\n\n".join(parts) + "\n"


def _out_dir(args: argparse.Namespace) -> Path:
    if args.out is not None:
        return Path(args.out)
    stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
    base = Path("runs") / f"compare-{stamp}{'-quick' if args.quick else ''}"
    out, k = base, 1
    while out.exists():
        k += 1
        out = base.with_name(f"{base.name}-{k}")
    return out


def held_out_subjects(n_subjects: int) -> int:
    """Test (and as many validation) subjects of ``n_subjects``: 4 from 12 to 48, then 1/12."""
    if n_subjects < 12:
        return max(1, n_subjects // 4)
    return max(4, n_subjects // 12)


def _splits(args: argparse.Namespace, say: Any) -> Any:
    from handover.errors import UserError
    from perception.dataset import load_dataset_dir, make_splits, split_recordings

    if args.data is None:
        if not 3 <= args.subjects <= MAX_SUBJECTS:
            raise UserError(f"--subjects {args.subjects}: expected 3..{MAX_SUBJECTS}")
        held_out = held_out_subjects(args.subjects)
        say(f"generating the dataset ({args.subjects} subjects, {held_out} held out for testing)")
        return make_splits(
            n_subjects=args.subjects,
            seed=args.seed,
            test_subjects=held_out,
            val_subjects=held_out,
        )
    if not args.data.is_dir():
        raise UserError(f"--data {args.data}: not a folder")
    recordings = load_dataset_dir(args.data)
    n = len({r.subject_id for r in recordings})
    if n < 3:
        raise UserError(
            f"--data {args.data}: {n} subject(s); a subject-wise train/validation/test split "
            "needs at least 3 (give subject ids in manifest.json or one recording per subject)"
        )
    held_out = held_out_subjects(n)
    say(f"{len(recordings)} recordings of {n} subjects from {args.data}")
    return split_recordings(recordings, args.seed, held_out, held_out)


def write_figures(result: dict[str, Any], out: Path) -> None:
    """Write ``confusion.png`` (best tree, best SVM, CNN) and ``accuracy.png`` into ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    labels = result["labels"]
    fig, axes = plt.subplots(1, 3, figsize=(15, 5.4), constrained_layout=True)
    for ax, role in zip(axes, ("tree", "svm", "network"), strict=True):
        key = result["best"][role]
        m = np.asarray(result["confusion"][key])
        ax.imshow(m / np.maximum(m.sum(axis=1, keepdims=True), 1), cmap="Greens", vmin=0, vmax=1)
        for (i, j), v in np.ndenumerate(m):
            ax.text(j, i, str(v), ha="center", va="center", fontsize=9)
        ax.set_xticks(range(len(labels)), labels, rotation=30)
        ax.set_yticks(range(len(labels)), labels)
        ax.set_xlabel("predicted")
        ax.set_ylabel("actual")
        ax.set_title(
            f"{_title(key)}: {result['accuracy'][key.split('/')[0]][key.split('/')[1]]:.1%}"
        )
    fig.savefig(out / "confusion.png", dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(10, 4.5), constrained_layout=True)
    keys = [(f, a) for f in _FEATURE_TITLES for a in result["accuracy"][f]]
    xs = np.arange(len(keys))
    ours = [result["accuracy"][f][a] for f, a in keys]
    paper = [result["paper_accuracy"][f][a] for f, a in keys]
    ax.bar(xs - 0.2, ours, 0.4, label=f"this run ({result['n_test']} test windows)")
    ax.bar(xs + 0.2, paper, 0.4, label="paper (135 test windows, real data)")
    ax.set_xticks(xs, [f"{f}/{a}" for f, a in keys], rotation=30)
    ax.set_ylim(0, 1)
    ax.set_ylabel("test accuracy")
    ax.legend(loc="lower right")
    fig.savefig(out / "accuracy.png", dpi=110)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    out_folder(args.out)  # before minutes of training, not after
    import torch

    from perception.compare import ComparisonBudget, compare_models
    from perception.models.model_file import save_model

    # Two shared cores: one thread per process avoids oversubscription.
    torch.set_num_threads(1)
    start = time.monotonic()

    def say(message: str) -> None:
        sys.stderr.write(f"[{time.monotonic() - start:7.1f} s] {message}\n")
        sys.stderr.flush()

    splits = _splits(args, say)
    budget = ComparisonBudget.quick() if args.quick else ComparisonBudget.full()
    compared = compare_models(splits.train, splits.val, splits.test, budget, args.seed, say)
    result = compared.to_json()
    generated = f"generated, {args.subjects} subjects, seed {args.seed}"
    result["data"] = str(args.data) if args.data is not None else generated
    result["budget"] = "quick" if args.quick else "full"
    out = _out_dir(args)
    out.mkdir(parents=True, exist_ok=True)
    (out / "comparison.json").write_text(json_text(result, indent=2))
    (out / "comparison.md").write_text("# Gesture model comparison\n\n" + render(result, True))
    write_figures(result, out)
    save_model(
        out / "cnn.pt",
        compared.cnn.model,
        info={
            "training_data": result["data"],
            "test_accuracy": result["accuracy"]["raw"]["cnn"],
            "n_test": result["n_test"],
            "label_rule": "paper",
            "search": result["cnn_search"],
        },
    )
    say(f"wrote {out}/comparison.md, comparison.json, confusion.png, accuracy.png, cnn.pt")
    if args.json:
        sys.stdout.write(json_text(result))
    else:
        sys.stdout.write(render(result, False))
    return 0
