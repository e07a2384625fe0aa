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

Detecting needs no torch: :meth:`DetectorModel.load` reads the file with a restricted
unpickler that knows only a tensor's rebuild, float storages and ``OrderedDict`` (what a
``state_dict`` is made of; anything else falls back to ``torch.load(weights_only=True)``),
and :meth:`DetectorModel.predict_window` runs in numpy. The torch module
(:mod:`perception.models.detector_net`) is built on first use of :attr:`DetectorModel.net`
(training, :meth:`DetectorModel.predict_proba`, saving).
"""

from __future__ import annotations

import collections
import json
import math
import pickle
import zipfile
from dataclasses import asdict, dataclass, field
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from perception.errors import ModelFileError, ParameterError
from perception.gestures import LABELS

if TYPE_CHECKING:
    import torch

    from perception.models.detector_net import DetectorNet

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


class DetectorModel:
    """A trained window classifier for :class:`perception.detector.GestureDetector`.

    Holds its weights either as a torch module (``net``: training, batch inference) or, as
    loaded from a file, as float32 arrays that the numpy window kernel runs without torch;
    ``net`` is built from the arrays on first use, and from then on it is the weights.
    """

    def __init__(
        self,
        header: DetectorModelHeader,
        net: DetectorNet | None = None,
        state: dict[str, np.ndarray] | None = None,
    ) -> None:
        if tuple(header.labels) != LABELS:
            raise ModelFileError(f"model labels {header.labels} differ from {LABELS}")
        c = header.input_channels
        if c not in (3, 6):
            raise ModelFileError(f"input_channels must be 3 or 6, not {c}")
        scale = np.asarray(header.input_scale, dtype=np.float32)
        if scale.shape != (c,) or not np.all(np.isfinite(scale)) or np.any(scale <= 0):
            raise ModelFileError(f"input_scale must be {c} positive numbers: {scale}")
        self.header = header
        self._inv_scale_np = (1.0 / scale).astype(np.float32)
        self._net: DetectorNet | None = None
        self._state: dict[str, np.ndarray] | None = None
        if state is not None:
            shapes = state_shapes(header)
            got = {k: tuple(np.shape(v)) for k, v in state.items()}
            wrong = [
                f"{k} {got.get(k, 'missing')} (needs {shapes.get(k, 'none')})"
                for k in sorted(set(shapes) | set(got))
                if got.get(k) != shapes.get(k)
            ]
            if wrong:
                raise ModelFileError(f"weights do not fit the architecture: {', '.join(wrong[:3])}")
            self._state = {k: np.ascontiguousarray(v, dtype=np.float32) for k, v in state.items()}
        elif net is not None:
            self._net = net
        else:
            self._net = self._new_net()
        if self._net is not None:
            self._net.eval()
        self._kernel: _WindowKernel | None = None

    def _new_net(self) -> DetectorNet:
        from perception.models.detector_net import DetectorNet

        h = self.header
        return DetectorNet(h.architecture, h.window_samples, len(LABELS), h.input_channels)

    @property
    def net(self) -> DetectorNet:
        """The torch module (imports torch; built from the loaded weights on first use)."""
        if self._net is None:
            import torch

            assert self._state is not None
            # Normal tensors even when first used under inference_mode: training steps need
            # version counters (and so does the kernel's staleness check).
            with torch.inference_mode(False):
                net = self._new_net()
                state = {k: torch.from_numpy(v.copy()) for k, v in self._state.items()}
                net.load_state_dict(state)
            net.eval()
            self._net, self._state, self._kernel = net, None, None
        return self._net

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
        import torch

        inv_scale = torch.from_numpy(self._inv_scale_np).view(1, self.input_channels, 1)
        return self.net(windows_sensor.transpose(1, 2) * inv_scale)

    def predict_proba(self, windows_sensor: np.ndarray) -> np.ndarray:
        """Return (N, 5) class probabilities (:data:`LABELS` order) of (N, W, C) windows of
        sensor-frame force [N] (C = 3) or force and torque [N, Nm] (C = 6)."""
        import torch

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
        weights; with a torch module it is rebuilt whenever a parameter changed
        (``load_state_dict``, a training step: torch counts in-place writes in
        ``Tensor._version``).
        """
        if window_sensor.shape != (self.window_samples, self.input_channels):
            raise ParameterError(
                "window_sensor",
                window_sensor.shape,
                f"expected ({self.window_samples}, {self.input_channels})",
            )
        kernel = self._kernel
        if kernel is None or not kernel.current():
            kernel = self._kernel = self._build_kernel()
        return kernel(window_sensor)

    def _build_kernel(self) -> _WindowKernel:
        if self._net is None:
            assert self._state is not None
            return _WindowKernel(self.header, self._state)
        params = tuple(self._net.parameters())
        versions = tuple(t._version for t in params)
        state = {k: v.detach().numpy() for k, v in self._net.state_dict().items()}
        return _WindowKernel(self.header, state, params, versions)

    def save(self, path: str | Path) -> None:
        """Write the model file (weights and JSON header) to ``path``."""
        import torch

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
            payload = _read_state_file(p)
        except _Unsupported:  # a file this reader does not know: torch's own (restricted) one
            import torch

            try:
                payload = torch.load(p, map_location="cpu", weights_only=True)
            except Exception as exc:  # torch raises many kinds for a damaged file
                raise ModelFileError(
                    f"{p}: not a readable model file ({type(exc).__name__})"
                ) from exc
        except Exception as exc:  # zip, pickle and buffer errors of a damaged file
            raise ModelFileError(f"{p}: not a readable model file ({type(exc).__name__})") from exc
        if not isinstance(payload, dict) or payload.get("format") != FORMAT:
            raise ModelFileError(f"{p}: not a detector model file (format {FORMAT!r} expected)")
        if payload.get("version") != VERSION:
            raise ModelFileError(
                f"{p}: model file version {payload.get('version')!r}, expected {VERSION}"
            )
        try:
            header = DetectorModelHeader.from_json(str(payload["header"]))
            state = {str(k): _as_array(v) for k, v in dict(payload["state_dict"]).items()}
            model = cls(header, state=state)
        except Exception as exc:
            raise ModelFileError(f"{p}: corrupt model header or weights ({exc})") from exc
        for name, array in state.items():
            if not np.all(np.isfinite(array)):
                raise ModelFileError(f"{p}: weights {name!r} are not finite")
        return model


# -- reading a torch.save'd state without torch ---------------------------------------------


class _Unsupported(Exception):
    """The file holds something the restricted reader does not know (torch reads it)."""


_STORAGE_DTYPES: dict[str, type[np.generic]] = {
    "FloatStorage": np.float32,
    "DoubleStorage": np.float64,
}


class _Storage:
    """A ``torch.<dtype>Storage`` named in the pickle: only its dtype matters here."""

    def __init__(self, dtype: type[np.generic]) -> None:
        self.dtype = dtype


def _rebuild_tensor_v2(
    storage: np.ndarray,
    offset: int,
    size: tuple[int, ...],
    stride: tuple[int, ...],
    requires_grad: bool = False,
    backward_hooks: Any = None,
    metadata: Any = None,
) -> np.ndarray:
    """What ``torch._utils._rebuild_tensor_v2`` builds, as a numpy array (a copy)."""
    del requires_grad, backward_hooks, metadata
    itemsize = storage.itemsize
    end = offset + sum((n - 1) * st for n, st in zip(size, stride, strict=True)) + 1
    if offset < 0 or (math.prod(size) > 0 and end > storage.size):
        raise pickle.UnpicklingError("a tensor reaches beyond its storage")
    view = np.lib.stride_tricks.as_strided(
        storage[offset:], shape=tuple(size), strides=tuple(st * itemsize for st in stride)
    )
    return np.array(view)


class _StateUnpickler(pickle.Unpickler):
    """Only what a ``state_dict`` in a plain dict is made of; anything else is
    :class:`_Unsupported` (never imported, never called)."""

    def __init__(self, file: Any, archive: zipfile.ZipFile, prefix: str, little: bool) -> None:
        super().__init__(file)
        self._archive, self._prefix, self._little = archive, prefix, little

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) == ("torch._utils", "_rebuild_tensor_v2"):
            return _rebuild_tensor_v2
        if (module, name) == ("collections", "OrderedDict"):
            return collections.OrderedDict
        if module == "torch" and name in _STORAGE_DTYPES:
            return _Storage(_STORAGE_DTYPES[name])
        raise _Unsupported(f"{module}.{name}")

    def persistent_load(self, pid: Any) -> np.ndarray:
        if not (isinstance(pid, tuple) and len(pid) == 5 and pid[0] == "storage"):
            raise _Unsupported(f"persistent id {pid!r}")
        storage_type, key, _location, numel = pid[1:]
        if not isinstance(storage_type, _Storage):
            raise _Unsupported(f"storage {storage_type!r}")
        dtype = np.dtype(storage_type.dtype).newbyteorder("<" if self._little else ">")
        data = self._archive.read(f"{self._prefix}/data/{key}")
        array = np.frombuffer(data, dtype=dtype, count=int(numel))
        return array.astype(array.dtype.newbyteorder("="))


def _read_state_file(path: Path) -> Any:
    """The object a ``torch.save`` zip file holds, tensors as numpy arrays."""
    if not zipfile.is_zipfile(path):
        raise _Unsupported("not a zip archive (an old torch format)")
    with zipfile.ZipFile(path) as archive:
        pickles = [n for n in archive.namelist() if n.endswith("/data.pkl")]
        if len(pickles) != 1:
            raise pickle.UnpicklingError("no single data.pkl in the archive")
        prefix = pickles[0][: -len("/data.pkl")]
        names = set(archive.namelist())
        order = f"{prefix}/byteorder"
        little = archive.read(order).decode().strip() != "big" if order in names else True
        with archive.open(pickles[0]) as file:
            return _StateUnpickler(file, archive, prefix, little).load()


def _as_array(value: Any) -> np.ndarray:
    if isinstance(value, np.ndarray):
        return value
    return np.asarray(value.detach().cpu().numpy())  # a tensor from torch.load


class _WindowKernel:
    """:class:`DetectorNet`'s forward pass for one window, in numpy (float32, as torch).

    Each convolution is one matrix product: the layer's input sits time-major ``(L, C)`` in a
    zero-padded buffer, and a strided view of it ``(L_out, k * C)`` (no copy: a window's ``k``
    rows of ``C`` channels are contiguous) multiplies the weights rearranged to ``(k * C,
    C_out)``; bias and ReLU write straight into the next layer's padded buffer. The head's
    weights are permuted to the time-major flattening.
    """

    def __init__(
        self,
        header: DetectorModelHeader,
        state: dict[str, np.ndarray],
        params: tuple[Any, ...] = (),
        versions: tuple[int, ...] = (),
    ) -> None:
        self._params = params
        self._versions = versions
        length = header.window_samples
        self._inv_scale = (1.0 / np.asarray(header.input_scale, dtype=np.float32))[None, :]
        arch = header.architecture
        c_out = header.input_channels
        # Per layer: its padded time-major input (L + 2p, C_in) and the strided view of it.
        padded: list[np.ndarray] = []
        views: list[np.ndarray] = []
        lengths = [length]
        for i, (s, k) in enumerate(zip(arch.strides, arch.kernels, strict=True)):
            c_out, c_in, _ = state[f"convs.{i}.weight"].shape
            p = conv_padding(k)
            l_out = conv_output_length(length, k, s)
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
        n_layers = len(arch.strides)
        self._first = padded[0]
        self._layers: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        for i in range(n_layers):
            weight = np.asarray(state[f"convs.{i}.weight"], dtype=np.float32)  # (C_out, C_in, k)
            n_out, n_in, k = weight.shape
            w = np.ascontiguousarray(weight.transpose(2, 1, 0).reshape(k * n_in, n_out))
            bias = np.array(state[f"convs.{i}.bias"], dtype=np.float32)
            out = np.empty((lengths[i + 1], n_out), dtype=np.float32)
            relu_out = padded[i + 1] if i + 1 < n_layers else out  # the next layer's input
            self._layers.append((views[i], w, bias, out, relu_out))
        head = np.asarray(state["head.weight"], dtype=np.float32)  # (n_labels, C * L)
        n = head.shape[0]
        self._head = np.ascontiguousarray(
            head.reshape(n, c_out, length).transpose(0, 2, 1).reshape(n, length * c_out)
        )
        self._head_bias = np.array(state["head.bias"], dtype=np.float32)
        self._last = self._layers[-1][4]

    def current(self) -> bool:
        """The weights are still the ones this kernel copied: no in-place write to any of
        the torch module's parameters since (``net.parameters()`` itself would cost ~30 us a
        call: the tensors are kept). A parameter *replaced* by a new tensor is not seen; the
        model never does that. Weights loaded as arrays never change: always current.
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
    return int(sum(math.prod(shape) for shape in state_shapes(model.header).values()))
