"""One training process or many under ``torchrun`` (DistributedDataParallel: gloo on CPU, nccl on
GPUs), detected from the ``RANK`` / ``WORLD_SIZE`` environment variables; rank 0 owns the clock.
"""

from __future__ import annotations

import os

__all__ = ["Dist"]



class Dist:
    """This process's place in the run: rank, world size, device, and the few collectives training uses."""

    def __init__(self) -> None:
        import torch
        import torch.distributed as dist

        self.world = int(os.environ.get("WORLD_SIZE", "1"))
        self.rank = int(os.environ.get("RANK", "0"))
        self.local_rank = int(os.environ.get("LOCAL_RANK", "0"))
        self.enabled = self.world > 1
        self.device = torch.device("cpu")
        self.backend = None
        self._own = False
        if self.enabled:
            if torch.cuda.is_available():
                self.backend = "nccl"
                self.device = torch.device("cuda", self.local_rank)
                torch.cuda.set_device(self.device)
            else:
                self.backend = "gloo"
            if not dist.is_initialized():
                dist.init_process_group(backend=self.backend)
                self._own = True
        elif torch.cuda.is_available() and os.environ.get("MGBT_TRAIN_DEVICE", "") != "cpu":
            self.device = torch.device("cuda", 0)

    @property
    def main(self) -> bool:
        return self.rank == 0

    def barrier(self) -> None:
        if self.enabled:
            import torch.distributed as dist

            dist.barrier()

    def any_flag(self, flag: bool) -> bool:
        """True on every rank when rank 0 says so (rank 0 owns the clock)."""
        if not self.enabled:
            return flag
        import torch
        import torch.distributed as dist

        t = torch.tensor([1.0 if (flag and self.main) else 0.0], device=self.device)
        dist.broadcast(t, 0)
        return bool(t.item() > 0)

    def sync_module(self, module) -> None:
        """Copy rank 0's parameters and buffers (BatchNorm statistics) to every rank."""
        if not self.enabled:
            return
        import torch.distributed as dist

        for t in list(module.parameters()) + list(module.buffers()):
            dist.broadcast(t.data, 0)

    def close(self) -> None:
        if self._own:
            import torch.distributed as dist

            dist.destroy_process_group()
