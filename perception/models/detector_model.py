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
        self._kernel: _WindowKernel | None = None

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
        """Return the (5,) class probabilities of one (W, C) float32 window: the numbers of
        ``predict_proba(window[None])[0]`` to float32 rounding (about 1e-7), at less than half
        its cost: the detector's hot path, in eval mode (no dropout). Not reentrant (one set of
        preallocated buffers per model).

        The network runs in numpy (:class:`_WindowKernel`): for one window torch's convolution
        costs ~290 us here, mostly per-call overhead around a 0.7 M multiply-add network, and
        im2col views with one small matrix product per layer ~130 us. The kernel copies the
        weights; it is rebuilt whenever a parameter changed (``load_state_dict``, a training
        step: torch counts in-place writes in ``Tensor._version``).
        """
        if window_sensor.shape != (self.window_samples, self.input_channels):
            raise ParameterError(
                "window_sensor",
                window_sensor.shape,
                f"expected ({self.window_samples}, {self.input_channels})",
            )
        kernel = self._kernel
        if kernel is None or not kernel.current():
            kernel = self._kernel = _WindowKernel(self.net, self.header)
        return kernel(window_sensor)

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


class _WindowKernel:
    """:class:`DetectorNet`'s forward pass for one window, in numpy (float32, as torch).

    Each convolution is one matrix product: the layer's input sits time-major ``(L, C)`` in a
    zero-padded buffer, and a strided view of it ``(L_out, k * C)`` (no copy: a window's ``k``
    rows of ``C`` channels are contiguous) multiplies the weights rearranged to ``(k * C,
    C_out)``; bias and ReLU write straight into the next layer's padded buffer. The head's
    weights are permuted to the time-major flattening.
    """

    def __init__(self, net: DetectorNet, header: DetectorModelHeader) -> None:
        self._params = tuple(net.parameters())
        self._versions = tuple(t._version for t in self._params)
        length = header.window_samples
        self._inv_scale = (1.0 / np.asarray(header.input_scale, dtype=np.float32))[None, :]
        convs = [cast(nn.Conv1d, m) for m in net.convs]
        c_out = header.input_channels
        # Per layer: its padded time-major input (L + 2p, C_in) and the strided view of it.
        padded: list[np.ndarray] = []
        views: list[np.ndarray] = []
        lengths = [length]
        for conv in convs:
            c_out, c_in, k = conv.weight.shape
            s, p = int(conv.stride[0]), int(conv.padding[0])
            l_out = (length + 2 * p - k) // s + 1
            buf = np.zeros((length + 2 * p, c_in), dtype=np.float32)
            row, col = buf.strides
            padded.append(buf[p : p + length])
            views.append(
                np.lib.stride_tricks.as_strided(
                    buf, shape=(l_out, k * c_in), strides=(row * s, col), writeable=False
                )
            )
            length = l_out
            lengths.append(length)
        self._first = padded[0]
        self._layers: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        for i, conv in enumerate(convs):
            weight = conv.weight.detach().numpy()  # (C_out, C_in, k)
            n_out, n_in, k = weight.shape
            w = np.ascontiguousarray(weight.transpose(2, 1, 0).reshape(k * n_in, n_out))
            bias = (
                conv.bias.detach().numpy().copy()
                if conv.bias is not None
                else np.zeros(n_out, dtype=np.float32)
            )
            out = np.empty((lengths[i + 1], n_out), dtype=np.float32)
            relu_out = padded[i + 1] if i + 1 < len(convs) else out  # the next layer's input
            self._layers.append((views[i], w, bias, out, relu_out))
        head = net.head.weight.detach().numpy()  # (n_labels, C * L), channel-major
        n = head.shape[0]
        self._head = np.ascontiguousarray(
            head.reshape(n, c_out, length).transpose(0, 2, 1).reshape(n, length * c_out)
        )
        self._head_bias = net.head.bias.detach().numpy().copy()
        self._last = self._layers[-1][4]

    def current(self) -> bool:
        """The weights are still the ones this kernel copied: no in-place write to any of
        them since (``net.parameters()`` itself would cost ~30 us a call: the tensors are
        kept). A parameter *replaced* by a new tensor is not seen; the model never does that.
        """
        return all(t._version == v for t, v in zip(self._params, self._versions, strict=True))

    def __call__(self, window_sensor: np.ndarray) -> np.ndarray:
        np.multiply(window_sensor, self._inv_scale, out=self._first)
        for cols, w, bias, out, relu_out in self._layers:
            np.matmul(cols, w, out=out)
            out += bias
            np.maximum(out, 0.0, out=relu_out)
        z = self._head @ self._last.reshape(-1)
        z += self._head_bias
        z -= z.max()  # softmax
        np.exp(z, out=z)
        z /= z.sum()
        return z.astype(np.float64)


def default_model_path() -> Path:
    """Return the path of the model shipped in the package."""
    return Path(str(resources.files("perception.models").joinpath(DEFAULT_MODEL_FILE)))


def load_default_detector_model() -> DetectorModel:
    """Return the shipped detector model (perception/models/default_detector.pt)."""
    return DetectorModel.load(default_model_path())


def n_parameters(model: DetectorModel) -> int:
    """Return the number of trainable weights of ``model``."""
    return int(sum(math.prod(p.shape) for p in model.net.parameters()))
