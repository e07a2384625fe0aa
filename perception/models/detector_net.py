"""The detector's network as a torch module, for training and batch inference.

Imported only where torch is needed (training, ``DetectorModel.net``, ``predict_proba``): the
500 Hz path runs the same network in numpy (``detector_kernel.WindowKernel``), so a process
that only detects never imports torch (about 2.6 s of start-up here).
"""

from __future__ import annotations

from typing import cast

import torch
from torch import nn
from torch.nn import functional as F

from perception.models.detector_header import Architecture, conv_output_length, conv_padding


class DetectorNet(nn.Module):
    """(B, C, W) normalised force (and torque) -> (B, n_labels) logits."""

    def __init__(
        self, arch: Architecture, window_samples: int, n_labels: int, in_channels: int = 3
    ) -> None:
        super().__init__()
        self.convs = nn.ModuleList()
        c_in, length = in_channels, window_samples
        for c_out, k, s in zip(arch.channels, arch.kernels, arch.strides, strict=True):
            self.convs.append(nn.Conv1d(c_in, c_out, k, stride=s, padding=conv_padding(k)))
            c_in, length = c_out, conv_output_length(length, k, s)
        self.dropout = arch.dropout
        self.head = nn.Linear(c_in * length, n_labels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # Functional calls: a module call's hook machinery would double the per-window cost.
        for module in self.convs:
            conv = cast(nn.Conv1d, module)
            x = F.relu(F.conv1d(x, conv.weight, conv.bias, conv.stride, conv.padding))  # type: ignore[arg-type]
        x = F.dropout(x.flatten(1), self.dropout, self.training)
        return F.linear(x, self.head.weight, self.head.bias)
