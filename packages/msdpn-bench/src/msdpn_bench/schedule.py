"""The learning rate at each optimiser step, a plain function of the step (``optim.schedule``).

- ``"epoch"``, the paper's (Sec. IV-B): ``optim.lr``, multiplied by ``optim.lr_decay`` after
  every epoch. The product is taken one epoch at a time, as torch's ``ExponentialLR`` does, so a
  run gets the same learning rates, bit for bit, as the trainer's scheduler gave before this
  module existed.
- ``"wsd"``, warmup-stable-decay (Hägele et al. 2024, "Scaling Laws and Compute-Optimal Training
  Beyond Fixed Training Durations"): a linear warmup over ``optim.warmup_steps``, then
  ``optim.lr`` held, then over the last ``optim.cooldown`` share of the run's steps a decay to
  near zero shaped ``1 - sqrt`` (the paper's best cooldown): lr x (1 - sqrt(k / n)) at step k
  = 0 .. n - 1 of n cooldown steps, about lr / (2n) at the last. Nothing but the cooldown
  depends on how long the run is. ``optim.cooldown = 0`` is the stable phase alone (warmup,
  then ``optim.lr`` held): a run whose steps are the first steps of a wsd run of any length, so
  that a cooldown can branch from it at :func:`cooldown_start` (the budgets of a learning curve,
  :mod:`msdpn_bench.experiments.runner`).

The trainer sets each step's rate before the step, so nothing of the schedule is saved: a resumed
run computes the rate of its next step from the step alone.
"""

from __future__ import annotations

import math

import torch

from msdpn_bench.config import OptimConfig


def learning_rate(step: int, optim: OptimConfig, steps_per_epoch: int, total_steps: int) -> float:
    """The learning rate of optimiser step ``step`` (counted from 0) of a run of ``total_steps``
    steps, ``steps_per_epoch`` to an epoch, under ``optim.schedule``."""
    if optim.schedule == "epoch":
        lr = optim.lr
        for _ in range(step // steps_per_epoch):
            lr *= optim.lr_decay
        return lr
    warm = min(1.0, (step + 1) / optim.warmup_steps) if optim.warmup_steps else 1.0
    start = cooldown_start(optim, total_steps)
    cool = 1.0 - math.sqrt((step - start) / (total_steps - start)) if step >= start else 1.0
    return optim.lr * min(warm, cool)


def cooldown_start(optim: OptimConfig, total_steps: int) -> int:
    """The first step of a ``"wsd"`` run's cooldown, for a run of ``total_steps`` steps: the last
    ``optim.cooldown`` share of them, one step at least (``total_steps`` when ``optim.cooldown``
    is 0: no cooldown). Before it, the run's rates are those of the stable phase."""
    return total_steps - (max(1, round(optim.cooldown * total_steps)) if optim.cooldown else 0)


def set_learning_rate(optimizer: torch.optim.Optimizer, lr: float) -> None:
    """Give every parameter group of ``optimizer`` the learning rate ``lr``."""
    for group in optimizer.param_groups:
        group["lr"] = lr
