"""The rotated-box YOLOv3 network (paper §III-B): Darknet backbone, FPN neck, one head per scale.

YOLOv3's design, scaled by two multipliers so that a small model trains on a CPU:

- **Backbone** (Darknet-53 pattern): a 3x3 stem, then five stages, each a stride-2 3x3
  conv followed by residual blocks (1x1 halving, 3x3 restoring, added to the input).
  YOLOv3 has ``(32; 64, 128, 256, 512, 1024)`` channels and ``(1, 2, 8, 8, 4)`` blocks;
  ``width_multiple`` scales the channels, ``depth_multiple`` the blocks (at least one).
- **Neck** (YOLOv3's three-scale head): at the coarsest scale a "conv set" of alternating
  1x1/3x3 convs; a 1x1 conv then 2x nearest upsampling, concatenated with the backbone
  feature of the next finer scale, and another conv set; again down to the finest scale.
- **Heads**: a 3x3 conv and a 1x1 conv per scale giving, for each anchor,
  ``t_x, t_y, t_l, t_w, [t_theta], objectness, classes`` (t_theta only in ``regress`` mode).
- **Towel mask** (optional, ``towel_mask``; not in the paper): a per-cell towel logit at the
  finest stride from the three conv sets' outputs
  (:class:`TowelHead`; :mod:`mgbt.perception.towel_mask`), trained on a frozen network by
  :mod:`mgbt.perception.train_towel`, so the boxes stay those of the weights it was added to.

Every conv is conv-BatchNorm-LeakyReLU(0.1) except the final 1x1 of the heads.
:func:`fuse_conv_bn` folds BatchNorm into the convs for inference.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import torch
from torch import nn

__all__ = ["ModelSpec", "RotatedYolo", "TowelHead", "build_model", "fuse_conv_bn", "count_parameters", "neck_stack"]

_YOLOV3_CHANNELS = (32, 64, 128, 256, 512, 1024)
_YOLOV3_BLOCKS = (1, 2, 8, 8, 4)
_STAGE_OF_STRIDE = {8: 2, 16: 3, 32: 4}  # index into the five stages (stride 2 ... 32)


def _ch(base: int, width: float) -> int:
    """Channels scaled by ``width``, a multiple of 8, at least 8."""
    return max(8, int(math.ceil(base * width / 8.0)) * 8)


@dataclass
class ModelSpec:
    """Everything that fixes the network's shape (stored in every weights file).

    Attributes:
        in_channels: 3 (GBD, RGB) or 4 (RGB-D).
        num_classes: number of detection classes.
        anchors_per_scale: anchors per grid cell at each scale (regress: sizes x angles).
        angle_output: whether each anchor regresses an angle residual (``regress`` mode).
        strides: detection strides, increasing (8, 16, 32 or a subset ending at ... any).
        width_multiple, depth_multiple: scale YOLOv3's channels and residual blocks.
        towel_mask: whether the network also outputs a towel mask (one logit per cell of the
            finest stride), after the scales' outputs.
    """

    in_channels: int = 3
    num_classes: int = 5
    anchors_per_scale: list[int] = field(default_factory=lambda: [27, 27, 27])
    angle_output: bool = True
    strides: list[int] = field(default_factory=lambda: [8, 16, 32])
    width_multiple: float = 0.25
    depth_multiple: float = 0.33
    towel_mask: bool = False

    @property
    def outputs_per_anchor(self) -> int:
        return 4 + int(self.angle_output) + 1 + self.num_classes

    def to_json(self) -> dict:
        d = asdict(self)
        if not d["towel_mask"]:  # weights without the head read as they always did
            del d["towel_mask"]
        return d

    @classmethod
    def from_config(cls, detector, num_classes: int, anchors_per_scale: list[int]) -> "ModelSpec":
        """The network a ``DetectorConfig`` asks for, with anchors already built."""
        from mgbt.perception.inputs import input_channels

        return cls(
            in_channels=input_channels(detector.input),
            num_classes=num_classes,
            anchors_per_scale=list(anchors_per_scale),
            angle_output=detector.angle_mode == "regress",
            strides=list(detector.strides),
            width_multiple=detector.width_multiple,
            depth_multiple=detector.depth_multiple,
        )

    @classmethod
    def from_json(cls, d: dict) -> "ModelSpec":
        return cls(
            in_channels=int(d["in_channels"]),
            num_classes=int(d["num_classes"]),
            anchors_per_scale=[int(a) for a in d["anchors_per_scale"]],
            angle_output=bool(d["angle_output"]),
            strides=[int(s) for s in d["strides"]],
            width_multiple=float(d["width_multiple"]),
            depth_multiple=float(d["depth_multiple"]),
            towel_mask=bool(d.get("towel_mask", False)),
        )


class ConvBNLeaky(nn.Module):
    """Darknet's basic layer: conv (no bias) - BatchNorm - LeakyReLU(0.1)."""

    def __init__(self, c_in: int, c_out: int, k: int = 1, s: int = 1) -> None:
        super().__init__()
        self.conv = nn.Conv2d(c_in, c_out, k, s, k // 2, bias=False)
        self.bn = nn.BatchNorm2d(c_out, eps=1e-3, momentum=0.03)
        self.act = nn.LeakyReLU(0.1, inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.bn(self.conv(x)))

    def forward_fused(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.conv(x))


class Residual(nn.Module):
    """Darknet residual block: x + conv3x3(conv1x1(x, c/2), c)."""

    def __init__(self, c: int) -> None:
        super().__init__()
        self.cv1 = ConvBNLeaky(c, max(8, c // 2), 1)
        self.cv2 = ConvBNLeaky(max(8, c // 2), c, 3)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.cv2(self.cv1(x))


class Darknet(nn.Module):
    """Stem + up to five stride-2 stages; returns the features at strides 2, 4, ... (one per stage)."""

    def __init__(self, in_channels: int, width: float, depth: float, n_stages: int = 5) -> None:
        super().__init__()
        chs = [_ch(c, width) for c in _YOLOV3_CHANNELS]
        self.channels = chs
        self.stem = ConvBNLeaky(in_channels, chs[0], 3, 1)
        stages = []
        for i, nb in enumerate(_YOLOV3_BLOCKS[:n_stages]):
            n = max(1, round(nb * depth))
            layers = [ConvBNLeaky(chs[i], chs[i + 1], 3, 2)] + [Residual(chs[i + 1]) for _ in range(n)]
            stages.append(nn.Sequential(*layers))
        self.stages = nn.ModuleList(stages)

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        x = self.stem(x)
        feats = []
        for stage in self.stages:
            x = stage(x)
            feats.append(x)
        return feats  # strides 2, 4, 8, 16, 32


def _conv_set(c_in: int, c: int, pairs: int) -> nn.Sequential:
    """YOLOv3's conv set: 1x1 c, (3x3 2c, 1x1 c) x pairs."""
    layers: list[nn.Module] = [ConvBNLeaky(c_in, c, 1)]
    for _ in range(pairs):
        layers += [ConvBNLeaky(c, 2 * c, 3), ConvBNLeaky(2 * c, c, 1)]
    return nn.Sequential(*layers)


class TowelHead(nn.Module):
    """``(B, C, h, w)`` neck features -> ``(B, 1, h, w)`` towel logits: the features
    standardised (a BatchNorm: the frozen network's activations run to the hundreds, and a
    head trained on them raw diverged at a 2e-3 learning rate), a 1x1 conv to ``hidden``
    channels, two 3x3 convs dilated 2 (a cell sees 9 cells around it: a towel is known by its
    extent), a 1x1. About 26 k multiply-adds a cell at 32 hidden channels: a first 3x3 conv of
    64 (165 k a cell) doubled the network's time.
    """

    def __init__(self, c_in: int, hidden: int = 32) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.BatchNorm2d(c_in),
            nn.Conv2d(c_in, hidden, 1),
            nn.LeakyReLU(0.1),
            nn.Conv2d(hidden, hidden, 3, padding=2, dilation=2),
            nn.LeakyReLU(0.1),
            nn.Conv2d(hidden, hidden, 3, padding=2, dilation=2),
            nn.LeakyReLU(0.1),
            nn.Conv2d(hidden, 1, 1),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class RotatedYolo(nn.Module):
    """YOLOv3 with rotated-box heads.

    ``forward(x)`` takes ``(B, C, H, W)`` float images in ``[0, 1]`` (H, W multiples of the
    largest stride) and returns one tensor per stride, finest first, of shape
    ``(B, A, H/s, W/s, outputs_per_anchor)``: raw logits, decoded by
    :mod:`mgbt.perception.encode`; with ``spec.towel_mask``, then the towel logits
    ``(B, 1, H/s0, W/s0)`` at the finest stride ``s0``.
    """

    def __init__(self, spec: ModelSpec) -> None:
        super().__init__()
        if len(spec.anchors_per_scale) != len(spec.strides):
            raise ValueError("anchors_per_scale: one count per stride")
        self.spec = spec
        n_stages = _STAGE_OF_STRIDE[max(spec.strides)] + 1  # no stage beyond the coarsest scale
        self.backbone = Darknet(spec.in_channels, spec.width_multiple, spec.depth_multiple, n_stages)
        chs = self.backbone.channels
        pairs = max(1, round(2 * spec.depth_multiple))
        strides = list(spec.strides)
        # Top-down, coarsest first.
        self.sets = nn.ModuleList()
        self.laterals = nn.ModuleList()
        self.heads = nn.ModuleList()
        c_prev = None
        for k, s in enumerate(reversed(strides)):
            c_feat = chs[_STAGE_OF_STRIDE[s] + 1]
            c = max(8, c_feat // 2)
            c_in = c_feat if c_prev is None else c_feat + c_prev
            self.sets.append(_conv_set(c_in, c, pairs))
            if k < len(strides) - 1:
                c_lat = max(8, c // 2)
                self.laterals.append(ConvBNLeaky(c, c_lat, 1))
                c_prev = c_lat
            a = spec.anchors_per_scale[len(strides) - 1 - k]
            self.heads.append(
                nn.Sequential(ConvBNLeaky(c, 2 * c, 3), nn.Conv2d(2 * c, a * spec.outputs_per_anchor, 1, bias=True))
            )
        self.upsample = nn.Upsample(scale_factor=2, mode="nearest")
        self.towel_head = None
        if spec.towel_mask:
            self.towel_head = TowelHead(self.neck_channels())

    def neck_channels(self) -> int:
        """Channels of the conv sets' outputs together (the towel head's input)."""
        return sum(int(s[-1].conv.out_channels) for s in self.sets)

    def init_biases(self, objects_per_image: float = 8.0, image_size: int = 320) -> None:
        """Objectness and class biases at their priors (few objects among many anchors)."""
        spec = self.spec
        k = spec.outputs_per_anchor
        io = 4 + int(spec.angle_output)
        for j, s in enumerate(reversed(spec.strides)):
            a = spec.anchors_per_scale[len(spec.strides) - 1 - j]
            conv = self.heads[j][-1]
            with torch.no_grad():
                b = conv.bias.view(a, k)
                b.zero_()
                cells = (image_size / s) ** 2
                b[:, io] = math.log(objects_per_image / (cells * a * len(spec.strides)))
                b[:, io + 1 :] = math.log(0.6 / max(spec.num_classes - 0.99, 0.01))

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        outs, necks = self.forward_neck(x)
        shaped = []
        for o, a in zip(outs, self.spec.anchors_per_scale):
            b, _, gh, gw = o.shape
            shaped.append(o.view(b, a, self.spec.outputs_per_anchor, gh, gw).permute(0, 1, 3, 4, 2))
        if self.towel_head is not None:
            shaped.append(self.towel_head(neck_stack(necks)))
        return shaped

    def forward_neck(self, x: torch.Tensor) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        """The heads' raw outputs ``(B, A*K, H/s, W/s)`` and the conv sets' outputs, both
        finest first."""
        feats = self.backbone(x)
        strides = list(self.spec.strides)
        outs: list[torch.Tensor] = []
        necks: list[torch.Tensor] = []
        y = None
        for k, s in enumerate(reversed(strides)):
            f = feats[_STAGE_OF_STRIDE[s]]
            if y is not None:
                f = torch.cat([self.upsample(y), f], dim=1)
            h = self.sets[k](f)
            necks.append(h)
            outs.append(self.heads[k](h))
            if k < len(strides) - 1:
                y = self.laterals[k](h)
        outs.reverse()  # finest first
        necks.reverse()
        return outs, necks


def neck_stack(necks: list[torch.Tensor]) -> torch.Tensor:
    """The conv sets' outputs (finest first) at the finest stride, coarser ones repeated
    (nearest), stacked on channels: ``(B, sum C, H/s0, W/s0)``."""
    gh, gw = necks[0].shape[2:]
    return torch.cat([necks[0]] + [nn.functional.interpolate(n, size=(gh, gw), mode="nearest") for n in necks[1:]], 1)


@torch.no_grad()
def fuse_conv_bn(model: nn.Module) -> nn.Module:
    """Fold every ConvBNLeaky's BatchNorm into its conv (inference only; in place)."""
    for m in model.modules():
        if isinstance(m, ConvBNLeaky) and isinstance(m.bn, nn.BatchNorm2d):
            conv, bn = m.conv, m.bn
            std = torch.sqrt(bn.running_var + bn.eps)
            scale = bn.weight / std
            fused = nn.Conv2d(  # on "meta": no random init; both tensors are given below
                conv.in_channels, conv.out_channels, conv.kernel_size, conv.stride, conv.padding, bias=True,
                device="meta",
            )
            fused.weight = nn.Parameter(conv.weight * scale.view(-1, 1, 1, 1))
            fused.bias = nn.Parameter(bn.bias - bn.running_mean * scale)
            m.conv = fused
            m.bn = nn.Identity()
    return model


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def build_model(meta: dict, device: str | None = None):
    """The network described by a weights file's metadata (untrained). ``device="meta"``:
    tensors without storage, for ``load_state_dict(..., assign=True)`` to give them the
    weights' own (the random init it skips took 20-35 ms of every start)."""
    spec = ModelSpec.from_json(meta["spec"])
    if device is None:
        return RotatedYolo(spec)
    with torch.device(device):
        return RotatedYolo(spec)
