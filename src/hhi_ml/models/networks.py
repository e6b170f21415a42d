"""Neural decoders as plain ``nn.Module``s over input windows (N, history, channels)."""

from __future__ import annotations

import torch
from torch import nn

ACTIVATIONS = {"sigmoid": nn.Sigmoid, "relu": nn.ReLU, "silu": nn.SiLU, "tanh": nn.Tanh, "gelu": nn.GELU}


def _activation(name: str) -> type[nn.Module]:
    try:
        return ACTIVATIONS[name]
    except KeyError:
        raise ValueError(f"activation {name!r}: expected one of {', '.join(ACTIVATIONS)}") from None


class MLP(nn.Module):
    """Feed-forward net on the flattened window: the study's 3×100 sigmoid MLP when history = 1."""

    def __init__(self, n_inputs: int, history: int, n_outputs: int, hidden=(100, 100, 100),
                 activation: str = "sigmoid", dropout: float = 0.0):
        super().__init__()
        layers, width = [nn.Flatten()], n_inputs * history
        for size in hidden:
            layers += [nn.Linear(width, int(size)), _activation(activation)()]
            if dropout:
                layers.append(nn.Dropout(dropout))
            width = int(size)
        layers.append(nn.Linear(width, n_outputs))
        self.layers = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.layers(x)


class CausalConvBlock(nn.Module):
    """Dilated causal 1-D convolution with a residual connection (Bai et al., 2018)."""

    def __init__(self, channels_in: int, channels: int, kernel: int, dilation: int, activation: str, dropout: float):
        super().__init__()
        self.pad = (kernel - 1) * dilation
        self.conv = nn.Conv1d(channels_in, channels, kernel, dilation=dilation)
        self.act = _activation(activation)()
        self.drop = nn.Dropout(dropout)
        self.skip = nn.Conv1d(channels_in, channels, 1) if channels_in != channels else nn.Identity()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = self.conv(nn.functional.pad(x, (self.pad, 0)))  # pad the past only: causal
        return self.act(self.drop(out) + self.skip(x))


class TCN(nn.Module):
    """Temporal convolutional net; dilations double until the receptive field covers the window."""

    def __init__(self, n_inputs: int, history: int, n_outputs: int, channels: int = 32, kernel: int = 3,
                 activation: str = "relu", dropout: float = 0.0):
        super().__init__()
        blocks, width, dilation, field = [], n_inputs, 1, 1
        while field < history or not blocks:
            blocks.append(CausalConvBlock(width, channels, kernel, dilation, activation, dropout))
            field += (kernel - 1) * dilation
            width, dilation = channels, dilation * 2
        self.blocks = nn.Sequential(*blocks)
        self.head = nn.Linear(channels, n_outputs)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        features = self.blocks(x.transpose(1, 2))  # (N, C, h)
        return self.head(features[:, :, -1])


class GRU(nn.Module):
    """Gated recurrent net over the window; the last hidden state predicts the twist.

    ``stride`` > 1 reads every stride-th sample, ending at the newest: the same span of history
    in fewer recurrent steps, which is what bounds single-sample latency (each step is sequential).
    """

    def __init__(self, n_inputs: int, history: int, n_outputs: int, hidden: int = 64, layers: int = 1,
                 dropout: float = 0.0, stride: int = 1):
        super().__init__()
        self.stride = int(stride)
        self.start = (history - 1) % self.stride  # so that the newest sample is always read
        self.gru = nn.GRU(n_inputs, hidden, num_layers=layers, batch_first=True,
                          dropout=dropout if layers > 1 else 0.0)
        self.head = nn.Linear(hidden, n_outputs)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out, _ = self.gru(x[:, self.start::self.stride])
        return self.head(out[:, -1])


NETWORKS = {"mlp": MLP, "tcn": TCN, "gru": GRU}


def build_network(spec: dict, n_inputs: int, history: int, n_outputs: int) -> nn.Module:
    spec = dict(spec)
    arch = spec.pop("arch")
    if arch not in NETWORKS:
        raise ValueError(f"network {arch!r}: expected one of {', '.join(NETWORKS)}")
    return NETWORKS[arch](n_inputs, history, n_outputs, **spec)
