"""The streaming detector's network and its model file.

A lean strided 1D CNN over one window of the sensor-frame contact force (600 ms x 3 axes at
500 Hz; a model may also take the 3 torques, ``input_channels = 6``): four
strided convolutions and a linear layer over the flattened, still time-ordered features, so the
network can tell what happens at the window's *end* (its training labels describe the end)
from what happened earlier. A few tens of thousands of weights: one window costs well under
0.5 ms on one core.

Model file (``.pt``): a ``torch.save`` of a plain dict that ``torch.load(weights_only=True)``
reads without running code::

    {"format": "haptic-handover/detector-model", "version": 1,
     "header": "<JSON text>", "state_dict": {name: tensor}}

The JSON header holds the labels, sample rate, window and hop, the input normalisation, the
architecture, the training data and seeds, and the measured accuracy (see docs/detector.md).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, cast

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from perception.errors import ModelFileError, ParameterError
from perception.gestures import LABELS

FORMAT = "haptic-handover/detector-model"
VERSION = 1
DEFAULT_MODEL_FILE = "default_detector.pt"


@dataclass(frozen=True)
class Architecture:
    """Convolution stack: output channels, kernel sizes and strides per layer; dropout."""

    channels: tuple[int, ...] = (32, 32, 48, 48)
    kernels: tuple[int, ...] = (9, 5, 5, 5)
    strides: tuple[int, ...] = (3, 2, 2, 2)
    dropout: float = 0.2

    def __post_init__(self) -> None:
        n = len(self.channels)
        if n == 0 or len(self.kernels) != n or len(self.strides) != n:
            raise ParameterError("channels", self.channels, "channels/kernels/strides differ")
        for name in ("channels", "kernels", "strides"):
            if any(int(v) < 1 for v in getattr(self, name)):
                raise ParameterError(name, getattr(self, name), "all must be >= 1")
        if not 0.0 <= self.dropout < 1.0:
            raise ParameterError("dropout", self.dropout, "must be in [0, 1)")


class DetectorNet(nn.Module):
    """(B, C, W) normalised force (and torque) -> (B, n_labels) logits."""

    def __init__(
        self, arch: Architecture, window_samples: int, n_labels: int, in_channels: int = 3
    ) -> None:
        super().__init__()
        self.convs = nn.ModuleList()
        c_in, length = in_channels, window_samples
        for c_out, k, s in zip(arch.channels, arch.kernels, arch.strides, strict=True):
            self.convs.append(nn.Conv1d(c_in, c_out, k, stride=s, padding=k // 2))
            c_in, length = c_out, (length + 2 * (k // 2) - k) // s + 1
        self.dropout = arch.dropout
        self.head = nn.Linear(c_in * length, n_labels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # Functional calls: a module call's hook machinery would double the per-window cost.
        for module in self.convs:
            conv = cast(nn.Conv1d, module)
            x = F.relu(F.conv1d(x, conv.weight, conv.bias, conv.stride, conv.padding))  # type: ignore[arg-type]
        x = F.dropout(x.flatten(1), self.dropout, self.training)
        return F.linear(x, self.head.weight, self.head.bias)


@dataclass(frozen=True)
class DetectorModelHeader:
    """Everything about a model file except its weights (the JSON header)."""

    labels: tuple[str, ...] = LABELS
    sample_rate_hz: float = 500.0
    window_samples: int = 300
    hop_s: float = 0.02
    input_channels: int = 3  # 3: fx, fy, fz [N]; 6: and tx, ty, tz [Nm]
    input_scale: tuple[float, ...] = (1.0, 1.0, 1.0)  # network input = channel / scale
    architecture: Architecture = field(default_factory=Architecture)
    training: dict[str, Any] = field(default_factory=dict)
    accuracy: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=2, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> DetectorModelHeader:
        d = json.loads(text)
        arch = d.pop("architecture")
        return cls(
            labels=tuple(d.pop("labels")),
            sample_rate_hz=float(d.pop("sample_rate_hz")),
            window_samples=int(d.pop("window_samples")),
            hop_s=float(d.pop("hop_s")),
            input_channels=int(d.pop("input_channels")),
            input_scale=tuple(float(v) for v in d.pop("input_scale")),
            architecture=Architecture(
                channels=tuple(int(v) for v in arch["channels"]),
                kernels=tuple(int(v) for v in arch["kernels"]),
                strides=tuple(int(v) for v in arch["strides"]),
                dropout=float(arch["dropout"]),
            ),
            training=dict(d.pop("training")),
            accuracy=dict(d.pop("accuracy")),
        )


class DetectorModel:
    """A trained window classifier for :class:`perception.detector.GestureDetector`."""

    def __init__(self, header: DetectorModelHeader, net: DetectorNet | None = None) -> None:
        if tuple(header.labels) != LABELS:
            raise ModelFileError(f"model labels {header.labels} differ from {LABELS}")
        c = header.input_channels
        if c not in (3, 6):
            raise ModelFileError(f"input_channels must be 3 or 6, not {c}")
        scale = np.asarray(header.input_scale, dtype=np.float32)
        if scale.shape != (c,) or not np.all(np.isfinite(scale)) or np.any(scale <= 0):
            raise ModelFileError(f"input_scale must be {c} positive numbers: {scale}")
        self.header = header
        self.net = net or DetectorNet(header.architecture, header.window_samples, len(LABELS), c)
        self.net.eval()
        self._inv_scale = torch.from_numpy(1.0 / scale).view(1, c, 1)
        # predict_window's preallocated input: one window as (1, C, 1, W), shared with a tensor,
        # and views of the weights as 2-D convolutions (conv1d would add per-layer reshapes;
        # views, so a later load_state_dict or training step is seen).
        self._inv_scale_col = (1.0 / scale).reshape(c, 1)
        self._one = np.zeros((1, c, 1, header.window_samples), dtype=np.float32)
        self._one_t = torch.from_numpy(self._one)
        self._convs_2d = [
            (
                conv.weight.detach().unsqueeze(2),
                conv.bias,
                (1, conv.stride[0]),
                (0, conv.padding[0]),
            )
            for conv in (cast(nn.Conv1d, m) for m in self.net.convs)
        ]

    @property
    def window_samples(self) -> int:
        return self.header.window_samples

    @property
    def sample_rate_hz(self) -> float:
        return self.header.sample_rate_hz

    @property
    def input_channels(self) -> int:
        return self.header.input_channels

    def logits(self, windows_sensor: torch.Tensor) -> torch.Tensor:
        """Logits (N, 5) for (N, W, C) windows [N, Nm] (keeps the autograd graph)."""
        return self.net(windows_sensor.transpose(1, 2) * self._inv_scale)

    def predict_proba(self, windows_sensor: np.ndarray) -> np.ndarray:
        """Return (N, 5) class probabilities (:data:`LABELS` order) of (N, W, C) windows of
        sensor-frame force [N] (C = 3) or force and torque [N, Nm] (C = 6)."""
        x = np.asarray(windows_sensor, dtype=np.float32)
        shape = (self.window_samples, self.input_channels)
        if x.ndim != 3 or x.shape[1:] != shape:
            raise ParameterError("windows_sensor", x.shape, f"expected (N, {shape[0]}, {shape[1]})")
        with torch.inference_mode():
            p = torch.softmax(self.logits(torch.from_numpy(x)), dim=1)
        return p.numpy().astype(np.float64)

    def predict_window(self, window_sensor: np.ndarray) -> np.ndarray:
        """Return the (5,) class probabilities of one (W, C) float32 window, the same numbers as
        ``predict_proba(window[None])[0]`` (bit for bit: the same kernels) without its per-call
        checks, allocations and reshapes: the detector's hot path, in eval mode (no dropout).
        Not reentrant (one preallocated input buffer per model)."""
        if window_sensor.shape != (self.window_samples, self.input_channels):
            raise ParameterError(
                "window_sensor",
                window_sensor.shape,
                f"expected ({self.window_samples}, {self.input_channels})",
            )
        # The same float32 products as logits(): channel / scale, here into a contiguous buffer.
        np.multiply(window_sensor.T, self._inv_scale_col, out=self._one[0, :, 0])
        with torch.inference_mode():
            x = self._one_t
            for weight, bias, stride, padding in self._convs_2d:
                x = F.relu(F.conv2d(x, weight, bias, stride, padding))  # type: ignore[arg-type]
            logits = F.linear(x.flatten(1), self.net.head.weight, self.net.head.bias)
            p = torch.softmax(logits, dim=1)
        return p.numpy()[0].astype(np.float64)

    def save(self, path: str | Path) -> None:
        """Write the model file (weights and JSON header) to ``path``."""
        state = {k: v.detach().clone() for k, v in self.net.state_dict().items()}
        payload = {
            "format": FORMAT,
            "version": VERSION,
            "header": self.header.to_json(),
            "state_dict": state,
        }
        torch.save(payload, Path(path))

    @classmethod
    def load(cls, path: str | Path) -> DetectorModel:
        """Read a model file; raises ModelFileError if it is missing, truncated or corrupt."""
        p = Path(path)
        if not p.is_file():
            raise ModelFileError(f"{p}: no such model file")
        try:
            payload = torch.load(p, map_location="cpu", weights_only=True)
        except Exception as exc:  # torch raises many kinds for a damaged file
            raise ModelFileError(f"{p}: not a readable model file ({type(exc).__name__})") from exc
        if not isinstance(payload, dict) or payload.get("format") != FORMAT:
            raise ModelFileError(f"{p}: not a detector model file (format {FORMAT!r} expected)")
        if payload.get("version") != VERSION:
            raise ModelFileError(
                f"{p}: model file version {payload.get('version')!r}, expected {VERSION}"
            )
        try:
            header = DetectorModelHeader.from_json(str(payload["header"]))
            model = cls(header)
            model.net.load_state_dict(payload["state_dict"], strict=True)
        except ModelFileError:
            raise
        except Exception as exc:
            raise ModelFileError(f"{p}: corrupt model header or weights ({exc})") from exc
        for name, tensor in model.net.state_dict().items():
            if not torch.isfinite(tensor).all():
                raise ModelFileError(f"{p}: weights {name!r} are not finite")
        model.net.eval()
        return model


def default_model_path() -> Path:
    """Return the path of the model shipped in the package."""
    return Path(str(resources.files("perception.models").joinpath(DEFAULT_MODEL_FILE)))


def load_default_detector_model() -> DetectorModel:
    """Return the shipped detector model (perception/models/default_detector.pt)."""
    return DetectorModel.load(default_model_path())


def n_parameters(model: DetectorModel) -> int:
    """Return the number of trainable weights of ``model``."""
    return int(sum(math.prod(p.shape) for p in model.net.parameters()))
