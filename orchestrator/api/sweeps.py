"""``sweep(scenario, grid=… | cases=…) -> DataFrame``: the sweep engine of ``spacecosim sweep`` from Python.

The cases are planned by ``sweep.plan.make_plan`` and run by ``run_plan`` (``sweep.engine.run_sweep`` on a
``LocalRunner`` or a ``DaskRunner``), the two functions ``spacecosim sweep`` runs through too, into the same
folder, records and results table as the CLI: a case already done (same
case hash) is not run again unless ``force``. The frame has one row per case (index ``case``): its parameters,
the tabulated outputs, then ``status``, ``error``, ``wall_time_s``, ``attempts``, ``log`` and ``hash``, the
columns of ``results.csv`` with typed values (docs/api.md).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import Problem, UsageError
from ..model import Value
from .runs import check_overrides

if TYPE_CHECKING:
    import pandas as pd

    from ..sweep.cases import Case
    from ..sweep.engine import SweepPlan, SweepReport

WHERE = "sweep()"


def _plain(value: Any) -> Any:
    """A numpy scalar as its Python value (``numpy.float64`` → float)."""
    return value.item() if hasattr(value, "item") and not isinstance(value, str | bytes) else value


def _missing(value: Any) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value))


def cases_of(cases: Any) -> list[Case]:
    """Cases from a DataFrame (one row per case; a ``case`` column gives the ids, default ``row-0001``…; an empty
    cell (NaN, None) is not overridden) or from a sequence of ``{key: value}`` mappings."""
    from ..sweep.cases import CASE_COLUMN, CASE_ID, Case

    if hasattr(cases, "to_dict") and hasattr(cases, "columns"):
        rows = cases.to_dict(orient="records")
    elif isinstance(cases, Sequence) and not isinstance(cases, str) and all(isinstance(r, Mapping) for r in cases):
        rows = [dict(r) for r in cases]
    else:
        raise UsageError([Problem(WHERE, "cases", f"a pandas DataFrame or a list of {{key: value}} mappings, got "
                                  f"{type(cases).__name__}")], "arguments")
    problems, out = [], []
    for number, row in enumerate(rows, start=1):
        case_id = row.pop(CASE_COLUMN, None)
        case_id = f"row-{number:04d}" if _missing(_plain(case_id)) else str(_plain(case_id))
        if not CASE_ID.fullmatch(case_id):
            problems.append(Problem(WHERE, f"cases row {number}: case", f"case id {case_id!r} must be 1 to 200 "
                                    "letters, digits, '_', '-' or '.', not starting with '-' or '.'"))
        overrides = {k: _plain(v) for k, v in row.items() if not _missing(_plain(v))}
        try:
            overrides = check_overrides(overrides, f"cases row {number}", WHERE)
        except UsageError as exc:
            problems += exc.problems
        out.append(Case(case_id, overrides, WHERE, f"row {number}"))
    if problems:
        raise UsageError(problems, "arguments")
    if not out:
        raise UsageError([Problem(WHERE, "cases", "no cases: at least one row")], "arguments")
    return out


def _check_grid(grid: Any) -> dict[str, list[Value]]:
    if not isinstance(grid, Mapping) or not grid:
        raise UsageError([Problem(WHERE, "grid", "a non-empty mapping {'fmu.parameter': [values]}, got "
                                  f"{grid!r:.80}")], "arguments")
    problems, out = [], {}
    for key, values in grid.items():
        values = values.tolist() if hasattr(values, "tolist") else values  # a numpy array or pandas Series
        if isinstance(values, str | bytes) or not isinstance(values, Sequence):
            values = [values]  # one value: one point along this key
        values = [_plain(v) for v in values]
        if not values:
            problems.append(Problem(WHERE, f"grid[{key!r}]", "no values"))
            continue
        try:
            for value in values:
                check_overrides({key: value}, "grid", WHERE)
        except UsageError as exc:
            problems += exc.problems
            continue
        out[key] = values
    if problems:
        raise UsageError(problems, "arguments")
    return out


def sweep(scenario: str | Path, grid: Mapping[str, Sequence[Value]] | None = None, *, cases: Any = None,
          set: Mapping[str, Value] | None = None, workers: int | None = None,  # noqa: A002 - the CLI's --set
          scheduler: str | None = None, output_dir: str | Path | None = None, results: str | Path | None = None,
          record: bool = True, force: bool = False, case_timeout: float | None = None,
          progress: bool = True) -> pd.DataFrame:
    """Run the cases of ``scenario`` through the sweep engine and return their table (module docstring).

    ``grid``: ``{"fmu.parameter": [values]}``, the Cartesian product (first key slowest); ``cases``: a DataFrame
    (or list of mappings) of cases; with neither, the scenario's ``[sweep]`` cases. ``set`` applies to every
    case. ``workers`` local processes (default: the cores) or the Dask cluster at ``scheduler``; logs and records
    in ``output_dir`` (default ``logs/<sweep name>/``), the table also in ``results`` (default
    ``output_dir/results.csv``). ``frame.attrs``: ``units`` of the columns, ``results_path``, ``output_dir``,
    ``ran``, ``skipped``, ``failed``, ``interrupted``, ``wall_time_s``, ``runner``.

    Raises ``UsageError`` for arguments of the wrong kind, ``ScenarioError``/``SweepError`` for a bad scenario or
    case (every problem listed, nothing run). Failed cases are rows with their status and error, not exceptions.
    """
    from ..resolver import BuildingResolver
    from ..sweep.plan import make_plan

    problems = []
    if not isinstance(scenario, str | os.PathLike):
        problems.append(Problem(WHERE, "scenario", f"a scenario file (.toml), got {type(scenario).__name__}"))
    if grid is not None and cases is not None:
        problems.append(Problem(WHERE, "grid", "give grid or cases, not both (a grid over a table: one row a point)"))
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        problems.append(Problem(WHERE, "workers", f"a positive number of processes, got {workers!r:.40}"))
    if scheduler is not None:
        from ..sweep.engine import scheduler_address_problem

        wrong = scheduler_address_problem(scheduler)
        if wrong is not None:
            problems.append(Problem(WHERE, "scheduler", wrong))
    for name, value in (("output_dir", output_dir), ("results", results)):
        if value is not None and not isinstance(value, str | os.PathLike):
            problems.append(Problem(WHERE, name, f"a path, got {type(value).__name__}"))
    for name, value in (("record", record), ("force", force), ("progress", progress)):
        if not isinstance(value, bool):
            problems.append(Problem(WHERE, name, f"True or False, got {type(value).__name__}"))
    if case_timeout is not None and (isinstance(case_timeout, bool) or not isinstance(case_timeout, int | float)
                                     or not 0 < case_timeout < math.inf):
        problems.append(Problem(WHERE, "case_timeout", f"a positive number of seconds, got {case_timeout!r:.40}"))
    if problems:
        raise UsageError(problems, "arguments")
    overrides = check_overrides(set, "set", WHERE)
    plan = make_plan(Path(scenario), grid=_check_grid(grid) if grid is not None else (),
                     cases=cases_of(cases) if cases is not None else None, overrides=overrides,
                     output_dir=None if output_dir is None else Path(output_dir),
                     results_path=None if results is None else Path(results), record=record,
                     resolve=BuildingResolver())
    report = run_plan(plan, workers=workers, scheduler=scheduler, force=force, progress=progress,
                      case_timeout_s=case_timeout)
    units = {}
    if plan.cases:
        scenario_ = plan.cases[0].scenario
        for key in [*report.results[0].parameters, *plan.spec.outputs] if report.results else []:
            fmu, _, name = key.partition(".")
            instance = scenario_.fmus.get(fmu)
            variable = instance.model.variables.get(name) if instance is not None else None
            if variable is not None:
                units[key] = variable.unit or ""
    return results_frame(report, plan.spec.outputs, units, plan.output_dir)


def run_plan(plan: SweepPlan, *, workers: int | None = None, scheduler: str | None = None, force: bool = False,
             progress: bool = True, case_timeout_s: float | None = None,
             checkpoint_every_ns: int | None = None) -> SweepReport:
    """Run the cases of ``plan`` on ``make_runner(workers, scheduler)``: the one path of ``sweep()`` and of
    ``spacecosim sweep`` (orchestrator/commands/sweep.py ``execute``) from a plan to its report
    (``sweep.engine.run_sweep``: cached by case hash, results table written)."""
    from ..sweep.engine import make_runner, run_sweep

    return run_sweep(plan, make_runner(workers, scheduler), force=force, progress=progress,
                     case_timeout_s=case_timeout_s, checkpoint_every_ns=checkpoint_every_ns)


def results_frame(report: SweepReport, outputs: Sequence[str], units: Mapping[str, str],
                  output_dir: Path) -> pd.DataFrame:
    """The table of ``report`` as a DataFrame (the columns of ``sweep.results.table_rows``, typed)."""
    from .signals import require_pandas

    pd = require_pandas()
    parameters = list(dict.fromkeys(k for r in report.results for k in r.parameters))
    rows = [{**{k: r.parameters.get(k) for k in parameters}, **{o: r.outputs.get(o) for o in outputs},
             "status": str(r.status), "error": r.error, "wall_time_s": r.wall_time_s, "attempts": r.attempts,
             "log": r.log_path, "hash": r.hash} for r in report.results]
    columns = [*parameters, *outputs, "status", "error", "wall_time_s", "attempts", "log", "hash"]
    frame = pd.DataFrame(rows, columns=columns, index=pd.Index([r.case for r in report.results], name="case"))
    frame.attrs.update(units={"wall_time_s": "s", **units}, results_path=str(report.results_path),
                       output_dir=str(output_dir), ran=report.ran, skipped=report.skipped, failed=report.failed,
                       interrupted=report.interrupted, wall_time_s=report.wall_time_s, runner=report.runner)
    return frame
