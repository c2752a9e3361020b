"""The networks, from random initialisation (no weights can be downloaded here). Every heatmap network returns a
dict of logits at a fixed output stride: ``heatmap`` (one channel per class), ``offset`` (sub-cell x, y) and, for
boxes, ``size`` (log width, log height in output cells). Mask R-CNN keeps torchvision's own interface."""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn import functional
from torchvision.models import resnet18, resnet34
from torchvision.models.detection import maskrcnn_resnet50_fpn
from torchvision.models.resnet import ResNet
from torchvision.models.segmentation import fcn_resnet50

from server.vision.learned.config import KNOT_CLASSES, Arch, NetConfig, Role

HEATMAP_PRIOR = 0.1  # ours (CenterNet's): heatmap logits start at this probability, so early loss is stable


def _first_conv(in_channels: int, like: nn.Conv2d) -> nn.Conv2d:
    return nn.Conv2d(
        in_channels,
        like.out_channels,
        kernel_size=like.kernel_size,  # type: ignore[arg-type]
        stride=like.stride,  # type: ignore[arg-type]
        padding=like.padding,  # type: ignore[arg-type]
        bias=False,
    )


def _head(width: int, out: int, prior: float | None = None) -> nn.Sequential:
    head = nn.Sequential(nn.Conv2d(width, width, 3, padding=1), nn.ReLU(inplace=True), nn.Conv2d(width, out, 1))
    if prior is not None:
        last = head[-1]
        assert isinstance(last, nn.Conv2d) and last.bias is not None
        nn.init.constant_(last.bias, -math.log((1 - prior) / prior))
    return head


class ResNetHeatmap(nn.Module):
    """A ResNet trunk with a top-down (FPN-style) decoder to ``stride`` and the heatmap heads. Ours at ResNet-18
    to layer 3 (stride 16) decoded to stride 4; the paper's pull-point net as ResNet-34 decoded to stride 8
    (the code's ``Resnet34_8s``)."""

    def __init__(
        self, trunk: ResNet, depth_layers: int, in_channels: int, classes: int, width: int, boxes: bool, stride: int
    ) -> None:
        super().__init__()
        trunk.conv1 = _first_conv(in_channels, trunk.conv1)
        self.stem = nn.Sequential(trunk.conv1, trunk.bn1, trunk.relu, trunk.maxpool)
        layers = [trunk.layer1, trunk.layer2, trunk.layer3, trunk.layer4][:depth_layers]
        self.layers = nn.ModuleList(layers)
        channels = [64, 128, 256, 512][:depth_layers]
        strides = [4, 8, 16, 32][:depth_layers]
        self.keep = [i for i, s in enumerate(strides) if s >= stride]
        self.lateral = nn.ModuleList(nn.Conv2d(channels[i], width, 1) for i in self.keep)
        self.smooth = nn.Sequential(nn.Conv2d(width, width, 3, padding=1), nn.BatchNorm2d(width), nn.ReLU(inplace=True))
        self.stride = stride
        self.heatmap = _head(width, classes, HEATMAP_PRIOR)
        self.offset = _head(width, 2)
        self.size = _head(width, 2) if boxes else None

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        feats = []
        y = self.stem(x)
        for layer in self.layers:
            y = layer(y)
            feats.append(y)
        top: torch.Tensor | None = None
        for lat, i in zip(reversed(self.lateral), reversed(self.keep), strict=True):
            f = lat(feats[i])
            top = f if top is None else f + functional.interpolate(top, size=f.shape[-2:], mode="nearest")
        assert top is not None
        z = self.smooth(top)
        out = {"heatmap": self.heatmap(z), "offset": self.offset(z)}
        if self.size is not None:
            out["size"] = self.size(z)
        return out


class FCNHeatmap(nn.Module):
    """The paper's endpoint network: torchvision's FCN on ResNet-50, its classifier giving the heatmap and the
    offset channels at the input's resolution."""

    stride = 1

    def __init__(self, in_channels: int, classes: int) -> None:
        super().__init__()
        self.classes = classes
        self.net = fcn_resnet50(weights=None, weights_backbone=None, num_classes=classes + 2, aux_loss=False)
        body = self.net.backbone
        body.conv1 = _first_conv(in_channels, body.conv1)
        last = self.net.classifier[-1]
        assert isinstance(last, nn.Conv2d) and last.bias is not None
        with torch.no_grad():
            last.bias[:classes] = -math.log((1 - HEATMAP_PRIOR) / HEATMAP_PRIOR)

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        y = self.net(x)["out"]
        return {"heatmap": y[:, : self.classes], "offset": y[:, self.classes :]}


def input_channels(cfg: NetConfig, stage: int = 1) -> int:
    """Gray in; the second pull-point stage also takes a heatmap at the first point (the paper's 4th channel)."""
    return 2 if cfg.role is Role.PULLPOINTS and stage == 2 else 1


def build(cfg: NetConfig, stage: int = 1) -> nn.Module:
    """A freshly initialised network for ``cfg`` (for a cascade, its ``stage``, 1 or 2)."""
    in_ch = input_channels(cfg, stage)
    if cfg.arch is Arch.COMPACT_HEATMAP:
        return ResNetHeatmap(resnet18(weights=None), 3, in_ch, 1, cfg.width, boxes=False, stride=4)
    if cfg.arch is Arch.COMPACT_CENTERNET:
        return ResNetHeatmap(resnet18(weights=None), 3, in_ch, len(KNOT_CLASSES), cfg.width, boxes=True, stride=4)
    if cfg.arch is Arch.COMPACT_CASCADE:
        return ResNetHeatmap(resnet18(weights=None), 3, in_ch, 1, cfg.width, boxes=False, stride=4)
    if cfg.arch is Arch.RESNET34_CASCADE:
        return ResNetHeatmap(resnet34(weights=None), 4, in_ch, 1, 2 * cfg.width, boxes=False, stride=8)
    if cfg.arch is Arch.FCN_RESNET50:
        return FCNHeatmap(in_ch, 1)
    if cfg.arch is Arch.MASKRCNN_RESNET50_FPN:
        # Gray repeated to three channels feeds torchvision's own transform; background is class 0.
        return maskrcnn_resnet50_fpn(weights=None, weights_backbone=None, num_classes=1 + len(KNOT_CLASSES))
    raise ValueError(f"no network for {cfg.arch}")


def stages(cfg: NetConfig) -> int:
    """Networks a role holds: two for the pull-point cascade, one otherwise."""
    return 2 if cfg.role is Role.PULLPOINTS else 1
