"""The gesture CNN learns (overfits a tiny set) and the two-round search keeps its best."""

import numpy as np
import pytest
import torch

from perception.errors import ParameterError
from perception.models.cnn import (
    CnnConfig,
    GestureCnn,
    SearchBudget,
    normalisation,
    rotation_augment,
    search_cnn,
    train_cnn,
)
from perception.models.comparison_training import TrainBudget

torch.set_num_threads(1)


def _tiny_set(n_per_class: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Five visibly different signal shapes, one per label index, plus noise."""
    t_s = np.arange(300) / 500.0
    shapes = [
        np.zeros_like(t_s),
        np.exp(-(((t_s - 0.3) / 0.02) ** 2)) * 4.0,
        np.clip((t_s - 0.1) * 20.0, 0.0, 3.0),
        np.sin(2 * np.pi * 3.0 * t_s) * 2.0,
        np.sin(2 * np.pi * 15.0 * t_s) * 1.0,
    ]
    x, y = [], []
    for label, shape in enumerate(shapes):
        for _ in range(n_per_class):
            axes = np.stack([shape, 0.5 * shape, -shape], axis=1)
            x.append(axes + rng.normal(0.0, 0.1, axes.shape))
            y.append(label)
    return np.asarray(x, dtype=np.float32), np.asarray(y)


def test_cnn_overfits_a_tiny_set() -> None:
    rng = np.random.default_rng(10)
    x, y = _tiny_set(6, rng)
    config = CnnConfig(dropout=(0.0, 0.0, 0.0), learning_rate=1e-2)
    model, record = train_cnn(config, x, y, x, y, TrainBudget(60, 60, 10), rng)
    assert np.mean(model.predict(x) == y) == 1.0
    assert record.best_val_loss < record.val_loss[0]


def test_predict_proba_rows_are_distributions() -> None:
    model = GestureCnn(CnnConfig())
    p = model.predict_proba(np.random.default_rng(11).normal(size=(4, 300, 3)))
    assert p.shape == (4, 5)
    np.testing.assert_allclose(p.sum(axis=1), 1.0, rtol=1e-6)
    with pytest.raises(ParameterError):
        model.predict_proba(np.zeros((4, 300)))


def test_search_keeps_lowest_validation_loss_of_round_two() -> None:
    rng = np.random.default_rng(12)
    x, y = _tiny_set(4, rng)
    xv, yv = _tiny_set(2, rng)
    candidates = (
        CnnConfig(filters=4, dropout=(0.1, 0.1), learning_rate=1e-2),
        CnnConfig(filters=8, dropout=(0.1, 0.1, 0.1), learning_rate=1e-2),
        CnnConfig(filters=4, dropout=(0.1,), learning_rate=1e-3),
    )
    budget = SearchBudget(TrainBudget(4, 4, 10), TrainBudget(3, 3, 10), 2, candidates)
    result = search_cnn(x, y, xv, yv, budget, rng)
    assert len(result.round_one) == 3 and len(result.round_two) == 2
    assert result.best_val_loss == min(loss for _, loss in result.round_two)
    # Round two continues the round-one winners by validation accuracy.
    accuracies = sorted((acc for _, acc in result.round_one), reverse=True)
    chosen = {id(c) for c, _ in result.round_two}
    assert all(acc >= accuracies[1] for c, acc in result.round_one if id(c) in chosen)


def test_search_is_deterministic() -> None:
    x, y = _tiny_set(3, np.random.default_rng(13))
    budget = SearchBudget(
        TrainBudget(2, 2, 5), TrainBudget(2, 2, 5), 1, (CnnConfig(filters=4, dropout=(0.5,)),)
    )
    a = search_cnn(x, y, x, y, budget, np.random.default_rng(14))
    b = search_cnn(x, y, x, y, budget, np.random.default_rng(14))
    np.testing.assert_array_equal(a.model.predict_proba(x), b.model.predict_proba(x))


def test_rotation_augment_turns_each_window_rigidly_and_reproducibly() -> None:
    x = torch.from_numpy(np.random.default_rng(15).normal(size=(8, 300, 6)).astype(np.float32))
    a = rotation_augment(np.random.default_rng(16))(x)
    b = rotation_augment(np.random.default_rng(16))(x)
    torch.testing.assert_close(a, b)  # the same rng: the same rotations
    rotations = []
    for w, r in zip(x, a, strict=True):
        # One proper rotation per window, the same for force and torque: solve r = w q.
        q = torch.linalg.lstsq(w[:, :3].double(), r[:, :3].double()).solution
        torch.testing.assert_close(q.T @ q, torch.eye(3, dtype=torch.float64), atol=1e-4, rtol=0)
        assert float(torch.linalg.det(q)) == pytest.approx(1.0, abs=1e-4)
        torch.testing.assert_close(w[:, 3:].double() @ q, r[:, 3:].double(), atol=1e-4, rtol=0)
        rotations.append(q)
    assert not torch.allclose(rotations[0], rotations[1], atol=0.1)  # each window its own


def test_isotropic_normalisation_commutes_with_rotation() -> None:
    x = np.random.default_rng(17).normal([1.0, -2.0, 0.5], [1.0, 3.0, 0.2], size=(50, 300, 3))
    mean, std = normalisation(x, isotropic=True)
    np.testing.assert_array_equal(mean, np.zeros(3))
    assert std[0] == std[1] == std[2] == pytest.approx(np.sqrt(np.mean(x**2)), rel=1e-6)
    mean, std = normalisation(x, isotropic=False)
    np.testing.assert_allclose(mean, [1.0, -2.0, 0.5], atol=0.05)
    np.testing.assert_allclose(std, [1.0, 3.0, 0.2], rtol=0.05)


def test_bad_configs_are_parameter_errors() -> None:
    with pytest.raises(ParameterError):
        CnnConfig(kernel_size=4)
    with pytest.raises(ParameterError):
        CnnConfig(dropout=(1.0,))
    with pytest.raises(ParameterError):
        SearchBudget(n_round_two=0)
    with pytest.raises(ParameterError):
        TrainBudget(max_epochs=0, patience=1)
