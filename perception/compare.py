"""The paper's comparison (Sections III-V): 11 models trained and tested on one dataset.

Feature sets ``manual``, ``pca``, ``ica``, ``ae60``, ``ae100`` each feed a decision tree and an
SVM; the CNN reads the raw force windows. Everything is fitted on the training windows,
hyperparameters are chosen on the validation windows, and accuracy and confusion matrices are
measured on the test windows (held-out subjects). :class:`ComparisonBudget` sets every
training budget, so a test can run the same code paths in seconds.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from perception.errors import ParameterError
from perception.features.autoencoder import (
    AutoencoderConfig,
    BottleneckFeatures,
    train_autoencoder,
)
from perception.features.manual import ManualFeatureScaler, manual_features
from perception.features.projection import Projection, fit_ica, fit_pca
from perception.gestures import LABELS
from perception.models.classic import ClassicBudget, Selected, select_svm, select_tree
from perception.models.cnn import CnnConfig, SearchBudget, SearchResult, search_cnn
from perception.models.comparison_training import TrainBudget

FEATURE_SETS: tuple[str, ...] = ("manual", "pca", "ica", "ae60", "ae100")
ALGORITHMS: tuple[str, ...] = ("tree", "svm")
#: The paper's Table III test accuracies (its two-subject real data), for the report.
PAPER_ACCURACY: dict[str, dict[str, float]] = {
    "manual": {"tree": 0.63, "svm": 0.66},
    "pca": {"tree": 0.57, "svm": 0.67},
    "ica": {"tree": 0.68, "svm": 0.68},
    "ae60": {"tree": 0.67, "svm": 0.70},
    "ae100": {"tree": 0.51, "svm": 0.76},
    "raw": {"cnn": 0.81},
}

Progress = Callable[[str], None]


class Windows(Protocol):
    """What the comparison needs of a window set: forces (N, 300, 3) [N] and labels (N,)."""

    @property
    def x(self) -> NDArray[Any]: ...

    @property
    def y(self) -> NDArray[Any]: ...


@dataclass(frozen=True)
class ComparisonBudget:
    """Training budgets of the comparison (see :meth:`full` and :meth:`quick`)."""

    autoencoder: TrainBudget = TrainBudget(max_epochs=50, patience=6, batch_size=32)
    #: Training windows the autoencoders see (a seeded subsample); None: all of them.
    autoencoder_windows: int | None = 2000
    autoencoder_filters: int = 128
    autoencoder_learning_rate: float = 1e-4
    cnn: SearchBudget = SearchBudget()
    #: Training windows the CNN search sees (a seeded subsample); None: all of them.
    cnn_windows: int | None = None
    classic: ClassicBudget = ClassicBudget()
    n_components: int = 15

    def __post_init__(self) -> None:
        if self.autoencoder_windows is not None and self.autoencoder_windows < 2:
            raise ParameterError("autoencoder_windows", self.autoencoder_windows, ">= 2 or None")
        if self.cnn_windows is not None and self.cnn_windows < 5:
            raise ParameterError("cnn_windows", self.cnn_windows, ">= 5 or None")
        if not 1 <= self.n_components <= 41:
            raise ParameterError("n_components", self.n_components, "in [1, 41]")

    @classmethod
    def full(cls) -> ComparisonBudget:
        """The full run (under an hour on two shared cores for ~5000 training windows)."""
        return cls()

    @classmethod
    def quick(cls) -> ComparisonBudget:
        """Smaller budgets, the same code paths (a few minutes)."""
        candidates = tuple(
            CnnConfig(
                filters=c.filters,
                kernel_size=c.kernel_size,
                dropout=c.dropout,
                learning_rate=max(c.learning_rate, 1e-3),
            )
            for c in SearchBudget().candidates
        )
        return cls(
            autoencoder=TrainBudget(max_epochs=8, patience=3, batch_size=64),
            autoencoder_windows=800,
            autoencoder_filters=32,
            autoencoder_learning_rate=1e-3,
            cnn=SearchBudget(
                round_one=TrainBudget(max_epochs=3, patience=3, batch_size=64),
                round_two=TrainBudget(max_epochs=4, patience=4, batch_size=64),
                n_round_two=2,
                candidates=candidates,
            ),
            cnn_windows=1500,
            classic=ClassicBudget(
                tree_grid={"max_depth": (4, 8, None), "min_samples_leaf": (1, 10)},
                svm_grid=(
                    {"kernel": ("linear",), "C": (1.0,)},
                    {"kernel": ("rbf",), "C": (1.0, 10.0), "gamma_factor": (1.0,)},
                ),
                svm_search_windows=800,
            ),
        )


@dataclass
class FeaturePipeline:
    """Fitted feature maps: force windows (N, 300, 3) [N] -> each feature set's matrix."""

    scaler: ManualFeatureScaler
    pca: Projection
    ica: Projection
    autoencoders: dict[str, BottleneckFeatures]
    #: Bottleneck codes are mapped to [0, 1] on the training set, like the manual features.
    code_scalers: dict[str, ManualFeatureScaler]

    def transform(self, windows_sensor_n: NDArray[np.floating]) -> dict[str, NDArray[np.float64]]:
        """Return {feature set: (N, D) features} for the five reduced feature sets."""
        manual = self.scaler.transform(manual_features(windows_sensor_n))
        out = {
            "manual": manual,
            "pca": self.pca.transform(manual),
            "ica": self.ica.transform(manual),
        }
        for name, ae in self.autoencoders.items():
            out[name] = ae.transform(windows_sensor_n)
        return out


@dataclass
class ComparisonResult:
    """Accuracies, confusion matrices and the fitted models of one comparison."""

    accuracy: dict[str, dict[str, float]]
    confusion: dict[str, list[list[int]]]
    n_train: int
    n_val: int
    n_test: int
    pca_variance_kept: float
    ae_r2: dict[str, float]
    selected: dict[str, dict[str, Any]]
    cnn_search: dict[str, Any]
    features: FeaturePipeline
    classifiers: dict[str, Selected]
    cnn: SearchResult
    best: dict[str, str] = field(default_factory=dict)

    def predict(self, model_key: str, windows_sensor_n: NDArray[np.floating]) -> NDArray[np.int64]:
        """Return (N,) label indices of ``"<feature>/<algorithm>"`` (e.g. ``"raw/cnn"``)."""
        if model_key == "raw/cnn":
            return self.cnn.model.predict(windows_sensor_n)
        if model_key not in self.classifiers:
            raise ParameterError("model_key", model_key, f"one of {sorted(self.confusion)}")
        feature = model_key.split("/")[0]
        return self.classifiers[model_key].predict(
            self.features.transform(windows_sensor_n)[feature]
        )

    def predict_all(self, windows_sensor_n: NDArray[np.floating]) -> dict[str, NDArray[np.int64]]:
        """Return {model key: (N,) label indices} of all 11 models."""
        feats = self.features.transform(windows_sensor_n)
        out = {k: s.predict(feats[k.split("/")[0]]) for k, s in self.classifiers.items()}
        out["raw/cnn"] = self.cnn.model.predict(windows_sensor_n)
        return out

    def to_json(self) -> dict[str, Any]:
        """The JSON object of ``handover compare --json``."""
        return {
            "accuracy": self.accuracy,
            "confusion": self.confusion,
            "labels": list(LABELS),
            "n_test": self.n_test,
            "n_train": self.n_train,
            "n_val": self.n_val,
            "best": self.best,
            "pca_variance_kept": self.pca_variance_kept,
            "ae_r2": self.ae_r2,
            "selected": self.selected,
            "cnn_search": self.cnn_search,
            "paper_accuracy": PAPER_ACCURACY,
        }


def confusion_matrix(y_true: NDArray[np.integer], y_pred: NDArray[np.integer]) -> list[list[int]]:
    """Return the 5x5 confusion matrix (rows actual, columns predicted, LABELS order)."""
    from sklearn.metrics import confusion_matrix as sk_confusion

    m = sk_confusion(y_true, y_pred, labels=list(range(len(LABELS))))
    return [[int(v) for v in row] for row in m]


def _check_windows(name: str, windows: Windows) -> None:
    x, y = windows.x, windows.y
    if x.ndim != 3 or x.shape[2] != 3 or y.shape != (x.shape[0],):
        raise ParameterError(name, x.shape, "windows must be x (N, T, 3) with y (N,)")
    if x.shape[0] < len(LABELS) or np.any(y < 0) or np.any(y >= len(LABELS)):
        raise ParameterError(name, x.shape[0], "need labelled windows (labels 0-4), >= 5")


def fit_features(
    train: Windows,
    val: Windows,
    budget: ComparisonBudget,
    seed: int,
    say: Progress,
) -> FeaturePipeline:
    """Fit the manual-feature scaler, PCA, ICA and both autoencoders on the training set."""
    manual_train = manual_features(train.x)
    scaler = ManualFeatureScaler().fit(manual_train)
    scaled = scaler.transform(manual_train)
    pca = fit_pca(scaled, budget.n_components)
    ica = fit_ica(scaled, budget.n_components, seed)
    say(f"manual features, PCA (variance kept {pca.variance_kept:.3f}) and ICA fitted")
    x_ae = train.x
    if budget.autoencoder_windows is not None and len(train.y) > budget.autoencoder_windows:
        pick = np.random.default_rng([seed, 11]).choice(
            len(train.y), budget.autoencoder_windows, replace=False
        )
        x_ae = train.x[np.sort(pick)]
    autoencoders = {}
    code_scalers = {}
    for k, dim in enumerate((60, 100)):
        config = AutoencoderConfig(
            bottleneck=dim,
            filters=budget.autoencoder_filters,
            window_samples=train.x.shape[1],
            learning_rate=budget.autoencoder_learning_rate,
        )
        ae = train_autoencoder(
            config, x_ae, val.x, budget.autoencoder, np.random.default_rng([seed, 20 + k]), say
        )
        say(f"ae{dim}: {ae.epochs_run} epochs (best {ae.best_epoch}), val R^2 {ae.val_r2:.3f}")
        autoencoders[f"ae{dim}"] = ae
        code_scalers[f"ae{dim}"] = ManualFeatureScaler().fit(ae.transform(train.x))
    return FeaturePipeline(scaler, pca, ica, autoencoders, code_scalers)


def compare_models(
    train: Windows,
    val: Windows,
    test: Windows,
    budget: ComparisonBudget | None = None,
    seed: int = 0,
    progress: Progress | None = None,
) -> ComparisonResult:
    """Train the 11 models on ``train``, select on ``val``, and score them on ``test``."""
    b = budget if budget is not None else ComparisonBudget()
    say: Progress = progress if progress is not None else (lambda _msg: None)
    for name, ws in (("train", train), ("val", val), ("test", test)):
        _check_windows(name, ws)
    features = fit_features(train, val, b, seed, say)
    f_train = features.transform(train.x)
    f_val = features.transform(val.x)
    f_test = features.transform(test.x)
    accuracy: dict[str, dict[str, float]] = {}
    confusion: dict[str, list[list[int]]] = {}
    classifiers: dict[str, Selected] = {}
    for k, name in enumerate(FEATURE_SETS):
        tree = select_tree(f_train[name], train.y, f_val[name], val.y, b.classic, seed)
        svm = select_svm(
            f_train[name],
            train.y,
            f_val[name],
            val.y,
            b.classic,
            np.random.default_rng([seed, 30 + k]),
            seed,
        )
        accuracy[name] = {}
        for chosen in (tree, svm):
            pred = chosen.predict(f_test[name])
            key = f"{name}/{chosen.algorithm}"
            classifiers[key] = chosen
            accuracy[name][chosen.algorithm] = float(np.mean(pred == test.y))
            confusion[key] = confusion_matrix(test.y, pred)
        say(
            f"{name}: tree {accuracy[name]['tree']:.3f} ({tree.params}), "
            f"svm {accuracy[name]['svm']:.3f} ({svm.params})"
        )
    x_cnn, y_cnn = train.x, train.y
    if b.cnn_windows is not None and len(train.y) > b.cnn_windows:
        pick = np.sort(
            np.random.default_rng([seed, 12]).choice(len(train.y), b.cnn_windows, replace=False)
        )
        x_cnn, y_cnn = train.x[pick], train.y[pick]
    search = search_cnn(x_cnn, y_cnn, val.x, val.y, b.cnn, np.random.default_rng([seed, 40]), say)
    pred = search.model.predict(test.x)
    accuracy["raw"] = {"cnn": float(np.mean(pred == test.y))}
    confusion["raw/cnn"] = confusion_matrix(test.y, pred)
    say(f"raw/cnn: test accuracy {accuracy['raw']['cnn']:.3f}")
    best = {
        algo: max(
            (f"{f}/{algo}" for f in FEATURE_SETS), key=lambda key: accuracy[key.split("/")[0]][algo]
        )
        for algo in ALGORITHMS
    }
    best["network"] = "raw/cnn"
    return ComparisonResult(
        accuracy=accuracy,
        confusion=confusion,
        n_train=int(len(train.y)),
        n_val=int(len(val.y)),
        n_test=int(len(test.y)),
        pca_variance_kept=features.pca.variance_kept,
        ae_r2={k: ae.val_r2 for k, ae in features.autoencoders.items()},
        selected={
            k: {"params": s.params, "val_accuracy": s.val_accuracy, "n_tried": s.n_tried}
            for k, s in classifiers.items()
        },
        cnn_search={
            "rotate_augment": b.cnn.rotate_augment,
            "config": search.config.to_dict(),
            "val_loss": search.best_val_loss,
            "val_accuracy": search.best_val_accuracy,
            "round_one": [{"config": c.to_dict(), "val_accuracy": a} for c, a in search.round_one],
            "round_two": [{"config": c.to_dict(), "val_loss": v} for c, v in search.round_two],
        },
        features=features,
        classifiers=classifiers,
        cnn=search,
        best=best,
    )
