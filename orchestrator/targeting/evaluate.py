"""Evaluations: a point of the varied parameters → a run of the scenario → the goals' residuals.

``RunService`` turns a batch of points into the cases of one sweep and runs them with the sweep engine
(``orchestrator.sweep.engine.run_sweep``) on one runner kept open for the whole targeting (local workers or a
Dask cluster). Each case is the scenario composed with ``--set`` and the point, and is named by its case hash
(``e-<hash>``), so its record (``runs/e-<hash>.json``) is the cache: a rerun, after Ctrl-C or with wider
bounds, finds the runs already done by their hashes and does not run them again, and problems that share a
point (Table 1's rows, two brackets) share its run.

``ProblemEvaluator`` is one problem's view: it maps points to ``Evaluation`` rows (variables, outputs,
residuals, where the result came from) and asks for runs through a ``Lockstep`` (orchestrator/targeting/
lockstep.py), so that the solvers' threads batch their runs.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import ScenarioError
from ..model import Value
from ..outcome import Status
from ..resolver import MappedResolver
from ..scenario import load_scenario
from ..sweep.cases import Case, ValidatedCase
from ..sweep.engine import Runner, SweepPlan, run_sweep
from ..sweep.results import CaseResult, ResultStore, case_hash
from ..sweep.spec import SweepSpec
from .lockstep import Interrupted, Lockstep
from .spec import TargetProblem

RUNS_FOLDER = "runs"  # DIR/runs/: the engine's folder (records, logs, its table of the last batch)

RUN, CACHE, REPEAT = "run", "cache", "repeat"  # where an evaluation's result came from


@dataclass
class Evaluation:
    """One evaluated point of one problem (a row of the evaluations table)."""

    number: int  # 1, 2, … in the order the problem asked for them
    iteration: int  # the solver's iteration (0: the scan, or the start and its Jacobian)
    phase: str  # scan | bracket | closest | start | step | jacobian
    variables: dict[str, float]
    outputs: dict[str, float | None]  # the goals' outputs at the end of the run; None: no numeric value
    residuals: dict[str, float | None]  # achieved − goal, in the output's unit
    scaled_residuals: dict[str, float | None]  # residual / tolerance
    status: str  # the run's status (completed, stopped, failed, …)
    error: str = ""
    source: str = RUN  # run (now) | cache (a record of an earlier targeting)
    hash: str = ""
    log: str = ""
    bracket: int | None = None  # the bracket a Brent step belongs to

    @property
    def scaled(self) -> float:
        """max over the goals of |residual| / tolerance; inf when an output has no value."""
        values = self.scaled_residuals.values()
        return math.inf if any(v is None for v in values) else max((abs(v) for v in values), default=0.0)

    @property
    def met(self) -> bool:
        """Every goal within its tolerance."""
        return self.scaled <= 1.0

    @property
    def ok(self) -> bool:
        """The run gave a number for every goal."""
        return math.isfinite(self.scaled)

    def signed(self) -> float:
        """The first goal's residual / tolerance, signed; NaN when the run gave no value."""
        value = next(iter(self.scaled_residuals.values()), None)
        return math.nan if value is None else value

    def to_dict(self) -> dict[str, Any]:
        data = {k: getattr(self, k) for k in ("number", "iteration", "phase", "variables", "outputs", "residuals",
                                              "scaled_residuals", "status", "error", "source", "hash", "log")}
        data["max_scaled_residual"] = self.scaled if math.isfinite(self.scaled) else None
        if self.bracket is not None:
            data["bracket"] = self.bracket
        return data


def numeric(value: Value | None) -> float | None:
    """A finite number, or None (a missing, non-numeric or non-finite output)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    number = float(value)
    return number if math.isfinite(number) else None


class _Borrowed:
    """The service's runner lent to ``run_sweep`` for one batch: everything but ``close`` goes through."""

    def __init__(self, runner: Runner):
        self._runner = runner
        self.name, self.slots = runner.name, runner.slots

    def submit(self, task):
        return self._runner.submit(task)

    def wait(self, handles, timeout):
        return self._runner.wait(handles, timeout)

    def outcome(self, handle):
        return self._runner.outcome(handle)

    def stop(self) -> None:
        self._runner.stop()

    def kill(self) -> None:
        self._runner.kill()

    def close(self) -> None:
        """The service closes the runner at the end of the targeting."""


class RunService:
    """Runs batches of (problem, point) through the sweep engine in ``output_dir/runs``; remembers every result
    by case hash. ``ran`` and ``cached`` count the runs done now and those found in the folder."""

    def __init__(self, runner: Runner, output_dir: Path, *, record: bool = True, force: bool = False,
                 case_timeout_s: float | None = None, progress=None):
        self.runner = runner
        self.folder = Path(output_dir).resolve() / RUNS_FOLDER
        self.record, self.force, self.case_timeout_s = record, force, case_timeout_s
        self.progress = progress
        self.ran = self.cached = 0
        self._known: dict[str, CaseResult] = {}
        self._on_disk = set(ResultStore(self.folder).finished())
        self._resolvers: dict[int, MappedResolver] = {}

    def close(self) -> None:
        self.runner.close()

    def run(self, items: Sequence[tuple[TargetProblem, Mapping[str, float]]], *,
            again: bool = False) -> list[tuple[CaseResult, str]]:
        """The result of each (problem, point) and where it came from (``RUN``, ``CACHE`` or ``REPEAT``); runs the
        new ones as one sweep (``again``: every one, even those run or recorded before). Raises ``Interrupted``
        when the sweep was interrupted."""
        force = self.force or again
        chosen: list[str | CaseResult] = []  # a case hash, or a result made here
        batch: dict[str, ValidatedCase] = {}
        for problem, point in items:
            overrides = {**problem.overrides, **point}
            try:
                scenario = load_scenario(problem.scenario_path, overrides, resolve=self._resolver(problem))
            except ScenarioError as exc:  # the bounds were probed: a value in between the loader refuses
                chosen.append(CaseResult("", "", dict(point), Status.FAILED, error=str(exc)))
                continue
            digest = case_hash(scenario)
            chosen.append(digest)
            if (again or digest not in self._known) and digest not in batch:
                batch[digest] = ValidatedCase(Case(f"e-{digest}", dict(overrides), where=f"point {point}"), scenario)
        this_batch: dict[str, CaseResult] = {}
        if batch:
            outputs = tuple(dict.fromkeys(a.output for problem, _ in items for a in problem.achieve))
            plan = SweepPlan(SweepSpec("target", outputs), list(batch.values()), self.folder,
                             self.folder / "results.csv", self.record)
            report = run_sweep(plan, _Borrowed(self.runner), force=force, progress=False,
                               case_timeout_s=self.case_timeout_s)
            self.cached += report.skipped
            self.ran += sum(1 for r in report.results if (force or r.hash not in self._on_disk) and r.status not in
                            (Status.PENDING, Status.INTERRUPTED))  # the runs that ended, not those cut short
            if self.progress is not None:
                self.progress.batch(self)
            if report.interrupted:
                raise Interrupted
            for result in report.results:
                this_batch[result.hash] = result
                if result.finished:  # died or timed out: asked again, run again
                    self._known[result.hash] = result
        answers = []
        for entry in chosen:
            if isinstance(entry, CaseResult):
                answers.append((entry, RUN))
            elif entry in this_batch:
                answers.append((this_batch[entry], CACHE if entry in self._on_disk and not force else RUN))
            else:
                answers.append((self._known[entry], REPEAT))
        return answers

    def _resolver(self, problem: TargetProblem) -> MappedResolver:
        key = id(problem.base)
        if key not in self._resolvers:
            self._resolvers[key] = MappedResolver.of_scenario(problem.base, problem.scenario_path)
        return self._resolvers[key]


class ProblemEvaluator:
    """One problem's evaluations, in order; ``evaluate`` asks the lockstep for the runs of new points."""

    def __init__(self, problem: TargetProblem, lockstep: Lockstep):
        self.problem = problem
        self.lockstep = lockstep
        self.evaluations: list[Evaluation] = []
        self._by_point: dict[tuple[float, ...], Evaluation] = {}
        self._lock = threading.Lock()
        self.names = [v.name for v in problem.vary]

    def evaluate(self, points: Sequence[Sequence[float]], phase: str, iteration: int,
                 bracket: int | None = None) -> list[Evaluation]:
        """The evaluations of ``points`` (each a value per varied parameter); new points run in one batch."""
        keys = [tuple(float(v) for v in point) for point in points]
        with self._lock:
            new = [k for k in dict.fromkeys(keys) if k not in self._by_point]
        if new:
            answers = self.lockstep.request([(self.problem, dict(zip(self.names, k, strict=True))) for k in new])
            with self._lock:
                for key, (result, source) in zip(new, answers, strict=True):
                    if key not in self._by_point:  # another thread of this problem may have asked too
                        self._record(key, result, source, phase, iteration, bracket)
        with self._lock:
            return [self._by_point[k] for k in keys]

    def _record(self, key: tuple[float, ...], result: CaseResult, source: str, phase: str, iteration: int,
                bracket: int | None) -> None:
        outputs: dict[str, float | None] = {}
        residuals: dict[str, float | None] = {}
        scaled: dict[str, float | None] = {}
        for goal in self.problem.achieve:
            value = numeric(result.outputs.get(goal.output)) if result.ok else None
            outputs[goal.output] = value
            residuals[goal.output] = None if value is None else value - goal.goal
            scaled[goal.output] = None if value is None else (value - goal.goal) / goal.tol
        error = result.error
        if result.ok and None in outputs.values():
            missing = [g.output for g in self.problem.achieve if outputs[g.output] is None]
            error = f"no numeric value of {', '.join(missing)} at the end of the run " \
                    f"(got {', '.join(repr(result.outputs.get(m)) for m in missing)})"
        evaluation = Evaluation(len(self.evaluations) + 1, iteration, phase, dict(zip(self.names, key, strict=True)),
                                outputs, residuals, scaled, str(result.status), error, source, result.hash,
                                result.log_path, bracket)
        self.evaluations.append(evaluation)
        self._by_point[key] = evaluation


def record_solutions(service: RunService, evaluators: Sequence[ProblemEvaluator],
                     solutions: Sequence[Evaluation | None]) -> None:
    """Run each solution once more, recorded, where its log is missing (its run came from a record written with
    ``--no-record``, or its log was deleted): the solution's run is always recorded. Sets ``Evaluation.log``."""
    wanted = [(evaluator, e) for evaluator, e in zip(evaluators, solutions, strict=True)
              if e is not None and e.hash and not (e.log and Path(e.log).is_file())]
    if wanted:
        answers = service.run([(evaluator.problem, e.variables) for evaluator, e in wanted], again=True)
        for (_, e), (result, _) in zip(wanted, answers, strict=True):
            e.log = result.log_path
