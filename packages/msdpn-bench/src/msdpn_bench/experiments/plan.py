"""What an experiment asks for and gets back: a :class:`Plan` of runs and evaluations, which
:meth:`~msdpn_bench.experiments.runner.Runner.measure` carries out into :class:`Measured` ones.

A :class:`Run` is a row's training (one :class:`Trial` per seed, at the runner's budgets; under
the ``"wsd"`` schedule a trial's stable phase and one :class:`Cooldown` per budget), made
by :meth:`~msdpn_bench.experiments.runner.Runner.plan_run`; an :class:`Evaluation` is one
measurement of a run that a table or figure needs; a :class:`Point` is what one seed measured at
one budget.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from msdpn_data.views import DropoutConfig

from msdpn_bench.checkpoint import checkpoint_meta
from msdpn_bench.config import RunConfig
from msdpn_bench.evaluate import EvalResult
from msdpn_bench.metrics import DepthMetrics
from msdpn_bench.model_cost import ModelProfile
from msdpn_bench.train import LAST, kept_checkpoint


@dataclass(frozen=True)
class Trial:
    """One training run of a row: one seed, in its own folder, from scratch or ImageNet or from
    ``init_from``; under the ``"wsd"`` schedule with budgets, the stable phase
    (``optim.cooldown = 0``) that :attr:`cooldowns` branch from, one per budget."""

    config: RunConfig
    folder: Path
    init_from: Path | None = None
    cooldowns: tuple[Cooldown, ...] = ()

    @property
    def checkpoint(self) -> Path:
        """The run's ``last.safetensors``."""
        return self.folder / LAST

    def trained_steps(self) -> int:
        """Steps its ``last.safetensors`` holds (0 when it has none)."""
        return int(checkpoint_meta(self.checkpoint)["step"]) if self.checkpoint.is_file() else 0

    def is_complete(self) -> bool:
        """True when its ``last.safetensors`` is there and reached the run's last step."""
        return self.checkpoint.is_file() and bool(checkpoint_meta(self.checkpoint).get("complete"))


@dataclass(frozen=True)
class Cooldown:
    """One budget of a ``"wsd"`` trial: ``trial``, the run of the budget's steps with its cooldown
    (in the folder its own configuration keys), which starts from the stable phase's whole state
    at step ``branch``, kept in ``start`` (``branch`` 0 and no ``start``: a budget too short for a
    stable phase, trained from the start). It ends with the weights of a run trained straight
    to the budget's step.
    """

    trial: Trial
    branch: int
    start: Path | None = None

    @property
    def steps(self) -> int:
        """The budget's step, where the cooldown ends."""
        return int(self.trial.config.optim.steps or 0)


@dataclass(frozen=True)
class Run:
    """A row's training: one trial per seed, each evaluated after its training, or at each
    budget's step when there are budgets.

    Attributes:
        config: the row's configuration as the experiment planned it (its first seed's).
        trials: one per seed, in seed order.
        budgets: the budgets (multiples of ``config``'s training samples), ascending; ``()``:
            each trial trains ``config``'s epochs and is evaluated once.
        budget_steps: the step each budget ends at.

    Under the ``"epoch"`` schedule a trial is one run to the largest budget, keeping its weights
    at each budget's step; under ``"wsd"``, its stable phase and one :class:`Cooldown` per budget.
    """

    config: RunConfig
    trials: tuple[Trial, ...]
    budgets: tuple[float, ...] = ()
    budget_steps: tuple[int, ...] = ()

    @property
    def model(self) -> str:
        return self.config.model

    @property
    def input_method(self) -> str:
        return self.config.input_method

    @property
    def folder(self) -> Path:
        """The first seed's folder."""
        return self.trials[0].folder

    @property
    def checkpoint(self) -> Path:
        """The first seed's checkpoint at the largest budget (its ``last.safetensors`` without
        budgets): what a picture of the row shows."""
        return self.checkpoint_of(self.trials[0], self.budget_steps[-1] if self.budgets else None)

    def checkpoint_of(self, trial: Trial, steps: int | None) -> Path:
        """``trial``'s weights at ``steps`` (``None``: its ``last.safetensors``): those kept at that
        step, or the ``last.safetensors`` of its cooldown to it."""
        if steps is None:
            return trial.checkpoint
        held = self.trial_at(trial, steps)
        return held.checkpoint if held is not trial else kept_checkpoint(trial.folder, steps)

    def trial_at(self, trial: Trial, steps: int | None) -> Trial:
        """The trial whose folder holds ``trial``'s point at ``steps``: its cooldown to that step,
        if it has cooldowns, else ``trial`` itself."""
        return next((c.trial for c in trial.cooldowns if c.steps == steps), trial)

    def is_complete(self) -> bool:
        """True when every trial holds what the row is evaluated with."""
        return all(self.is_trained(t) for t in self.trials)

    def is_trained(self, trial: Trial) -> bool:
        """True when ``trial`` holds what the row is evaluated with: every cooldown complete, or
        its weights at every budget's step, or else its complete ``last.safetensors``."""
        if trial.cooldowns:
            return all(c.trial.is_complete() for c in trial.cooldowns)
        if self.budgets:
            return all(kept_checkpoint(trial.folder, n).is_file() for n in self.budget_steps)
        return trial.is_complete()


@dataclass(frozen=True)
class Evaluation:
    """One measurement a table or figure needs: ``run`` evaluated on its evaluation split, with
    the run's own scan dropout or ``dropout``, and the run's own input or ``lines`` N lines of
    the LiDAR (by ``line_protocol``); ``name`` is what its progress line says, and ``about``
    whatever the experiment wants to know of it when it writes (a sweep's point)."""

    name: str
    run: Run
    dropout: DropoutConfig | None = None
    about: Any = None
    lines: int | None = None
    line_protocol: str | None = None


@dataclass(frozen=True)
class Plan:
    """What an experiment needs: the runs, each with the name its progress line and the
    ``--dry-run`` plan show, and the evaluations of those runs, in the order they are wanted."""

    runs: list[tuple[str, Run]]
    evaluations: list[Evaluation]

    @classmethod
    def each_once(cls, named: Sequence[tuple[str, Run]]) -> Plan:
        """Every run evaluated once, as it was trained: a table's rows."""
        return cls(list(named), [Evaluation(name, run) for name, run in named])

    def __add__(self, other: Plan) -> Plan:
        return Plan(self.runs + other.runs, self.evaluations + other.evaluations)


@dataclass(frozen=True)
class Point:
    """One evaluation of one seed at one budget: where on the curve, and what it measured.

    Attributes:
        budget: the budget (``None`` without budgets).
        seed: the trial's seed.
        steps, samples: how far the trial had trained (samples = steps x batch).
        train_s: its training wall time to that step, seconds (summed over resumes).
        result: the evaluation.
    """

    budget: float | None
    seed: int
    steps: int
    samples: int
    train_s: float
    result: EvalResult


@dataclass(frozen=True)
class Measured:
    """An evaluation after :meth:`~msdpn_bench.experiments.runner.Runner.measure`: every seed at
    every budget (:attr:`points`), and :attr:`result`, their mean over seeds at the largest
    budget (or at :meth:`at`'s).

    Attributes:
        timing: ``train_s`` and ``evaluate_s`` (seconds of this invocation) and ``cached``.
    """

    evaluation: Evaluation
    points: tuple[Point, ...]
    profile: ModelProfile
    timing: dict[str, Any] = field(default_factory=dict)
    budget: float | None = None

    @property
    def run(self) -> Run:
        return self.evaluation.run

    @property
    def budgets(self) -> list[float | None]:
        """The budgets measured, ascending (``[None]`` without budgets)."""
        return list(dict.fromkeys(p.budget for p in self.points))

    def at(self, budget: float | None) -> Measured:
        """This measurement with :attr:`result` at ``budget``."""
        return dataclasses.replace(self, budget=budget)

    @property
    def result(self) -> EvalResult:
        """The mean over seeds at :attr:`budget` (default: the largest measured)."""
        budget = self.budget if self.budget is not None else self.budgets[-1]
        return mean_result([p.result for p in self.points if p.budget == budget])

    def log(self, **extra: Any) -> dict[str, Any]:
        """The run's entry in the experiment's ``*runs.json``."""
        return {"model": self.run.model, "input_method": self.run.input_method,
                "model_args": self.run.config.builder_args, "folder": str(self.run.folder),
                "seeds": [t.config.seed for t in self.run.trials], **self.timing, **extra,
                "metrics": self.result.overall.as_dict()}


def flagged_note(measured: Sequence[Measured]) -> str:
    """``"; 3 frames flagged for too few valid beams left out"`` when evaluation left some out
    (``data.include_flagged`` keeps them)."""
    left = max((int(m.result.info.get("flagged_left_out", 0)) for m in measured), default=0)
    return f"; {left} frames flagged for too few valid beams left out" if left else ""


def seeds_note(measured: Sequence[Measured]) -> str:
    """``", mean ± std of 3 seeds"`` when the rows are means over seeds."""
    seeds = max((len(m.run.trials) for m in measured), default=1)
    return f", mean ± std of {seeds} seeds" if seeds > 1 else ""


def mean_result(results: Sequence[EvalResult]) -> EvalResult:
    """Several seeds' results of one evaluation as one: every metric their mean (with each
    seed's own kept, :meth:`DepthMetrics.mean_of`), overall and per sequence."""
    if len(results) == 1:
        return results[0]
    first = results[0]
    by_sequence = {name: DepthMetrics.mean_of([r.by_sequence[name] for r in results]) for name in first.by_sequence}
    return dataclasses.replace(first, overall=DepthMetrics.mean_of([r.overall for r in results]),
                               by_sequence=by_sequence, info={**first.info, "seeds": len(results)})
