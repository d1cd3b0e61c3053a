"""Targeting: vary scenario parameters until the run's outputs reach goals (``spacecosim target``).

``target(scenario, vary=…, achieve=…)`` solves one problem, ``target_many(problems)`` several at once with their
runs batched together (Table 1's rows); both return ``TargetResult``s. The modules: ``spec`` (the problem and
its checks), ``evaluate`` (points → runs through the sweep engine, the cache), ``lockstep`` (batching the solver
threads' runs), ``solve`` (bracketing and the corrector), ``result`` (the result and the evaluations table).
See docs/targeting.md. Nothing heavy is imported until a targeting runs (scipy and the engine's runners).
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

from ..model import Value
from ..resolver import BuildingResolver, Resolver
from .result import TargetResult, TargetStatus, write_evaluations
from .spec import Achieve, TargetOptions, TargetProblem, Vary, make_problem

__all__ = ["Achieve", "TargetOptions", "TargetProblem", "TargetResult", "TargetStatus", "Vary", "check_writable",
           "make_problem", "target", "target_many"]


def check_writable(paths: Mapping[str, Path]) -> None:
    """Before anything runs, and creating nothing: the folder of ``-o`` and each file (``{option: path}``) can be
    written; one ``UsageError`` lists those that cannot (``outputs.check_outputs``, as every command's)."""
    from ..outputs import check_outputs

    check_outputs(files={option: path for option, path in paths.items() if option != "-o"},
                  folders={option: path for option, path in paths.items() if option == "-o"})


def default_output_dir(problem: TargetProblem) -> Path:
    """``logs/target-<scenario name>/`` under the working directory."""
    return Path.cwd() / "logs" / f"target-{problem.base.simulation.name}"


def target(scenario: str | Path, vary: object, achieve: object, *, overrides: Mapping[str, Value] | None = None,
           method: str = "auto", scan_points: int | None = None, max_iterations: int | None = None,
           diff_step: float | None = None, output_dir: str | Path | None = None, evaluations_csv: str | Path | None
           = None, record: bool = True, workers: int | None = None, scheduler: str | None = None, force: bool = False,
           case_timeout_s: float | None = None, progress: bool = False,
           resolve: Resolver | None = None) -> TargetResult:
    """Vary ``vary`` within their bounds until ``achieve`` is met; the run's summary outputs are the goals.

    ``vary``: texts ``"NAME=LOW:HIGH[:START]"``, ``Vary`` objects, or ``{name: (low, high[, start])}``;
    ``achieve``: texts ``"OUTPUT=VALUE[:TOL]"``, ``Achieve`` objects, or ``{output: value or (value, tol)}``.
    Runs go through the sweep engine (``workers`` local processes, or the Dask cluster at ``scheduler``) into
    ``output_dir/runs`` (default ``logs/target-<name>/``), each cached by its case hash. Raises ``UsageError``
    for bad options and ``ScenarioError`` for a bad scenario; never raises for a goal that is not met (see
    ``TargetResult.status``).
    """
    defaults = TargetOptions()
    options = TargetOptions(method, defaults.scan_points if scan_points is None else scan_points,
                            defaults.max_iterations if max_iterations is None else max_iterations,
                            defaults.diff_step if diff_step is None else diff_step)
    problem = make_problem(scenario, vary, achieve, overrides=overrides, options=options,
                           resolve=resolve if resolve is not None else BuildingResolver())
    folder = Path(output_dir) if output_dir is not None else default_output_dir(problem)
    csv_path = Path(evaluations_csv) if evaluations_csv is not None else folder / "evaluations.csv"
    return target_many([problem], output_dir=folder, evaluations_csv=[csv_path], record=record, workers=workers,
                       scheduler=scheduler, force=force, case_timeout_s=case_timeout_s, progress=progress)[0]


def target_many(problems: Sequence[TargetProblem], *, output_dir: str | Path | None = None,
                evaluations_csv: Sequence[str | Path] | None = None, record: bool = True, workers: int | None = None,
                scheduler: str | None = None, force: bool = False, case_timeout_s: float | None = None,
                progress: bool = False) -> list[TargetResult]:
    """Solve every problem (from ``make_problem``) at once: each in a solver thread, their runs batched together
    through one runner into ``output_dir/runs`` (shared: a point two problems need runs once). Each problem's
    evaluations go to ``evaluations_csv[i]`` (default ``output_dir/evaluations-<name>.csv``)."""
    from ..sweep.engine import make_runner
    from .evaluate import ProblemEvaluator, RunService, record_solutions
    from .lockstep import Interrupted, Lockstep
    from .progress import TargetProgress
    from .solve import run_all

    if not problems:
        return []
    started = time.perf_counter()
    folder = (Path(output_dir) if output_dir is not None else default_output_dir(problems[0])).resolve()
    tables = [Path(p) for p in evaluations_csv] if evaluations_csv is not None else [
        folder / f"evaluations-{p.name or i + 1}.csv" for i, p in enumerate(problems)]
    check_writable({"-o": folder / "runs", **{f"--evaluations {t}": t for t in tables}})
    runner = make_runner(workers, scheduler)
    bar = TargetProgress(problems[0].name if len(problems) == 1 else f"{len(problems)} problems", enabled=progress)
    service = RunService(runner, folder, record=record, force=force, case_timeout_s=case_timeout_s, progress=bar)
    lockstep = Lockstep(service.run)
    evaluators = [ProblemEvaluator(problem, lockstep) for problem in problems]
    try:
        results = run_all(lockstep, evaluators)
        if record and not lockstep.interrupted:
            with contextlib.suppress(Interrupted, KeyboardInterrupt):  # the solutions stand; the next run logs them
                record_solutions(service, evaluators, [r.solution for r in results])
    finally:
        bar.close()
        service.close()
    wall = time.perf_counter() - started
    for result, table, evaluator in zip(results, tables, evaluators, strict=True):
        result.runs_run, result.runs_cached = service.ran, service.cached
        result.wall_time_s, result.runner, result.output_dir = wall, runner.name, str(folder)
        result.evaluations_csv = str(write_evaluations(table, evaluator.problem, result.evaluations))
    return results
