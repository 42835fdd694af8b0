"""The exponential moving average of a network's weights that training keeps and saves
(YOLOv5's ModelEMA): the decay ramps in over the first updates, so that the average does not
hold on to the random initial weights."""

from __future__ import annotations

import copy
import math

__all__ = ["ModelEma"]


class ModelEma:
    """Exponential moving average of a model's weights, ramped in (YOLOv5's ModelEMA)."""

    def __init__(self, model, decay: float, tau: float = 1000.0) -> None:
        self.module = copy.deepcopy(model).eval()
        for p in self.module.parameters():
            p.requires_grad_(False)
        self.decay = decay
        self.tau = tau
        self.updates = 0

    def update(self, model) -> None:
        import torch

        self.updates += 1
        d = self.decay * (1.0 - math.exp(-self.updates / self.tau))
        with torch.no_grad():
            msd = model.state_dict()
            for k, v in self.module.state_dict().items():
                if v.dtype.is_floating_point:
                    v.mul_(d).add_(msd[k].detach(), alpha=1.0 - d)
                else:
                    v.copy_(msd[k])
