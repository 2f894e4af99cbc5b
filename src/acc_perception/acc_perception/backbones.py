"""CNN image encoders of the ensemble members, by preset.

Every encoder maps a normalised (B, 3, H, W) image to a 1280-d embedding z, as the
paper's Fig. 2a asks.

``paper`` preset: the six torchvision architectures of the paper (ResNet50, GoogLeNet,
AlexNet, MobileNetV2, EfficientNet-B0, VGG16), randomly initialised, with their
classifiers removed. Their convolutional features are globally average-pooled; MobileNetV2
and EfficientNet-B0 give 1280 channels natively, the others (2048, 1024, 256, 512) go
through a learned linear projection to 1280.

``compact`` preset: one much lighter member per family, built from the same torchvision
blocks (BasicBlock, Inception, InvertedResidual, MBConv) or the family's layer pattern
(AlexNet's large strided first convolution, VGG's 3x3 stacks), sized to train on a
2-core CPU: their first layer has stride 4 and the rest runs at 56 x 56 and below
(documented deviation from the families' stride-2 stems). Their final feature map is
average-pooled to a 4 x 4 grid and flattened before the projection to 1280, so the
embedding keeps where the lead sits in the image, which shallow encoders cannot encode
in a single pooled vector.
"""

from __future__ import annotations

from collections.abc import Callable
from enum import Enum
from functools import partial
from typing import cast

import torch
from torch import nn
from torchvision import models
from torchvision.models.efficientnet import MBConv, MBConvConfig
from torchvision.models.googlenet import Inception
from torchvision.models.mobilenetv2 import InvertedResidual
from torchvision.models.resnet import BasicBlock

from acc_perception.errors import ModelConfigError

EMBED_DIM = 1280


class Preset(Enum):
    """Ensemble presets."""

    PAPER = 'paper'
    COMPACT = 'compact'


class Encoder(nn.Module):
    """Feature extractor + pooling + (optional) projection to :data:`EMBED_DIM`."""

    def __init__(self, features: nn.Module, channels: int, grid: int) -> None:
        """Wrap ``features`` (output ``channels`` maps) pooled to a ``grid`` x ``grid``."""
        super().__init__()
        self.features = features
        self.pool = nn.AdaptiveAvgPool2d(grid)
        flat = channels * grid * grid
        self.project: nn.Module = nn.Identity() if flat == EMBED_DIM else nn.Linear(flat, EMBED_DIM)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Return the (B, 1280) embedding."""
        return cast(torch.Tensor, self.project(torch.flatten(self.pool(self.features(x)), 1)))


def _conv_bn(cin: int, cout: int, k: int, s: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, k, s, k // 2, bias=False), nn.BatchNorm2d(cout),
                         nn.ReLU(inplace=True))


def _down(cin: int, cout: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 1, 2, bias=False), nn.BatchNorm2d(cout))


# ---------------------------------------------------------------- paper preset
def _paper_resnet50() -> Encoder:
    net = models.resnet50(weights=None)
    return Encoder(nn.Sequential(*list(net.children())[:-2]), 2048, 1)


def _paper_googlenet() -> Encoder:
    net = models.googlenet(weights=None, aux_logits=False, init_weights=True)
    layers = [net.conv1, net.maxpool1, net.conv2, net.conv3, net.maxpool2, net.inception3a,
              net.inception3b, net.maxpool3, net.inception4a, net.inception4b, net.inception4c,
              net.inception4d, net.inception4e, net.maxpool4, net.inception5a, net.inception5b]
    return Encoder(nn.Sequential(*layers), 1024, 1)


def _paper_alexnet() -> Encoder:
    return Encoder(models.alexnet(weights=None).features, 256, 1)


def _paper_mobilenet_v2() -> Encoder:
    return Encoder(models.mobilenet_v2(weights=None).features, 1280, 1)


def _paper_efficientnet_b0() -> Encoder:
    return Encoder(models.efficientnet_b0(weights=None).features, 1280, 1)


def _paper_vgg16() -> Encoder:
    return Encoder(models.vgg16(weights=None).features, 512, 1)


# -------------------------------------------------------------- compact preset
_GRID = 4


def _stem(cout: int, k: int = 4) -> nn.Sequential:
    """A stride-4 first layer: every pixel still reaches the features (k >= 4), but the
    blocks after it run at 56 x 56, which is what makes CPU training affordable."""
    return nn.Sequential(nn.Conv2d(3, cout, k, 4, (k - 4) // 2, bias=False),
                         nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


def _compact_resnet() -> Encoder:
    feats = nn.Sequential(
        _stem(24, 4),
        BasicBlock(24, 32, 2, downsample=_down(24, 32)),
        BasicBlock(32, 48, 2, downsample=_down(32, 48)),
        BasicBlock(48, 64, 2, downsample=_down(48, 64)))
    return Encoder(feats, 64, _GRID)


def _compact_googlenet() -> Encoder:
    feats = nn.Sequential(
        _stem(24, 4), _conv_bn(24, 32, 3, 2),
        Inception(32, 16, 16, 24, 4, 8, 8), nn.MaxPool2d(3, 2, 1),
        Inception(56, 24, 24, 32, 8, 12, 12), nn.MaxPool2d(3, 2, 1))
    return Encoder(feats, 80, _GRID)


def _compact_alexnet() -> Encoder:
    feats = nn.Sequential(
        nn.Conv2d(3, 32, 8, 4, 2), nn.ReLU(inplace=True),
        nn.Conv2d(32, 48, 5, 2, 2), nn.ReLU(inplace=True), nn.MaxPool2d(3, 2, 1),
        nn.Conv2d(48, 64, 3, padding=1), nn.ReLU(inplace=True),
        nn.Conv2d(64, 48, 3, padding=1), nn.ReLU(inplace=True))
    return Encoder(feats, 48, _GRID)


def _compact_mobilenet_v2() -> Encoder:
    bn = nn.BatchNorm2d
    feats = nn.Sequential(
        _stem(16, 4),
        InvertedResidual(16, 24, 2, 3, bn), InvertedResidual(24, 32, 2, 3, bn),
        InvertedResidual(32, 32, 1, 3, bn), InvertedResidual(32, 64, 2, 3, bn))
    return Encoder(feats, 64, _GRID)


def _compact_efficientnet() -> Encoder:
    bn = partial(nn.BatchNorm2d, eps=1e-3)
    cfgs = [MBConvConfig(3, 3, 2, 16, 24, 1), MBConvConfig(3, 5, 2, 24, 40, 1),
            MBConvConfig(3, 3, 2, 40, 64, 1)]
    layers: list[nn.Module] = [nn.Sequential(nn.Conv2d(3, 16, 4, 4, 0, bias=False), bn(16),
                                             nn.SiLU(inplace=True))]
    layers += [MBConv(c, 0.0, bn) for c in cfgs]
    return Encoder(nn.Sequential(*layers), 64, _GRID)


def _compact_vgg() -> Encoder:
    feats = nn.Sequential(
        _stem(24, 4),
        _conv_bn(24, 32, 3, 1), nn.MaxPool2d(2),
        _conv_bn(32, 48, 3, 1), nn.MaxPool2d(2),
        _conv_bn(48, 64, 3, 1), nn.MaxPool2d(2))
    return Encoder(feats, 64, _GRID)


REGISTRY: dict[Preset, dict[str, Callable[[], Encoder]]] = {
    Preset.PAPER: {
        'resnet50': _paper_resnet50, 'googlenet': _paper_googlenet,
        'alexnet': _paper_alexnet, 'mobilenet_v2': _paper_mobilenet_v2,
        'efficientnet_b0': _paper_efficientnet_b0, 'vgg16': _paper_vgg16,
    },
    Preset.COMPACT: {
        'resnet_compact': _compact_resnet, 'googlenet_compact': _compact_googlenet,
        'alexnet_compact': _compact_alexnet, 'mobilenet_v2_compact': _compact_mobilenet_v2,
        'efficientnet_compact': _compact_efficientnet, 'vgg_compact': _compact_vgg,
    },
}

# The paper's mini-batch sizes (RTX 4080 limits); compact members share one size.
PAPER_BATCH_SIZES = {'resnet50': 60, 'googlenet': 105, 'alexnet': 500, 'mobilenet_v2': 65,
                     'efficientnet_b0': 60, 'vgg16': 75}


def architectures(preset: Preset) -> tuple[str, ...]:
    """Member architecture names of a preset, in the paper's order."""
    return tuple(REGISTRY[preset])


def build_encoder(arch: str) -> Encoder:
    """Build a randomly initialised encoder by architecture name.

    Raises:
        ModelConfigError: for an unknown name.
    """
    for table in REGISTRY.values():
        if arch in table:
            return table[arch]()
    known = ', '.join(a for t in REGISTRY.values() for a in t)
    raise ModelConfigError(f'unknown architecture {arch!r}; known: {known}')
