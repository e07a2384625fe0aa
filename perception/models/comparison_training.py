"""Training the paper's comparison models: mini-batch Adam with validation checkpointing.

Shared by the gesture CNN (:mod:`perception.models.cnn`) and the autoencoder features
(:mod:`perception.features.autoencoder`) that ``handover compare`` sets against each other;
the streaming detector's network trains in :mod:`perception.models.detector_training`.

Deterministic: the batch order and torch's own random state (initial weights, dropout) come
from the ``numpy.random.Generator`` passed in. The model ends up holding the weights of the
best validation epoch (lowest loss, or highest score when asked), as the paper saves them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import torch
from torch import nn

from perception.errors import ParameterError

LossFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
ScoreFn = Callable[[torch.Tensor, torch.Tensor], float]
#: A training-batch transform (B, W, C) -> (B, W, C), e.g. a random rotation per window.
Augment = Callable[[torch.Tensor], torch.Tensor]
Progress = Callable[[str], None]


@dataclass(frozen=True, slots=True)
class TrainBudget:
    """How long to train: at most ``max_epochs``, stopping after ``patience`` epochs without
    improvement of the kept criterion."""

    max_epochs: int
    patience: int
    batch_size: int = 128

    def __post_init__(self) -> None:
        if self.max_epochs < 1:
            raise ParameterError("max_epochs", self.max_epochs, "must be >= 1")
        if self.patience < 1:
            raise ParameterError("patience", self.patience, "must be >= 1")
        if self.batch_size < 1:
            raise ParameterError("batch_size", self.batch_size, "must be >= 1")


@dataclass
class TrainRecord:
    """Per-epoch history and the kept epoch (1-based) of one training run."""

    train_loss: list[float] = field(default_factory=list)
    val_loss: list[float] = field(default_factory=list)
    val_score: list[float] = field(default_factory=list)
    best_epoch: int = 0
    best_val_loss: float = float("inf")
    best_val_score: float = float("-inf")


def seed_torch(rng: np.random.Generator) -> None:
    """Seed torch's global generator (weights init, dropout) from ``rng``."""
    torch.manual_seed(int(rng.integers(0, 2**62)))


def evaluate_comparison_model(
    model: nn.Module, x: torch.Tensor, y: torch.Tensor, loss_fn: LossFn, batch_size: int
) -> tuple[float, torch.Tensor]:
    """Return (mean loss, stacked outputs) of ``model`` in eval mode on (x, y)."""
    model.eval()
    outputs = []
    with torch.no_grad():
        for start in range(0, x.shape[0], batch_size):
            outputs.append(model(x[start : start + batch_size]))
    out = torch.cat(outputs)
    return float(loss_fn(out, y)), out


def fit_comparison_model(
    model: nn.Module,
    train: tuple[torch.Tensor, torch.Tensor],
    val: tuple[torch.Tensor, torch.Tensor],
    loss_fn: LossFn,
    learning_rate: float,
    budget: TrainBudget,
    rng: np.random.Generator,
    score_fn: ScoreFn | None = None,
    keep: Literal["loss", "score"] = "loss",
    progress: Progress | None = None,
    label: str = "",
    augment: Augment | None = None,
) -> TrainRecord:
    """Train ``model`` in place with Adam and return its history; it keeps the best weights.

    ``augment``: applied to every training batch (never to the validation set)."""
    if not learning_rate > 0:
        raise ParameterError("learning_rate", learning_rate, "must be > 0")
    if keep == "score" and score_fn is None:
        raise ParameterError("keep", keep, "needs a score_fn")
    x_train, y_train = train
    x_val, y_val = val
    seed_torch(rng)
    optimiser = torch.optim.Adam(model.parameters(), lr=learning_rate)
    record = TrainRecord()
    best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
    since_best = 0
    n = x_train.shape[0]
    for epoch in range(1, budget.max_epochs + 1):
        model.train()
        order = torch.from_numpy(rng.permutation(n))
        total = 0.0
        for start in range(0, n, budget.batch_size):
            idx = order[start : start + budget.batch_size]
            optimiser.zero_grad()
            batch = x_train[idx] if augment is None else augment(x_train[idx])
            loss = loss_fn(model(batch), y_train[idx])
            loss.backward()
            optimiser.step()
            total += float(loss.detach()) * idx.shape[0]
        val_loss, out = evaluate_comparison_model(
            model, x_val, y_val, loss_fn, 4 * budget.batch_size
        )
        score = score_fn(out, y_val) if score_fn is not None else float("nan")
        record.train_loss.append(total / n)
        record.val_loss.append(val_loss)
        record.val_score.append(score)
        if keep == "loss":
            better = val_loss < record.best_val_loss
        else:
            better = score > record.best_val_score
        if better:
            record.best_epoch, record.best_val_loss, record.best_val_score = epoch, val_loss, score
            best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
            since_best = 0
        else:
            since_best += 1
        if progress is not None and (epoch == 1 or epoch % 10 == 0):
            progress(f"{label} epoch {epoch}: train {total / n:.4f} val {val_loss:.4f}")
        if since_best >= budget.patience:
            break
    model.load_state_dict(best_state)
    model.eval()
    return record


def accuracy_of_logits(logits: torch.Tensor, labels: torch.Tensor) -> float:
    """Fraction of rows whose arg-max logit is the label."""
    return float((logits.argmax(dim=1) == labels).float().mean())
