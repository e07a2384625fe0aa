"""The streaming detector's model: its network's weights, loaded, run and saved.

A lean strided 1D CNN over one window of the sensor-frame contact force (600 ms x 3 axes at
500 Hz; a model may also take the 3 torques, ``input_channels = 6``): four
strided convolutions and a linear layer over the flattened, still time-ordered features, so the
network can tell what happens at the window's *end* (its training labels describe the end)
from what happened earlier. A few tens of thousands of weights: one window costs well under
0.5 ms on one core.

The model file and its JSON header: :mod:`perception.models.detector_header`.

Detecting needs no torch: :meth:`DetectorModel.load` reads the file without it
(:mod:`perception.models.torch_state_file`, which checks every tensor against its storage;
a file holding anything else is refused, never handed to ``torch.load``), and
:meth:`DetectorModel.predict_window` runs in numpy (:mod:`perception.models.detector_kernel`).
The torch module
(:mod:`perception.models.detector_net`) is built on first use of :attr:`DetectorModel.net`
(training, :meth:`DetectorModel.predict_proba`, saving).
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from perception.errors import ModelFileError, ParameterError
from perception.gestures import LABELS
from perception.models.detector_header import (
    FORMAT,
    VERSION,
    DetectorModelHeader,
    state_shapes,
)
from perception.models.detector_kernel import WindowKernel
from perception.models.torch_state_file import UnsupportedStateFile, as_array, read_state_file

if TYPE_CHECKING:
    import torch

    from perception.models.detector_net import DetectorNet

DEFAULT_MODEL_FILE = "default_detector.pt"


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
        self._kernel: WindowKernel | None = None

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

        The network runs in numpy (:class:`~perception.models.detector_kernel.WindowKernel`,
        whose docstring gives the costs). The kernel copies the weights; with a torch module
        it is rebuilt whenever a parameter changed (``load_state_dict``, a training step:
        torch counts in-place writes in ``Tensor._version``).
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

    def _build_kernel(self) -> WindowKernel:
        if self._net is None:
            assert self._state is not None
            return WindowKernel(self.header, self._state)
        params = tuple(self._net.parameters())
        versions = tuple(t._version for t in params)
        state = {k: v.detach().numpy() for k, v in self._net.state_dict().items()}
        return WindowKernel(self.header, state, params, versions)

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
            payload = read_state_file(p)
        except UnsupportedStateFile as exc:  # never handed to torch: its tensors go unchecked
            raise ModelFileError(
                f"{p}: not a detector model file ({exc}: only float32 weights in torch.save's "
                "zip format are read)"
            ) from exc
        except Exception as exc:  # zip, pickle and buffer errors of a damaged file
            raise ModelFileError(f"{p}: not a readable model file ({exc})") from exc
        return cls.from_payload(p, payload)

    @classmethod
    def from_payload(cls, p: Path, payload: object) -> DetectorModel:
        """The model of a model file's contents (``payload``, read from ``p``); raises
        ModelFileError if they are not a detector model of this format."""
        if not isinstance(payload, dict) or payload.get("format") != FORMAT:
            raise ModelFileError(f"{p}: not a detector model file (format {FORMAT!r} expected)")
        if payload.get("version") != VERSION:
            raise ModelFileError(
                f"{p}: model file version {payload.get('version')!r}, expected {VERSION}"
            )
        try:
            header = DetectorModelHeader.from_json(str(payload["header"]))
            state = {str(k): as_array(v) for k, v in dict(payload["state_dict"]).items()}
            model = cls(header, state=state)
        except Exception as exc:
            raise ModelFileError(f"{p}: corrupt model header or weights ({exc})") from exc
        for name, array in state.items():
            if not np.all(np.isfinite(array)):
                raise ModelFileError(f"{p}: weights {name!r} are not finite")
        return model


def default_model_path() -> Path:
    """Return the path of the model shipped in the package."""
    return Path(str(resources.files("perception.models").joinpath(DEFAULT_MODEL_FILE)))


def load_default_detector_model() -> DetectorModel:
    """Return the shipped detector model (perception/models/default_detector.pt)."""
    return DetectorModel.load(default_model_path())


def n_parameters(model: DetectorModel) -> int:
    """Return the number of trainable weights of ``model``."""
    return int(sum(math.prod(shape) for shape in state_shapes(model.header).values()))
