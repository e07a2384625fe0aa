"""The streaming detector's model file header: the network's architecture and its metadata.

A detector model file (``.pt``) is a ``torch.save`` of a plain dict that
``torch.load(weights_only=True)`` reads without running code::

    {"format": "haptic-handover/detector-model", "version": 1,
     "header": "<JSON text>", "state_dict": {name: tensor}}

:class:`DetectorModelHeader` is that JSON header: the labels, sample rate, window and hop, the
input normalisation, the :class:`Architecture`, the training data and seeds, and the measured
accuracy (see docs/detector.md). :func:`state_shapes` gives the weights such a header's network
has, which the torch module (:mod:`perception.models.detector_net`) and the numpy kernel
(:mod:`perception.models.detector_kernel`) both follow.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from typing import Any

from perception.errors import ParameterError
from perception.gestures import LABELS

FORMAT = "haptic-handover/detector-model"
VERSION = 1

#: What a model file's header may ask for, at most: the window [samples], the layers, the
#: channels and kernel of a layer, the sample rate [Hz] (the detector's buffers and the
#: network's work follow from these, so a file cannot ask for gigabytes).
MAX_WINDOW_SAMPLES = 10_000
MAX_LAYERS = 16
MAX_LAYER_CHANNELS = 1024
MAX_KERNEL = 255
MAX_SAMPLE_RATE_HZ = 20_000.0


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

    def check_limits(self) -> None:
        """Raise ParameterError if the header asks for more than the stated limits
        (:data:`MAX_WINDOW_SAMPLES` and the others) or for a rate that is not a number."""
        arch = self.architecture
        if not (
            math.isfinite(self.sample_rate_hz) and 0 < self.sample_rate_hz <= MAX_SAMPLE_RATE_HZ
        ):
            raise ParameterError(
                "sample_rate_hz", self.sample_rate_hz, f"expected 0-{MAX_SAMPLE_RATE_HZ:g} Hz"
            )
        if not 1 <= self.window_samples <= MAX_WINDOW_SAMPLES:
            raise ParameterError(
                "window_samples", self.window_samples, f"expected 1-{MAX_WINDOW_SAMPLES}"
            )
        if not (math.isfinite(self.hop_s) and 0 < self.hop_s <= 10.0):
            raise ParameterError("hop_s", self.hop_s, "expected 0-10 s")
        if len(arch.channels) > MAX_LAYERS:
            raise ParameterError("channels", len(arch.channels), f"at most {MAX_LAYERS} layers")
        if max(arch.channels) > MAX_LAYER_CHANNELS:
            raise ParameterError("channels", arch.channels, f"at most {MAX_LAYER_CHANNELS}")
        if max(arch.kernels) > MAX_KERNEL or max(arch.strides) > self.window_samples:
            raise ParameterError(
                "kernels", arch.kernels, f"kernels <= {MAX_KERNEL}, strides <= the window"
            )

    @classmethod
    def from_json(cls, text: str) -> DetectorModelHeader:
        """The header of a model file's JSON text, checked against the stated limits."""
        d = json.loads(text)
        arch = d.pop("architecture")
        header = cls(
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
        header.check_limits()
        return header


def conv_padding(kernel: int) -> int:
    """Zero padding on each side of a layer's input: ``kernel // 2`` ("same" for odd kernels)."""
    return kernel // 2


def conv_output_length(length: int, kernel: int, stride: int) -> int:
    """Samples out of a convolution layer of ``length`` samples in (its padding included)."""
    return (length + 2 * conv_padding(kernel) - kernel) // stride + 1


def state_shapes(header: DetectorModelHeader) -> dict[str, tuple[int, ...]]:
    """The ``state_dict`` names and shapes of ``header``'s network (the torch module's)."""
    arch = header.architecture
    shapes: dict[str, tuple[int, ...]] = {}
    c_in, length = header.input_channels, header.window_samples
    for i, (c_out, k, s) in enumerate(zip(arch.channels, arch.kernels, arch.strides, strict=True)):
        shapes[f"convs.{i}.weight"] = (c_out, c_in, k)
        shapes[f"convs.{i}.bias"] = (c_out,)
        c_in, length = c_out, conv_output_length(length, k, s)
    shapes["head.weight"] = (len(header.labels), c_in * length)
    shapes["head.bias"] = (len(header.labels),)
    return shapes
