"""Training the streaming detector's network (:mod:`perception.models.detector_model`).

Streaming windows: every window is labelled by its *last* sample (what is happening now), and
windows are drawn from every phase of every gesture, with extra weight on the first
``early_s`` (300 ms) of each label run (the first 50-200 ms of a gesture, and the ringing and
release just after one), where the detector must decide. Windows hold the raw compensated
force, unfiltered, exactly as :class:`perception.detector.GestureDetector` buffers it.
An equal number of windows per label is drawn (without replacement where possible).

Training is deterministic: one explicit seed drives the window draws, the augmentation (a
random constant force offset per window, as a compensation residual leaves one), the weight
initialisation and the batch order; torch runs on one thread. The kept weights are those of
the epoch with the lowest validation loss. (The paper's comparison models train in
:mod:`perception.models.comparison_training`.)
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace

import numpy as np
import torch
from scipy.signal import lfilter
from torch.nn import functional as F

from perception.errors import ParameterError
from perception.gestures import LABELS
from perception.models.detector_header import Architecture, DetectorModelHeader
from perception.models.detector_model import DetectorModel
from perception.models.detector_net import DetectorNet
from perception.recording import UNLABELLED, Recording

Progress = Callable[[str], None]


def _quiet(_: str) -> None:
    return None


@dataclass(frozen=True, kw_only=True)
class TrainingConfig:
    """Budget and hyperparameters of one training run (sizes in windows, times in seconds)."""

    seed: int = 0
    window_samples: int = 300
    sample_rate_hz: float = 500.0
    hop_s: float = 0.02
    input_channels: int = 3  # 3: force only; 6: force and torque
    train_per_class: int = 16000  # windows per label, drawn from DataConfig's 192 subjects
    eval_per_class: int = 600
    early_s: float = 0.3
    early_weight: float = 4.0
    offset_augment_n: float = 0.2
    scale_augment: float = 1.6  # force scaled by a log-uniform factor in [1/this, this]
    rotate_augment: bool = True  # a random rotation of the force per window
    epochs: int = 30
    batch_size: int = 128
    learning_rate: float = 3e-3
    weight_decay: float = 1e-4
    architecture: Architecture = field(default_factory=Architecture)

    def __post_init__(self) -> None:
        if self.input_channels not in (3, 6):
            raise ParameterError("input_channels", self.input_channels, "must be 3 or 6")
        for name in ("window_samples", "train_per_class", "eval_per_class", "epochs", "batch_size"):
            if int(getattr(self, name)) < 1:
                raise ParameterError(name, getattr(self, name), "must be >= 1")
        for name in ("sample_rate_hz", "hop_s", "learning_rate", "early_weight"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ParameterError(name, value, "must be > 0")
        if not (math.isfinite(self.scale_augment) and self.scale_augment >= 1.0):
            raise ParameterError("scale_augment", self.scale_augment, "must be >= 1")
        for name in ("early_s", "offset_augment_n", "weight_decay"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ParameterError(name, value, "must be >= 0")


@dataclass(frozen=True)
class Windows:
    """End-labelled windows: ``x`` (N, W, 3) float32 force [N], sensor frame; ``y`` (N,)."""

    x: np.ndarray
    y: np.ndarray

    def __len__(self) -> int:
        return int(self.y.shape[0])


def _run_age(labels: np.ndarray) -> np.ndarray:
    """Samples since the start of each sample's run of equal labels."""
    n = labels.shape[0]
    starts = np.concatenate([[0], np.flatnonzero(np.diff(labels)) + 1])
    lengths = np.diff(np.concatenate([starts, [n]]))
    return np.arange(n) - np.repeat(starts, lengths)


def no_contact_baseline(recording: Recording, tau_s: float = 2.0, channels: int = 3) -> np.ndarray:
    """Return the (N, channels) baseline [N, Nm] the detector's gate tracks: an exponential
    average (time constant ``tau_s``) of the wrench over no-contact samples, held in contact."""
    wrench = np.asarray(recording.wrench_sensor[:, :channels], dtype=np.float64)
    free = np.flatnonzero(np.asarray(recording.labels) == 0)
    a = 1.0 - math.exp(-1.0 / (recording.fs_hz * tau_s))
    if free.size == 0:
        return np.repeat(wrench[:1], len(wrench), axis=0)
    # The average runs over the no-contact samples only, then holds until the next one.
    zi = (1.0 - a) * wrench[:1]
    tracked = lfilter([a], [1.0, a - 1.0], wrench[free], axis=0, zi=zi)[0]
    last = np.searchsorted(free, np.arange(len(wrench)), side="right") - 1
    return np.where((last >= 0)[:, None], tracked[np.maximum(last, 0)], wrench[:1])


def streaming_windows(
    recordings: Sequence[Recording],
    per_class: int,
    rng: np.random.Generator,
    window_samples: int = 300,
    early_s: float = 0.3,
    early_weight: float = 4.0,
    require_all: bool = True,
    channels: int = 3,
) -> Windows:
    """Return ``per_class`` end-labelled windows of each label drawn from ``recordings``.

    A window ends at any labelled sample at least ``window_samples - 1`` into its recording;
    ends within ``early_s`` of a label change are ``early_weight`` times as likely. Labels with
    fewer candidate ends than ``per_class`` are drawn with replacement; a label without any is
    an error if ``require_all``, else left out.
    """
    ends: list[list[tuple[int, np.ndarray, np.ndarray]]] = [[] for _ in LABELS]
    baselines = [no_contact_baseline(rec, channels=channels) for rec in recordings]
    for r_idx, rec in enumerate(recordings):
        labels = np.asarray(rec.labels)
        age_s = _run_age(labels) / rec.fs_hz
        idx = np.arange(window_samples - 1, len(rec))
        idx = idx[labels[idx] != UNLABELLED]
        weight = np.where(age_s[idx] < early_s, early_weight, 1.0)
        for label in range(len(LABELS)):
            mask = labels[idx] == label
            if mask.any():
                ends[label].append((r_idx, idx[mask], weight[mask]))
    xs, ys = [], []
    for label, parts in enumerate(ends):
        if not parts:
            if not require_all:
                continue
            raise ParameterError("recordings", len(recordings), f"no {LABELS[label]} samples")
        rec_of = np.concatenate([np.full(p[1].shape, p[0]) for p in parts])
        end_of = np.concatenate([p[1] for p in parts])
        w = np.concatenate([p[2] for p in parts])
        pick = rng.choice(
            end_of.size, size=per_class, replace=end_of.size < per_class, p=w / w.sum()
        )
        for k in np.sort(pick):
            r = int(rec_of[k])
            e = int(end_of[k])
            window = recordings[r].wrench_sensor[e - window_samples + 1 : e + 1, :channels]
            xs.append(window - baselines[r][e])
            ys.append(label)
    return Windows(np.asarray(xs, dtype=np.float32), np.asarray(ys, dtype=np.int64))


def evaluate_detector(
    model: DetectorModel, windows: Windows, batch: int = 1024
) -> dict[str, object]:
    """Return window accuracy, per-label recall and the confusion matrix (rows: true label)."""
    pred = np.concatenate(
        [
            model.predict_proba(windows.x[i : i + batch]).argmax(1)
            for i in range(0, len(windows), batch)
        ]
    )
    confusion = np.zeros((len(LABELS), len(LABELS)), dtype=np.int64)
    np.add.at(confusion, (windows.y, pred), 1)
    recall = confusion.diagonal() / np.maximum(confusion.sum(1), 1)
    return {
        "accuracy": round(float((pred == windows.y).mean()), 4),
        "recall": {lab: round(float(r), 4) for lab, r in zip(LABELS, recall, strict=True)},
        "confusion": confusion.tolist(),
        "n_windows": len(windows),
    }


def _loss(model: DetectorModel, windows: Windows, batch: int = 1024) -> float:
    model.net.eval()
    total = 0.0
    with torch.inference_mode():
        for i in range(0, len(windows), batch):
            x = torch.from_numpy(windows.x[i : i + batch])
            y = torch.from_numpy(windows.y[i : i + batch])
            total += float(F.cross_entropy(model.logits(x), y, reduction="sum"))
    return total / max(len(windows), 1)


def fit_detector(
    train: Windows,
    val: Windows,
    config: TrainingConfig,
    progress: Progress = _quiet,
    training_info: dict[str, object] | None = None,
) -> DetectorModel:
    """Train a detector network on ``train``; return the model of the best validation epoch.

    The header records the configuration, ``training_info`` and the validation accuracy.
    """
    torch.set_num_threads(1)
    torch.manual_seed(config.seed)
    gen = torch.Generator().manual_seed(config.seed)
    c = config.input_channels
    if train.x.shape[2] != c:
        raise ParameterError("input_channels", c, f"windows have {train.x.shape[2]} channels")
    scale = np.maximum(train.x.reshape(-1, c).std(axis=0), 1e-4)
    header = DetectorModelHeader(
        sample_rate_hz=config.sample_rate_hz,
        window_samples=config.window_samples,
        hop_s=config.hop_s,
        input_channels=c,
        input_scale=tuple(round(float(s), 6) for s in scale),
        architecture=config.architecture,
    )
    net = DetectorNet(config.architecture, config.window_samples, len(LABELS), c)
    model = DetectorModel(header, net)
    opt = torch.optim.AdamW(
        net.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay
    )
    steps = config.epochs * math.ceil(len(train) / config.batch_size)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=config.learning_rate, total_steps=steps)
    x_all, y_all = torch.from_numpy(train.x), torch.from_numpy(train.y)
    best_loss, best_state, best_epoch = math.inf, None, 0
    for epoch in range(1, config.epochs + 1):
        t0 = time.perf_counter()
        net.train()
        order = torch.randperm(len(train), generator=gen)
        for i in range(0, len(train), config.batch_size):
            b = order[i : i + config.batch_size]
            x = x_all[b]
            x = _augment(x, config, gen)
            loss = F.cross_entropy(model.logits(x), y_all[b])
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
        val_loss = _loss(model, val)
        if val_loss < best_loss:
            best_loss, best_epoch = val_loss, epoch
            best_state = {k: v.detach().clone() for k, v in net.state_dict().items()}
        progress(
            f"epoch {epoch}/{config.epochs}: train loss {float(loss.detach()):.3f}, "
            f"val loss {val_loss:.3f} ({time.perf_counter() - t0:.1f} s)"
        )
    assert best_state is not None
    net.load_state_dict(best_state)
    net.eval()
    val_eval = evaluate_detector(model, val)
    info = dict(training_info or {})
    info.update({"config": _config_dict(config), "best_epoch": best_epoch})
    final = replace(header, training=info, accuracy={"validation": val_eval["accuracy"]})
    return DetectorModel(final, net)


def _augment(x: torch.Tensor, config: TrainingConfig, gen: torch.Generator) -> torch.Tensor:
    """A batch (B, W, C) with each window rotated, scaled and offset at random (the same
    proper rotation turns the force and, with C = 6, the torque)."""
    b, c = x.shape[0], x.shape[2]
    if config.rotate_augment:
        q, r = torch.linalg.qr(torch.randn(b, 3, 3, generator=gen))
        q = q * torch.sign(torch.diagonal(r, dim1=1, dim2=2)).unsqueeze(1)
        q = q * torch.sign(torch.linalg.det(q)).view(b, 1, 1)  # no reflection: torque is axial
        x = torch.cat([x[:, :, k : k + 3] @ q for k in range(0, c, 3)], dim=2)
    if config.scale_augment > 1.0:
        log_s = math.log(config.scale_augment)
        x = x * torch.exp((torch.rand(b, 1, 1, generator=gen) * 2 - 1) * log_s)
    if config.offset_augment_n > 0:
        offset = (torch.rand(b, 1, 3, generator=gen) * 2 - 1) * config.offset_augment_n
        x = x + torch.cat([offset, torch.zeros(b, 1, c - 3)], dim=2)
    return x


def _config_dict(config: TrainingConfig) -> dict[str, object]:
    d = asdict(config)
    d["architecture"] = asdict(config.architecture)
    return d


def with_accuracy(model: DetectorModel, test: Windows, name: str = "test") -> DetectorModel:
    """Return ``model`` with ``test``'s evaluation recorded in its header under ``name``."""
    result = evaluate_detector(model, test)
    accuracy = dict(model.header.accuracy)
    accuracy[name] = result["accuracy"]
    accuracy[f"{name}_recall"] = result["recall"]
    accuracy[f"{name}_confusion"] = result["confusion"]
    accuracy[f"{name}_windows"] = result["n_windows"]
    return DetectorModel(replace(model.header, accuracy=accuracy), model.net)


@dataclass(frozen=True, kw_only=True)
class DataConfig:
    """The default training data: simulated subjects, split by subject.

    192 subjects: on subjects neither model trained on, a model trained on 192 names slips
    sooner than one trained on 24 and names half as many taps, touches and slips a grab
    (docs/detector.md). Subject ``i`` is the same person whatever the count.
    """

    n_subjects: int = 192
    minutes_per_subject: float = 2.0
    test_subjects: int = 8
    val_subjects: int = 8

    def __post_init__(self) -> None:
        if self.test_subjects < 1 or self.val_subjects < 1:
            raise ParameterError("test_subjects", self.test_subjects, "need >= 1 test and val")
        if self.n_subjects < self.test_subjects + self.val_subjects + 1:
            raise ParameterError("n_subjects", self.n_subjects, "too few for the splits")
        if not 0.1 <= self.minutes_per_subject <= 120.0:
            raise ParameterError("minutes_per_subject", self.minutes_per_subject, "in [0.1, 120]")


def subject_keys(recordings: Sequence[Recording]) -> list[int]:
    """The subject of each recording; one of unknown subject (-1) counts as its own."""
    return [r.subject_id if r.subject_id >= 0 else -(i + 2) for i, r in enumerate(recordings)]


def split_recordings_by_subject(
    recordings: Sequence[Recording], seed: int, test_subjects: int, val_subjects: int
) -> dict[str, list[Recording]]:
    """Return ``train``/``val``/``test`` recordings, no subject in two splits.

    Recordings of unknown subject (``subject_id == -1``) count as one subject each.
    """
    from perception.dataset import assign_subjects

    keys = subject_keys(recordings)
    parts = assign_subjects(keys, seed, test_subjects, val_subjects)
    return {
        name: [r for r, k in zip(recordings, keys, strict=True) if k in ids]
        for name, ids in parts.items()
    }


def held_out_subject_counts(n_subjects: int) -> tuple[int, int]:
    """Test and validation subjects that training on a folder of recordings of ``n_subjects``
    holds out (about a fifth each, 1-4)."""
    if n_subjects < 3:
        raise ParameterError("subjects", n_subjects, "need recordings of at least 3 subjects")
    k = min(4, max(1, n_subjects // 5))
    return k, k


def train_on_recordings(
    recordings: Sequence[Recording],
    config: TrainingConfig,
    test_subjects: int,
    val_subjects: int,
    source: Mapping[str, object],
    progress: Progress = _quiet,
    extra_train: Sequence[Recording] = (),
) -> DetectorModel:
    """Train on labelled ``recordings`` split by subject; the header records ``source``, the
    split's subjects and the test accuracy on held-out subjects. ``extra_train``: labelled
    recordings added to the training split only (a moving arm's, ``handover train
    --moving-arm``); none: the split and the windows are those of ``recordings`` alone."""
    unlabelled = [
        r.name or str(i) for i, r in enumerate([*recordings, *extra_train]) if not r.is_labelled
    ]
    if unlabelled:
        raise ParameterError("recordings", unlabelled[:3], "need a label on every sample")
    splits = split_recordings_by_subject(recordings, config.seed, test_subjects, val_subjects)
    if extra_train:
        splits["train"] = [*splits["train"], *extra_train]
    rng = np.random.default_rng([config.seed, 17])
    progress("cutting end-labelled streaming windows")

    def cut(name: str, per_class: int) -> Windows:
        return streaming_windows(
            splits[name],
            per_class,
            rng,
            config.window_samples,
            config.early_s,
            config.early_weight,
            require_all=name == "train",
            channels=config.input_channels,
        )

    train = cut("train", config.train_per_class)
    val = cut("val", config.eval_per_class)
    test = cut("test", config.eval_per_class)
    progress(f"{len(train)} training, {len(val)} validation, {len(test)} test windows")
    info: dict[str, object] = dict(source)
    info["seed"] = config.seed
    info["subjects"] = {k: sorted({r.subject_id for r in v}) for k, v in splits.items()}
    what = "force [N]" if config.input_channels == 3 else "force [N] and torque [Nm]"
    info["input"] = f"{what}, sensor frame, minus the no-contact baseline (tau 2 s)"
    info["torch"] = torch.__version__
    model = fit_detector(train, val, config, progress, info)
    model = with_accuracy(model, test)
    progress(f"test accuracy on held-out subjects: {model.header.accuracy['test']:.3f}")
    return model


def train_on_generated(
    config: TrainingConfig | None = None,
    data: DataConfig | None = None,
    progress: Progress = _quiet,
    extra_train: Sequence[Recording] = (),
    extra_source: Mapping[str, object] | None = None,
) -> DetectorModel:
    """Train on the generated dataset (``perception.dataset.generate_dataset``) with the
    defaults unless given: this reproduces the shipped model. ``extra_train`` (described by
    ``extra_source`` in the header): recordings added to the training split only."""
    from perception.dataset import generate_dataset

    config = config or TrainingConfig()
    data = data or DataConfig()
    progress(f"generating {data.n_subjects} subjects x {data.minutes_per_subject} min")
    recordings = generate_dataset(data.n_subjects, data.minutes_per_subject, config.seed)
    source: dict[str, object] = {"data": "generated", "data_config": asdict(data)}
    if extra_train:
        source["extra_train"] = dict(extra_source or {"recordings": len(extra_train)})
    return train_on_recordings(
        recordings, config, data.test_subjects, data.val_subjects, source, progress, extra_train
    )
