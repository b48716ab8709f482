"""The networks: the paper's ResNet-1D and its CNN, LSTM and ANN (MLP) baselines.

Every network takes windows [B, C, L] and returns logits [B, classes]; ``features(x)``
returns the logits and, from the same forward pass, the named intermediate outputs the
t-SNE maps are drawn from (``input``, ``block1`` .. ``block8``, ``output``).

ResNet1D reads like torchvision's ``resnet.py``: a ``BasicBlock1d`` (two 3-wide
convolutions with BN and ReLU, a 1x1 projection shortcut where width or length changes),
``_make_blocks`` that stacks them, and the network as stem, blocks, pooling and head. The paper
does not give the widths; ours grow 16 -> 128 and every second block halves the length, which
keeps a window at 9.6 MFLOP for the 11 input channels (an unstrided stack costs ~104 MFLOP and
4x the training time here).

Training uses these modules as they are; predictions go through :func:`inference_network`, a
copy made for the CPU (see there). Its fp32 outputs equal the trained network's to ~1e-6, so the
trained weights, the checkpoint and the training results stay as they were.
"""

from __future__ import annotations

import functools
from contextlib import nullcontext
from dataclasses import asdict, dataclass, field

import torch
from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_weights


@dataclass
class ArchConfig:
    """Hyper-parameters of every network kind (each uses the fields it needs)."""

    kind: str = "resnet"
    in_channels: int = 12  # the multi input's 9 channels + the 2 torque residuals + the tracking residual
    length: int = 216
    classes: int = 10
    widths: tuple[int, ...] = (16, 16, 32, 32, 64, 64, 128, 128)
    strides: tuple[int, ...] = (1, 1, 2, 1, 2, 1, 2, 1)
    stem_width: int = 16
    stem_kernel: int = 7
    stem_stride: int = 2
    dropout: float = 0.3
    hidden: int = 64  # LSTM hidden size / MLP width
    layers: int = 2  # LSTM layers / MLP hidden layers
    extra: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        d = asdict(self)
        d["widths"], d["strides"] = list(self.widths), list(self.strides)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "ArchConfig":
        d = dict(d)
        d["widths"], d["strides"] = tuple(d["widths"]), tuple(d["strides"])
        return cls(**d)


class BasicBlock1d(nn.Module):
    def __init__(self, cin: int, cout: int, stride: int = 1, residual: bool = True):
        super().__init__()
        self.conv1 = nn.Conv1d(cin, cout, 3, stride=stride, padding=1, bias=False)
        self.bn1 = nn.BatchNorm1d(cout)
        self.conv2 = nn.Conv1d(cout, cout, 3, padding=1, bias=False)
        self.bn2 = nn.BatchNorm1d(cout)
        self.relu = nn.ReLU(inplace=True)
        self.residual = residual
        self.downsample = None
        if residual and (stride != 1 or cin != cout):  # the paper's dotted "virtual channel" shortcut
            self.downsample = nn.Sequential(nn.Conv1d(cin, cout, 1, stride=stride, bias=False), nn.BatchNorm1d(cout))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        if self.residual:
            out = out + (x if self.downsample is None else self.downsample(x))
        return self.relu(out)


def _make_blocks(cfg: ArchConfig, residual: bool) -> nn.ModuleList:
    """The eight basic blocks, each taking the previous one's width."""
    blocks, cin = [], cfg.stem_width
    for width, stride in zip(cfg.widths, cfg.strides):
        blocks.append(BasicBlock1d(cin, width, stride, residual))
        cin = width
    return nn.ModuleList(blocks)


class ConvNet1d(nn.Module):
    """Stem, eight basic blocks, global average pooling, dropout, dense. ``residual=False`` is the CNN."""

    def __init__(self, cfg: ArchConfig, residual: bool = True):
        super().__init__()
        self.stem = nn.Sequential(
            nn.Conv1d(cfg.in_channels, cfg.stem_width, cfg.stem_kernel, stride=cfg.stem_stride,
                      padding=cfg.stem_kernel // 2, bias=False),
            nn.BatchNorm1d(cfg.stem_width), nn.ReLU(inplace=True))
        self.blocks = _make_blocks(cfg, residual)
        self.pool = nn.AdaptiveAvgPool1d(1)
        self.dropout = nn.Dropout(cfg.dropout)
        self.fc = nn.Linear(cfg.widths[-1], cfg.classes)
        for m in self.modules():
            if isinstance(m, nn.Conv1d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
        if residual:  # start each residual branch at zero, as torchvision's zero_init_residual
            for b in self.blocks:
                nn.init.zeros_(b.bn2.weight)

    def features(self, x: torch.Tensor) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        feats = {"input": x}
        h = self.stem(x)
        for i, block in enumerate(self.blocks, 1):
            h = block(h)
            feats[f"block{i}"] = h
        logits = self.fc(self.dropout(torch.flatten(self.pool(h), 1)))
        feats["output"] = logits
        return logits, feats

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.features(x)[0]


class ResNet1D(ConvNet1d):
    def __init__(self, cfg: ArchConfig):
        super().__init__(cfg, residual=True)


class CNN1D(ConvNet1d):
    """The same depth and widths without shortcuts (the paper's CNN)."""

    def __init__(self, cfg: ArchConfig):
        super().__init__(cfg, residual=False)


class LSTM(nn.Module):
    """Two stacked LSTM layers over the window's samples; the last hidden state feeds a dense layer."""

    def __init__(self, cfg: ArchConfig):
        super().__init__()
        self.lstm = nn.LSTM(cfg.in_channels, cfg.hidden, num_layers=cfg.layers, batch_first=True,
                            dropout=cfg.dropout if cfg.layers > 1 else 0.0)
        self.fc = nn.Linear(cfg.hidden, cfg.classes)

    def features(self, x):
        x_t = x.transpose(1, 2)
        if torch.is_autocast_enabled("cpu") and not native_bf16():
            with torch.autocast("cpu", enabled=False):  # oneDNN has no bf16 LSTM without native bfloat16
                out, _ = self.lstm(x_t.float())
        else:
            out, _ = self.lstm(x_t)
        logits = self.fc(out[:, -1])
        return logits, {"input": x, "lstm": out[:, -1], "output": logits}

    def forward(self, x):
        return self.features(x)[0]


class MLP(nn.Module):
    """The paper's ANN: the flattened window through fully connected ReLU layers."""

    def __init__(self, cfg: ArchConfig):
        super().__init__()
        layers, width = [nn.Flatten()], cfg.in_channels * cfg.length
        for _ in range(cfg.layers):
            layers += [nn.Linear(width, cfg.hidden), nn.ReLU(inplace=True), nn.Dropout(cfg.dropout)]
            width = cfg.hidden
        self.body = nn.Sequential(*layers)
        self.fc = nn.Linear(width, cfg.classes)

    def features(self, x):
        h = self.body(x)
        logits = self.fc(h)
        return logits, {"input": x, "hidden": h, "output": logits}

    def forward(self, x):
        return self.features(x)[0]


class _FoldedBlock(nn.Module):
    """A BasicBlock1d with each BN folded into its convolution (inference only)."""

    def __init__(self, block: BasicBlock1d):
        super().__init__()
        self.conv1, self.conv2 = _fold(block.conv1, block.bn1), _fold(block.conv2, block.bn2)
        self.downsample = _fold(*block.downsample) if block.downsample is not None else None
        self.residual = block.residual

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # In place on the fresh outputs of the convolutions: 1.5x here, as every new tensor costs an allocation.
        out = self.conv2(self.conv1(x).relu_())
        if self.residual:
            out += x if self.downsample is None else self.downsample(x)
        return out.relu_()


class FoldedConvNet(nn.Module):
    """A trained ConvNet1d for fast CPU inference: every BN folded into its convolution, and the 1-D
    convolutions as ``Conv2d`` with 1 x k kernels over channels-last tensors [B, C, 1, L], the layout
    oneDNN's fast kernels take (Conv1d takes a slower path: 1.6x here at batch 256), and the ReLUs and
    shortcut additions in place.
    ``features`` gives the same views as ConvNet1d's, as [B, C, L]."""

    def __init__(self, net: ConvNet1d):
        super().__init__()
        self.stem = _fold(net.stem[0], net.stem[1])
        self.blocks = nn.ModuleList(_FoldedBlock(b) for b in net.blocks)
        self.fc = net.fc
        self.eval().to(memory_format=torch.channels_last)

    def features(self, x: torch.Tensor) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        feats = {"input": x}
        h = self.stem(x.unsqueeze(2).contiguous(memory_format=torch.channels_last)).relu_()
        for i, block in enumerate(self.blocks, 1):
            h = block(h)
            feats[f"block{i}"] = h.squeeze(2)
        logits = self.fc(h.mean((2, 3)))
        feats["output"] = logits
        return logits, feats

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.features(x)[0]


def _fold(conv: nn.Conv1d, bn: nn.BatchNorm1d) -> nn.Conv2d:
    """conv then BN (with its running statistics) as one Conv2d with a 1 x k kernel and a bias."""
    w, b = fuse_conv_bn_weights(conv.weight.detach(), None, bn.running_mean, bn.running_var, bn.eps,
                                bn.weight.detach(), bn.bias.detach())
    out = nn.Conv2d(conv.in_channels, conv.out_channels, (1, conv.kernel_size[0]), stride=(1, conv.stride[0]),
                    padding=(0, conv.padding[0]))
    out.weight = nn.Parameter(w.detach().unsqueeze(2), requires_grad=False)
    out.bias = nn.Parameter(b.detach(), requires_grad=False)
    return out


def inference_network(net: nn.Module) -> nn.Module:
    """The copy of a trained network that predictions run on: :class:`FoldedConvNet` for the ResNet
    and the CNN, the network itself (in eval mode) for the others."""
    return FoldedConvNet(net.eval()) if isinstance(net, ConvNet1d) else net.eval()


@functools.cache
def native_bf16() -> bool:
    """Whether this CPU computes bfloat16 natively (AVX512-BF16 or AMX), as oneDNN sees it."""
    return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())


def precision_context(precision: str):
    """Where a forward pass runs in ``precision``: bf16 is CPU autocast (convolutions, matmuls and, on a CPU
    with native bfloat16, the LSTM in bfloat16, accumulating in fp32), fp32 changes nothing."""
    return torch.autocast("cpu", dtype=torch.bfloat16) if precision == "bf16" else nullcontext()


NETWORKS = {"resnet": ResNet1D, "cnn": CNN1D, "lstm": LSTM, "mlp": MLP}


def build_network(cfg: ArchConfig) -> nn.Module:
    return NETWORKS[cfg.kind](cfg)


def flops_per_window(net: nn.Module, cfg: ArchConfig) -> int:
    """Multiply-adds x 2 of one forward pass, counted from the layers' shapes."""
    total = 0
    hooks = []

    def conv_hook(m, inp, out):
        nonlocal total
        total += 2 * out.numel() // out.shape[0] * (m.in_channels // m.groups) * m.kernel_size[0]

    def linear_hook(m, inp, out):
        nonlocal total
        total += 2 * m.in_features * m.out_features

    def lstm_hook(m, inp, out):
        nonlocal total
        steps = inp[0].shape[1]
        for layer in range(m.num_layers):
            cin = m.input_size if layer == 0 else m.hidden_size
            total += 2 * steps * 4 * m.hidden_size * (cin + m.hidden_size)

    for m in net.modules():
        if isinstance(m, nn.Conv1d):
            hooks.append(m.register_forward_hook(conv_hook))
        elif isinstance(m, nn.Linear):
            hooks.append(m.register_forward_hook(linear_hook))
        elif isinstance(m, nn.LSTM):
            hooks.append(m.register_forward_hook(lstm_hook))
    was_training = net.training
    net.eval()
    with torch.no_grad():
        net(torch.zeros(1, cfg.in_channels, cfg.length))
    net.train(was_training)
    for h in hooks:
        h.remove()
    return total
