"""The streaming detector's network for one window, in numpy: the detector's 500 Hz path.

For one window torch's convolution costs ~290 us here, mostly per-call overhead around a
0.7 M multiply-add network; im2col views with one small matrix product per layer cost
~130 us, and a process that only detects never imports torch (about 2.6 s of start-up).
:class:`WindowKernel` gives the numbers of the torch module
(:class:`perception.models.detector_net.DetectorNet`) to float32 rounding (about 1e-7).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from perception.models.detector_header import (
    DetectorModelHeader,
    conv_output_length,
    conv_padding,
)


class WindowKernel:
    """:class:`DetectorNet`'s forward pass for one window, in numpy (float32, as torch).

    Each convolution is one matrix product: the layer's input sits time-major ``(L, C)`` in a
    zero-padded buffer, and a strided view of it ``(L_out, k * C)`` (no copy: a window's ``k``
    rows of ``C`` channels are contiguous) multiplies the weights rearranged to ``(k * C,
    C_out)``; bias and ReLU write straight into the next layer's padded buffer. The head's
    weights are permuted to the time-major flattening.

    ``state``: the weights by their ``state_dict`` names (copied); ``params`` and ``versions``:
    a torch module's parameters and their in-place write counts when copied (:meth:`current`).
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
