"""Convolutional-autoencoder bottleneck features (Section III-A): ae100 and ae60.

The encoder turns a (T=300, 3) force window, normalised per channel with the training mean
and std, into a ``bottleneck`` vector (100 for a compression ratio of 9, 60 for 15) through
two strided 128-filter convolutions and a linear layer; the decoder mirrors it. Training uses
Adam (learning rate 1e-4, batch 128, MSE) until the validation loss stops improving and keeps
the lowest-validation-loss weights, as the paper does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from perception.errors import ParameterError
from perception.models.comparison_training import (
    Progress,
    TrainBudget,
    evaluate_comparison_model,
    fit_comparison_model,
    seed_torch,
)


@dataclass(frozen=True, slots=True)
class AutoencoderConfig:
    """Topology and optimiser of the autoencoder (the paper: 128 filters, Adam 1e-4)."""

    bottleneck: int = 100
    filters: int = 128
    window_samples: int = 300
    learning_rate: float = 1e-4

    def __post_init__(self) -> None:
        if not 1 <= self.bottleneck <= 3 * self.window_samples:
            raise ParameterError("bottleneck", self.bottleneck, "in [1, 3 * window_samples]")
        if not 1 <= self.filters <= 1024:
            raise ParameterError("filters", self.filters, "in [1, 1024]")
        if self.window_samples < 8 or self.window_samples % 4 != 0:
            raise ParameterError("window_samples", self.window_samples, "a multiple of 4, >= 8")
        if not 0 < self.learning_rate < 1:
            raise ParameterError("learning_rate", self.learning_rate, "in (0, 1)")


class ConvAutoencoder(nn.Module):
    """Reconstructs normalised (N, 3, T) windows through a ``bottleneck``-dim code."""

    def __init__(self, config: AutoencoderConfig) -> None:
        super().__init__()
        f, t4 = config.filters, config.window_samples // 4
        inner = 32
        self.encoder = nn.Sequential(
            nn.Conv1d(3, f, 7, stride=2, padding=3),
            nn.ReLU(),
            nn.Conv1d(f, inner, 5, stride=2, padding=2),
            nn.ReLU(),
            nn.Flatten(),
            nn.Linear(inner * t4, config.bottleneck),
        )
        self.decoder = nn.Sequential(
            nn.Linear(config.bottleneck, inner * t4),
            nn.ReLU(),
            nn.Unflatten(1, (inner, t4)),
            nn.ConvTranspose1d(inner, f, 4, stride=2, padding=1),
            nn.ReLU(),
            nn.ConvTranspose1d(f, 3, 4, stride=2, padding=1),
        )

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return self.decoder(self.encoder(z))


@dataclass
class BottleneckFeatures:
    """A trained autoencoder used as a feature map; ``val_r2`` is its reconstruction R^2."""

    config: AutoencoderConfig
    model: ConvAutoencoder
    mean_n: NDArray[np.float64]
    std_n: NDArray[np.float64]
    val_r2: float
    epochs_run: int
    best_epoch: int

    def _normalise(self, windows_sensor_n: NDArray[np.floating]) -> torch.Tensor:
        x = np.asarray(windows_sensor_n, dtype=np.float64)
        if x.ndim != 3 or x.shape[1:] != (self.config.window_samples, 3):
            raise ParameterError(
                "windows_sensor_n", x.shape, f"must be (N, {self.config.window_samples}, 3)"
            )
        z = ((x - self.mean_n) / self.std_n).transpose(0, 2, 1)
        return torch.from_numpy(np.ascontiguousarray(z, dtype=np.float32))

    def transform(self, windows_sensor_n: NDArray[np.floating]) -> NDArray[np.float64]:
        """Return the (N, bottleneck) codes of (N, T, 3) force windows (dimensionless)."""
        z = self._normalise(windows_sensor_n)
        self.model.eval()
        with torch.inference_mode():
            codes = [self.model.encoder(z[i : i + 512]) for i in range(0, z.shape[0], 512)]
        return torch.cat(codes).double().numpy()

    def reconstruct(self, windows_sensor_n: NDArray[np.floating]) -> NDArray[np.float64]:
        """Return the (N, T, 3) reconstructions in N, sensor frame."""
        z = self._normalise(windows_sensor_n)
        _, out = evaluate_comparison_model(self.model, z, z, nn.functional.mse_loss, 512)
        return out.double().numpy().transpose(0, 2, 1) * self.std_n + self.mean_n


def reconstruction_r2(
    windows_sensor_n: NDArray[np.floating], reconstruction_n: NDArray[np.floating]
) -> float:
    """Return R^2 = 1 - SSE / SST over all samples, SST about the per-(time, axis) mean."""
    x = np.asarray(windows_sensor_n, dtype=np.float64)
    r = np.asarray(reconstruction_n, dtype=np.float64)
    sse = float(np.sum((x - r) ** 2))
    sst = float(np.sum((x - x.mean(axis=0)) ** 2))
    return 1.0 - sse / sst if sst > 0 else float("nan")


def train_autoencoder(
    config: AutoencoderConfig,
    x_train: NDArray[np.floating],
    x_val: NDArray[np.floating],
    budget: TrainBudget,
    rng: np.random.Generator,
    progress: Progress | None = None,
) -> BottleneckFeatures:
    """Train an autoencoder on (N, T, 3) training windows; returns the feature map with the
    validation reconstruction R^2."""
    flat = np.asarray(x_train, dtype=np.float64).reshape(-1, 3)
    mean = flat.mean(axis=0)
    std = flat.std(axis=0) + 1e-6
    seed_torch(rng)
    model = ConvAutoencoder(config)
    features = BottleneckFeatures(config, model, mean, std, float("nan"), 0, 0)
    z_train = features._normalise(x_train)
    z_val = features._normalise(x_val)
    record = fit_comparison_model(
        model,
        (z_train, z_train),
        (z_val, z_val),
        nn.functional.mse_loss,
        config.learning_rate,
        budget,
        rng,
        keep="loss",
        progress=progress,
        label=f"ae{config.bottleneck}",
    )
    features.epochs_run = len(record.val_loss)
    features.best_epoch = record.best_epoch
    features.val_r2 = reconstruction_r2(x_val, features.reconstruct(x_val))
    return features
