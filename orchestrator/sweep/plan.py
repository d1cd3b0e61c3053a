"""From a scenario and case options to a validated ``SweepPlan`` (nothing runs before every case is valid)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from ..checkpoint import require_serializable
from ..compose import COMMAND_LINE
from ..errors import CheckpointError, Problem
from ..model import Value
from ..outputs import sweep_output_problems
from ..resolver import BuildingResolver, MappedResolver, Resolver
from ..scenario import load_scenario
from .cases import Case, cases_from_csv, cases_from_grid, cases_from_random, combine, parse_grid, validate_cases
from .engine import SweepPlan
from .results import RESUMED
from .spec import SweepSpec, parse_spec

RESULTS_FILE = "results.csv"


def make_plan(scenario_path: Path, *, cases_file: Path | None = None,
              grid: Sequence[str] | Mapping[str, Sequence[Value]] = (),
              random_count: int | None = None, seed: int = 0, overrides: Mapping[str, Value] | None = None,
              cases: Sequence[Case] | None = None, output_dir: Path | None = None, results_path: Path | None = None,
              outputs: Sequence[str] | None = None, record: bool = True,
              resolve: Resolver | None = None) -> SweepPlan:
    """Build and validate a sweep of ``scenario_path``.

    Cases are the Cartesian product of ``cases_file`` rows, ``grid`` points and ``random_count`` draws (those
    given; ``grid`` as ``--grid`` texts ``KEY=V1,V2`` or a mapping ``{key: [values]}``); with none of them,
    the scenario's ``[sweep] cases`` and ``[sweep.grid]``; ``cases`` gives them ready-made instead.
    ``overrides`` apply to every case (a case's own value wins). Raises ``ScenarioError`` for a bad base
    scenario and one ``SweepError`` listing every bad case otherwise.

    The FMUs are resolved (built if stale) once, for the base scenario, by ``resolve`` (the command's resolver;
    a new ``BuildingResolver`` by default); the cases are validated with the paths found then.
    """
    base = load_scenario(scenario_path, overrides, resolve=resolve if resolve is not None else BuildingResolver())
    problems: list[Problem] = []
    spec = parse_spec(base, problems)
    if outputs is not None:
        spec = SweepSpec(spec.name, tuple(outputs), spec.cases_file, spec.grid, spec.random)
    if cases is None:
        from_command_line = cases_file is not None or bool(grid) or random_count is not None
        csv_path = cases_file if from_command_line else spec.cases_file
        csv_cases = cases_from_csv(Path(csv_path), base, problems) if csv_path is not None else []
        if from_command_line:
            points = grid if isinstance(grid, Mapping) else parse_grid(grid, problems)
            grid_cases = cases_from_grid(points, base, COMMAND_LINE, problems) if grid else []
        else:
            grid_cases = cases_from_grid(spec.grid, base, str(base.file), problems) if spec.grid else []
        random_cases = []
        if random_count is not None:
            if random_count < 1:
                problems.append(Problem(COMMAND_LINE, "--random", f"must be a positive count, got {random_count}"))
            else:
                random_cases = cases_from_random(spec.random, random_count, seed, base, problems)
        cases = combine(csv_cases, grid_cases, random_cases)
        if not cases and not problems:
            problems.append(Problem(COMMAND_LINE, "cases", "no cases: give --cases FILE.csv, --grid or --random N "
                                    "(or [sweep] cases / [sweep.grid] in the scenario)"))
    folder = Path(output_dir) if output_dir is not None else Path.cwd() / "logs" / spec.name
    results = Path(results_path or folder / RESULTS_FILE)
    problems += sweep_output_problems(folder, results)  # where the sweep writes, checked before anything runs
    validated = validate_cases(Path(scenario_path), cases, overrides, problems,
                               resolve=MappedResolver.of_scenario(base, Path(scenario_path)))
    return SweepPlan(spec, validated, folder.resolve(), results.resolve(), record)


def checkpoint_interval(plan: SweepPlan, seconds: float) -> int:
    """``--checkpoint-every SECONDS`` in ns, checked before anything runs: the cases need logs, FMUs that can
    serialize their state, and ids that are not another case's resumed log (``<case>.resumed-<n>``); one
    ``CheckpointError`` lists every problem."""
    problems = []
    if not plan.record:
        problems.append("--checkpoint-every writes into the cases' logs: it cannot go with --no-record")
    for validated in plan.cases:
        try:
            require_serializable(validated.scenario)
        except CheckpointError as exc:
            if str(exc) not in problems:
                problems.append(str(exc))
    clashing = [v.case.id for v in plan.cases if RESUMED.search(f"{v.case.id}.mcap")]
    if clashing:
        problems.append("case ids ending in '.resumed-<n>' name the logs of resumed cases; rename "
                        f"{', '.join(clashing[:5])}{' …' if len(clashing) > 5 else ''}")
    if problems:
        raise CheckpointError(problems[0] if len(problems) == 1 else
                              f"{len(problems)} problems with --checkpoint-every:\n"
                              + "\n".join(f"  - {p}" for p in problems))
    return max(1, round(seconds * 1e9))
