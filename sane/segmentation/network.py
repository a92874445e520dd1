"""The per-point classifier: a small range-image U-Net plus a per-point head (torch).

Why this shape: PointCNN (the paper's choice) needs a GPU; a 2-D encoder-decoder on the LiDAR's
own 64 x 1024 spherical image runs on two CPU cores in a few hundred milliseconds. Pixels keep
their nearest point, so about half of KITTI's points share a pixel with a nearer one. The point
head therefore sees, for every point, its pixel's decoded feature *and* its own features plus how
far it lies behind the pixel's point: a car's edge pixel and the wall 10 m behind it are told
apart there, not in the image.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from sane.segmentation.features import N_FEATURES

N_CLASSES = 4
POINT_EXTRA = 1  # range behind the pixel's kept point


def _block(cin: int, cout: int, stride=1, dilation: int = 1, kernel: int = 3) -> nn.Sequential:
    pad = dilation * (kernel // 2)
    return nn.Sequential(
        nn.Conv2d(cin, cout, kernel, stride=stride, padding=pad, dilation=dilation, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


def _up(cin: int, cout: int) -> nn.Sequential:
    """Decoder stage: a 1x1 mix of the upsampled and skip features, then one 3x3 (half the cost of
    a 3x3 over the concatenation)."""
    return nn.Sequential(_block(cin, cout, kernel=1), _block(cout, cout))


class RangeUNet(nn.Module):
    """Encoder-decoder over (B, C, 64, W) range images, W a multiple of 8."""

    def __init__(self, in_ch: int = N_FEATURES, widths=(16, 32, 48, 64), n_classes: int = N_CLASSES,
                 point_hidden: int = 32):
        super().__init__()
        w0, w1, w2, w3 = widths
        self.widths = tuple(widths)
        self.stem = nn.Sequential(_block(in_ch, w0), _block(w0, w0))
        self.enc1 = nn.Sequential(_block(w0, w1, stride=(1, 2)), _block(w1, w1))
        self.enc2 = nn.Sequential(_block(w1, w2, stride=2), _block(w2, w2))
        self.enc3 = nn.Sequential(_block(w2, w3, stride=2), _block(w3, w3, dilation=2),
                                  _block(w3, w3, dilation=4))
        self.dec2 = _up(w3 + w2, w2)
        self.dec1 = _up(w2 + w1, w1)
        self.dec0 = _up(w1 + w0, w0)
        self.point_head = nn.Sequential(
            nn.Linear(w0 + in_ch + POINT_EXTRA, point_hidden),
            nn.ReLU(inplace=True),
            nn.Linear(point_hidden, point_hidden),
            nn.ReLU(inplace=True),
            nn.Linear(point_hidden, n_classes),
        )

    def image_features(self, img: torch.Tensor) -> torch.Tensor:
        """(B, w0, H, W) decoded per-pixel features."""
        s = self.stem(img)
        e1 = self.enc1(s)
        e2 = self.enc2(e1)
        e3 = self.enc3(e2)
        d2 = self.dec2(torch.cat([F.interpolate(e3, size=e2.shape[-2:], mode="bilinear",
                                                align_corners=False), e2], 1))
        d1 = self.dec1(torch.cat([F.interpolate(d2, size=e1.shape[-2:], mode="bilinear",
                                                align_corners=False), e1], 1))
        d0 = self.dec0(torch.cat([F.interpolate(d1, size=s.shape[-2:], mode="bilinear",
                                                align_corners=False), s], 1))
        return d0

    def point_logits(self, feat: torch.Tensor, batch: torch.Tensor, pixel: torch.Tensor,
                     point_feat: torch.Tensor, behind: torch.Tensor) -> torch.Tensor:
        """(K, n_classes) logits of K points: image ``batch`` index, flat ``pixel`` index,
        (K, in_ch) own features, (K,) range behind their pixel's kept point (metres)."""
        b, c, h, w = feat.shape
        flat = feat.permute(0, 2, 3, 1).reshape(b * h * w, c)
        gathered = flat[batch * (h * w) + pixel]
        extra = torch.clamp(behind, 0.0, 10.0).unsqueeze(1) / 2.0
        return self.point_head(torch.cat([gathered, point_feat, extra], 1))

    def forward(self, img, batch, pixel, point_feat, behind):
        return self.point_logits(self.image_features(img), batch, pixel, point_feat, behind)
