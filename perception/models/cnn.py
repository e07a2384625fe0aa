"""The 1D CNN on raw force windows (Section IV-A), and the paper's two-round search.

:class:`GestureCnn` is lean enough for the streaming detector: strided temporal convolutions
(each followed by ReLU and dropout) then global average and max pooling and one linear layer;
the per-channel input normalisation lives in the module's buffers so that a model file
carries it. :func:`search_cnn` is the paper's neural architecture search: round one trains
every candidate and keeps each one's best-validation-accuracy weights; round two trains the
best few longer at a 10x lower learning rate and keeps the lowest validation loss.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn
from torch.nn import functional

from perception.errors import ParameterError
from perception.gestures import LABELS
from perception.models.comparison_training import (
    Augment,
    Progress,
    TrainBudget,
    TrainRecord,
    accuracy_of_logits,
    fit_comparison_model,
    seed_torch,
)


@dataclass(frozen=True, slots=True)
class CnnConfig:
    """Topology and optimiser of a GestureCnn; the defaults are the paper's final model."""

    filters: int = 16
    kernel_size: int = 7
    #: One dropout rate per convolution layer (so also the number of layers).
    dropout: tuple[float, ...] = (0.5, 0.5, 0.5, 0.1, 0.1)
    stride: int = 2
    learning_rate: float = 1e-4

    def __post_init__(self) -> None:
        if not 1 <= self.filters <= 512:
            raise ParameterError("filters", self.filters, "in [1, 512]")
        if self.kernel_size < 1 or self.kernel_size % 2 == 0:
            raise ParameterError("kernel_size", self.kernel_size, "odd, >= 1")
        if not 1 <= len(self.dropout) <= 10 or any(not 0 <= p < 1 for p in self.dropout):
            raise ParameterError("dropout", self.dropout, "1-10 rates, each in [0, 1)")
        if not 1 <= self.stride <= 4:
            raise ParameterError("stride", self.stride, "in [1, 4]")
        if not 0 < self.learning_rate < 1:
            raise ParameterError("learning_rate", self.learning_rate, "in (0, 1)")

    @property
    def n_layers(self) -> int:
        return len(self.dropout)

    def to_dict(self) -> dict[str, object]:
        d = asdict(self)
        d["dropout"] = list(self.dropout)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, object]) -> CnnConfig:
        args = dict(d)
        args["dropout"] = tuple(args["dropout"])  # type: ignore[arg-type]
        return cls(**args)  # type: ignore[arg-type]


class GestureCnn(nn.Module):
    """Gesture logits (N, 5) from force windows (N, T, 3) [N] (or wrench (N, T, 6) [N, Nm]),
    sensor frame, any T >= 1."""

    mean_n: torch.Tensor
    std_n: torch.Tensor

    def __init__(
        self,
        config: CnnConfig,
        mean_n: NDArray[np.floating] | None = None,
        std_n: NDArray[np.floating] | None = None,
        n_classes: int = len(LABELS),
    ) -> None:
        super().__init__()
        self.config = config
        mean = np.zeros(3) if mean_n is None else np.asarray(mean_n, dtype=np.float64)
        std = np.ones(mean.shape) if std_n is None else np.asarray(std_n, dtype=np.float64)
        if mean.shape not in ((3,), (6,)) or std.shape != mean.shape or np.any(std <= 0):
            raise ParameterError("std_n", std, "normalisation: 3 (force) or 6 (wrench) values > 0")
        self.register_buffer("mean_n", torch.tensor(mean, dtype=torch.float32))
        self.register_buffer("std_n", torch.tensor(std, dtype=torch.float32))
        convs: list[nn.Module] = []
        channels = mean.shape[0]
        for _ in config.dropout:
            convs.append(
                nn.Conv1d(
                    channels,
                    config.filters,
                    config.kernel_size,
                    stride=config.stride,
                    padding=config.kernel_size // 2,
                )
            )
            channels = config.filters
        self.convs = nn.ModuleList(convs)
        self.head = nn.Linear(2 * config.filters, n_classes)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = ((x - self.mean_n) / self.std_n).transpose(1, 2)
        for conv, p in zip(self.convs, self.config.dropout, strict=True):
            h = functional.relu(conv(h))
            if self.training and p > 0:
                # Dropout only while training: no module call on the inference hot path.
                h = functional.dropout(h, p, training=True)
        pooled = torch.cat([h.mean(dim=2), h.amax(dim=2)], dim=1)
        return self.head(pooled)

    @property
    def n_inputs(self) -> int:
        """Input channels: 3 (force [N]) or 6 (wrench [N, Nm])."""
        return int(self.mean_n.shape[0])

    def predict_proba(self, windows_sensor_n: NDArray[np.floating]) -> NDArray[np.float64]:
        """Return (N, 5) gesture probabilities (columns in LABELS order) of (N, T, 3) windows."""
        x = np.asarray(windows_sensor_n, dtype=np.float32)
        if x.ndim != 3 or x.shape[2] != self.n_inputs:
            raise ParameterError("windows_sensor_n", x.shape, f"must be (N, T, {self.n_inputs})")
        if self.training:
            self.eval()
        with torch.inference_mode():
            logits = self(torch.from_numpy(np.ascontiguousarray(x)))
            return torch.softmax(logits, dim=1).double().numpy()

    def predict(self, windows_sensor_n: NDArray[np.floating]) -> NDArray[np.int64]:
        """Return (N,) label indices into LABELS."""
        return np.asarray(self.predict_proba(windows_sensor_n).argmax(axis=1), dtype=np.int64)


#: Round one of the search: the paper's final model first, then variations of topology,
#: learning rate, filters and dropout.
DEFAULT_CANDIDATES: tuple[CnnConfig, ...] = (
    CnnConfig(),
    CnnConfig(learning_rate=1e-3),
    CnnConfig(learning_rate=3e-4),
    CnnConfig(filters=32, learning_rate=1e-3),
    CnnConfig(filters=8, learning_rate=1e-3),
    CnnConfig(dropout=(0.2, 0.2, 0.2, 0.1, 0.1), learning_rate=1e-3),
    CnnConfig(kernel_size=9, dropout=(0.5, 0.5, 0.1, 0.1), learning_rate=1e-3),
    CnnConfig(kernel_size=5, dropout=(0.5, 0.5, 0.5, 0.1, 0.1, 0.1), learning_rate=1e-3),
)


@dataclass(frozen=True, slots=True)
class SearchBudget:
    """Budgets of the two rounds and how many candidates go on to round two."""

    round_one: TrainBudget = TrainBudget(max_epochs=20, patience=6, batch_size=64)
    round_two: TrainBudget = TrainBudget(max_epochs=40, patience=8, batch_size=64)
    n_round_two: int = 3
    candidates: tuple[CnnConfig, ...] = DEFAULT_CANDIDATES
    #: Turn every training window by its own random rotation, every epoch (see
    #: :func:`rotation_augment`); the input is then normalised isotropically.
    rotate_augment: bool = True

    def __post_init__(self) -> None:
        if not self.candidates:
            raise ParameterError("candidates", self.candidates, "at least one candidate")
        if not 1 <= self.n_round_two <= len(self.candidates):
            raise ParameterError("n_round_two", self.n_round_two, "in [1, len(candidates)]")


@dataclass
class SearchResult:
    """The kept model and what the search saw (round-one accuracies, round-two losses)."""

    model: GestureCnn
    config: CnnConfig
    best_val_loss: float
    best_val_accuracy: float
    round_one: list[tuple[CnnConfig, float]] = field(default_factory=list)
    round_two: list[tuple[CnnConfig, float]] = field(default_factory=list)


def _tensors(x: NDArray[np.floating], y: NDArray[np.integer]) -> tuple[torch.Tensor, torch.Tensor]:
    return (
        torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32)),
        torch.from_numpy(np.asarray(y, dtype=np.int64)),
    )


def rotation_augment(rng: np.random.Generator) -> Augment:
    """A batch transform turning each window (W, 3) of force (or (W, 6) of force and torque,
    both by the same rotation) by its own uniformly random proper rotation, drawn from a torch
    generator seeded from ``rng`` (deterministic).

    Why: the sensor frame's orientation to the person differs between people, grasps and arm
    poses, and a gesture is the same gesture in any frame; the held-out subjects of the
    comparison come at the tool from directions the training subjects did not.
    """
    gen = torch.Generator().manual_seed(int(rng.integers(0, 2**62)))

    def rotate(x: torch.Tensor) -> torch.Tensor:
        b, c = x.shape[0], x.shape[2]
        q, r = torch.linalg.qr(torch.randn(b, 3, 3, generator=gen))
        q = q * torch.sign(torch.diagonal(r, dim1=1, dim2=2)).unsqueeze(1)  # Haar-uniform
        q = q * torch.sign(torch.linalg.det(q)).view(b, 1, 1)  # proper: torque is axial
        return torch.cat([x[:, :, k : k + 3] @ q for k in range(0, c, 3)], dim=2)

    return rotate


def normalisation(
    x_train: NDArray[np.floating], isotropic: bool
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Return (mean, std) per input channel of (N, T, C) training windows.

    ``isotropic``: mean 0 and one scale (the RMS) per 3-axis block, so that a rotated window
    normalises to the rotated normalised window (per-axis statistics would not).
    """
    flat = np.asarray(x_train, dtype=np.float64).reshape(-1, x_train.shape[2])
    if not isotropic:
        return flat.mean(axis=0), flat.std(axis=0) + 1e-6
    c = flat.shape[1]
    std = np.concatenate(
        [np.full(3, np.sqrt(np.mean(flat[:, k : k + 3] ** 2)) + 1e-6) for k in range(0, c, 3)]
    )
    return np.zeros(c), std


def train_cnn(
    config: CnnConfig,
    x_train: NDArray[np.floating],
    y_train: NDArray[np.integer],
    x_val: NDArray[np.floating],
    y_val: NDArray[np.integer],
    budget: TrainBudget,
    rng: np.random.Generator,
    progress: Progress | None = None,
) -> tuple[GestureCnn, TrainRecord]:
    """Train one CNN, keeping the lowest-validation-loss weights; returns (model, history)."""
    mean = x_train.reshape(-1, x_train.shape[2]).mean(axis=0)
    std = x_train.reshape(-1, x_train.shape[2]).std(axis=0) + 1e-6
    seed_torch(rng)
    model = GestureCnn(config, mean, std)
    record = fit_comparison_model(
        model,
        _tensors(x_train, y_train),
        _tensors(x_val, y_val),
        nn.functional.cross_entropy,
        config.learning_rate,
        budget,
        rng,
        score_fn=accuracy_of_logits,
        keep="loss",
        progress=progress,
        label="cnn",
    )
    return model, record


def search_cnn(
    x_train: NDArray[np.floating],
    y_train: NDArray[np.integer],
    x_val: NDArray[np.floating],
    y_val: NDArray[np.integer],
    budget: SearchBudget,
    rng: np.random.Generator,
    progress: Progress | None = None,
) -> SearchResult:
    """Run the paper's two-round search and return the lowest-validation-loss model (with
    ``budget.rotate_augment``, every candidate trains on randomly rotated windows)."""
    say = progress if progress is not None else (lambda _msg: None)
    mean, std = normalisation(x_train, isotropic=budget.rotate_augment)
    augment = rotation_augment(rng) if budget.rotate_augment else None
    train = _tensors(x_train, y_train)
    val = _tensors(x_val, y_val)
    survivors: list[tuple[float, int, GestureCnn]] = []
    round_one: list[tuple[CnnConfig, float]] = []
    for i, config in enumerate(budget.candidates):
        seed_torch(rng)
        model = GestureCnn(config, mean, std)
        record = fit_comparison_model(
            model, train, val, nn.functional.cross_entropy, config.learning_rate,
            budget.round_one, rng, score_fn=accuracy_of_logits, keep="score", augment=augment,
        )  # fmt: skip
        round_one.append((config, record.best_val_score))
        survivors.append((record.best_val_score, -i, model))
        say(
            f"cnn round 1, candidate {i + 1}/{len(budget.candidates)}: val accuracy "
            f"{record.best_val_score:.3f} (epoch {record.best_epoch})"
        )
    survivors.sort(key=lambda s: (s[0], s[1]), reverse=True)
    best: tuple[float, float, GestureCnn] | None = None
    round_two: list[tuple[CnnConfig, float]] = []
    for _, _, model in survivors[: budget.n_round_two]:
        config = model.config
        record = fit_comparison_model(
            model, train, val, nn.functional.cross_entropy, config.learning_rate / 10.0,
            budget.round_two, rng, score_fn=accuracy_of_logits, keep="loss", augment=augment,
        )  # fmt: skip
        round_two.append((config, record.best_val_loss))
        say(
            f"cnn round 2, {config.filters} filters, {config.n_layers} layers, "
            f"lr {config.learning_rate / 10:g}: val loss {record.best_val_loss:.4f}, "
            f"accuracy {record.best_val_score:.3f}"
        )
        if best is None or record.best_val_loss < best[0]:
            best = (record.best_val_loss, record.best_val_score, model)
    assert best is not None
    return SearchResult(best[2], best[2].config, best[0], best[1], round_one, round_two)
