"""The convolutional autoencoder reconstructs smooth signals through its bottleneck."""

import numpy as np
import pytest
import torch

from perception.errors import ParameterError
from perception.features.autoencoder import (
    AutoencoderConfig,
    reconstruction_r2,
    train_autoencoder,
)
from perception.models.comparison_training import TrainBudget

torch.set_num_threads(1)


def _smooth_windows(n: int, rng: np.random.Generator) -> np.ndarray:
    t_s = np.arange(300)[None, :, None] / 500.0
    amp = rng.uniform(0.5, 5.0, (n, 1, 3))
    freq_hz = rng.uniform(0.5, 2.0, (n, 1, 3))
    phase = rng.uniform(0.0, 2 * np.pi, (n, 1, 3))
    return amp * np.sin(2 * np.pi * freq_hz * t_s + phase)


def test_autoencoder_reconstructs_smooth_signal() -> None:
    rng = np.random.default_rng(5)
    x = _smooth_windows(240, rng)
    config = AutoencoderConfig(bottleneck=60, filters=32, learning_rate=3e-3)
    ae = train_autoencoder(config, x[:200], x[200:], TrainBudget(25, 5, 32), rng)
    assert ae.val_r2 >= 0.9
    assert ae.transform(x[:7]).shape == (7, 60)
    assert reconstruction_r2(x[200:], ae.reconstruct(x[200:])) == pytest.approx(ae.val_r2)


def test_r2_of_perfect_and_mean_reconstruction() -> None:
    x = _smooth_windows(10, np.random.default_rng(6))
    assert reconstruction_r2(x, x) == 1.0
    assert reconstruction_r2(x, np.broadcast_to(x.mean(axis=0), x.shape)) == pytest.approx(0.0)


def test_bad_configuration_and_shapes() -> None:
    with pytest.raises(ParameterError):
        AutoencoderConfig(window_samples=301)
    rng = np.random.default_rng(7)
    x = _smooth_windows(20, rng)
    ae = train_autoencoder(
        AutoencoderConfig(bottleneck=8, filters=4), x[:16], x[16:], TrainBudget(1, 1, 8), rng
    )
    with pytest.raises(ParameterError):
        ae.transform(np.zeros((2, 200, 3)))
