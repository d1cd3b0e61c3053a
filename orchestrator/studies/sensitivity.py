"""The noise floor of a scenario: an ensemble of runs with its Real parameters perturbed at a tiny relative size.

Member 0 is the scenario as given (with ``--set``); member k ≥ 1 multiplies every chosen parameter p by
(1 + SIZE·u), u uniform on [−1, 1], drawn for each member and parameter from Python's Mersenne Twister seeded
with ``seed`` (members in order, parameters in sorted order, so that member k's draws do not depend on how many
members there are). The value is computed as p + p·(SIZE·u), so that the perturbation is not first rounded to
a multiple of 2⁻⁵² in the factor. Every member runs through the sweep engine (``orchestrator.sweep``: a fresh
process per member, locally or on a Dask cluster, resumed by case hash), and every summary output — the last
value of each FMU output, plus the run's end time, step count and status — gets its spread over the members
that ran to a normal end: nominal value (member 0), min, max, sample standard deviation, max |Δ| from the
nominal, the relative spread max |Δ|/|nominal| and the amplification, relative spread / SIZE.

To first order Δy/y = SIZE·Σᵢ Sᵢ·uᵢ with Sᵢ = ∂ln y/∂ln pᵢ the relative sensitivities (elasticities), so the
amplification is a sample of |Σᵢ Sᵢuᵢ| and never exceeds Σᵢ|Sᵢ| (reached at uᵢ = sign Sᵢ); an output that is
quantized (a time that is a multiple of the step, a count) or decided by a threshold moves by whole steps or
not at all, and its spread says which.

Which parameters are perturbed (``perturbable``): every FMU variable of causality ``parameter`` whose type is
a 64-bit float (FMI 2.0 Real, FMI 3.0 Float64), that is not ``constant`` and whose value in the scenario (or
the model's start value) is finite and non-zero (a zero cannot be perturbed relatively). Integers,
enumerations, Booleans, strings and Float32 (whose spacing, 2⁻²³, swallows any small perturbation) are never
perturbed, nor are inputs. ``vary`` restricts the choice to given names or fnmatch patterns (``tether.*``).
See docs/sensitivity.md.
"""

from __future__ import annotations

import fnmatch
import math
import random as stdrandom
import statistics
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from ..compose import COMMAND_LINE
from ..errors import Problem, ScenarioError, SweepError, show
from ..model import Scenario, Value
from ..resolver import BuildingResolver, MappedResolver, Resolver
from ..scenario import load_scenario
from ..sweep.cases import Case, validate_cases
from ..sweep.engine import Runner, SweepPlan, SweepReport, make_runner, run_sweep
from ..sweep.results import CaseResult
from ..sweep.spec import SweepSpec, all_outputs

DEFAULT_MEMBERS = 16
DEFAULT_RELATIVE = 1e-12
MAX_MEMBERS = 10_000  # every member is validated (a scenario load) before anything runs
MIN_RELATIVE = 2.0**-52  # below the spacing of doubles near 1 a relative perturbation is mostly rounded away
MAX_RELATIVE = 1.0  # exclusive: 1 + SIZE·u must stay positive (the perturbation never flips a sign)
MEMBERS_FILE = "members.csv"
RUN_END, RUN_STEPS, RUN_STATUS = "run.end_s", "run.steps", "run.status"  # the run's own summary figures
PERTURBED_TYPES = ("Real", "Float64")  # Variable.fmi_type of a 64-bit float (FMI 2.0, FMI 3.0)
MEMBERS_OPTION, RELATIVE_OPTION, SEED_OPTION, VARY_OPTION = "-n", "--relative", "--seed", "--vary"


@dataclass(frozen=True)
class Parameter:
    """A perturbed parameter: ``<fmu>.<name>``, its nominal value and unit."""

    key: str
    nominal: float
    unit: str = ""


@dataclass(frozen=True)
class Member:
    """One member of the ensemble: its index, case id, the u of each parameter and the values it sets."""

    index: int
    id: str
    u: Mapping[str, float]
    overrides: Mapping[str, float]


@dataclass(frozen=True)
class SensitivityPlan:
    """A validated ensemble: the sweep that runs it, the perturbed parameters and each member's draws."""

    sweep: SweepPlan
    scenario: Scenario  # the base (member 0's) scenario
    parameters: tuple[Parameter, ...]
    members: tuple[Member, ...]
    relative: float
    seed: int


@dataclass
class Spread:
    """The spread of one summary output over the members that ended normally.

    ``kind`` is "number" (every value an int or float) or "value" (Booleans, strings, mixed); for a value only
    ``nominal``, ``identical`` and ``values`` (each distinct value and how many members gave it) are set. The
    number fields are None when member 0 did not end normally (``nominal``, the Δ fields) or some value is not
    finite (then ``nonfinite`` counts them).
    """

    key: str
    unit: str
    kind: str
    members: int  # how many members gave a value
    nominal: Value | None
    identical: bool  # every member gave the nominal value, bit for bit
    min: float | None = None
    max: float | None = None
    std: float | None = None  # sample standard deviation (n − 1) over the members, member 0 included
    max_abs_delta: float | None = None  # max |value − nominal|
    relative_spread: float | None = None  # max_abs_delta / |nominal| (None for a nominal of 0)
    amplification: float | None = None  # relative_spread / relative size
    nonfinite: int = 0
    values: list[tuple[Value, int]] = field(default_factory=list)  # kind "value": distinct values, counts


@dataclass
class SensitivityResult:
    """What an ensemble gave: its settings, the perturbed parameters, each member's record, every spread."""

    scenario: str  # the scenario's name
    file: str
    relative: float
    seed: int
    parameters: tuple[Parameter, ...]
    members: tuple[Member, ...]
    results: list[CaseResult]  # one per member, in member order (the sweep's records)
    spreads: list[Spread]
    report: SweepReport = field(repr=False)
    wall_time_s: float = 0.0

    @property
    def interrupted(self) -> bool:
        return self.report.interrupted

    @property
    def failures(self) -> list[CaseResult]:
        """Members that ran and did not end normally (failed, died, timed out)."""
        return self.report.failures

    @property
    def ok(self) -> int:
        return self.report.ok

    def spread(self, key: str) -> Spread:
        """The spread of ``key`` (``<fmu>.<output>``, ``run.end_s``, ``run.steps`` or ``run.status``)."""
        for item in self.spreads:
            if item.key == key:
                return item
        raise KeyError(key)

    def to_dict(self) -> dict[str, Any]:
        """The result for JSON: settings, parameters, members (status and u, no outputs), spreads."""
        return {
            "scenario": self.scenario, "file": self.file, "relative": self.relative, "seed": self.seed,
            "members": len(self.members), "ok": self.ok, "failed": len(self.failures),
            "interrupted": self.interrupted, "wall_time_s": self.wall_time_s, "runner": self.report.runner,
            "parameters": [asdict(p) for p in self.parameters],
            "member_runs": [{"member": m.index, "case": r.case, "status": str(r.status), "error": r.error,
                             "sim_end_s": r.sim_end_s, "steps": r.steps, "u": dict(m.u)}
                            for m, r in zip(self.members, self.results, strict=True)],
            "spreads": {s.key: {k: v for k, v in asdict(s).items() if k != "key"} for s in self.spreads},
        }

    def member_summaries(self) -> list[dict[str, Any]]:
        """Each member's own summary: the values it set, its status, end time, steps and every output."""
        return [{"member": m.index, "case": r.case, "status": str(r.status), "error": r.error,
                 "sim_end_s": r.sim_end_s, "steps": r.steps, "parameters": dict(m.overrides), "u": dict(m.u),
                 "outputs": dict(r.outputs), "log": r.log_path, "hash": r.hash}
                for m, r in zip(self.members, self.results, strict=True)]


# ----------------------------------------------------------------------------------------------- options


def _whole(value: Any, option: str, low: int, high: int | None, what: str, problems: list[Problem]) -> int | None:
    text = value.strip() if isinstance(value, str) else value
    number = None
    if isinstance(text, int) and not isinstance(text, bool):
        number = text
    elif isinstance(text, str):
        try:
            number = int(text, 10)
        except ValueError:
            number = None
    if number is None:
        problems.append(Problem(COMMAND_LINE, option, f"expected {what}, got {show(value)}"))
        return None
    if number < low or (high is not None and number > high):
        problems.append(Problem(COMMAND_LINE, option, f"expected {what}, got {number}"))
        return None
    return number


def check_options(members: int | str, relative: float | str, seed: int | str,
                  problems: list[Problem]) -> tuple[int | None, float | None, int | None]:
    """``members``, ``relative`` and ``seed`` (numbers, or their text from the command line) checked: each bad
    one appends a ``Problem`` and comes back None."""
    count = _whole(members, MEMBERS_OPTION, 2, MAX_MEMBERS, f"a whole number of members from 2 (member 0, the "
                   f"nominal run, and one perturbed member) to {MAX_MEMBERS}", problems)
    size = None
    try:
        if isinstance(relative, bool) or not isinstance(relative, int | float | str):
            raise ValueError
        size = float(relative.strip() if isinstance(relative, str) else relative)
    except (ValueError, OverflowError):
        problems.append(Problem(COMMAND_LINE, RELATIVE_OPTION, f"expected a number, got {show(relative)}"))
    if size is not None and not MIN_RELATIVE <= size < MAX_RELATIVE:
        problems.append(Problem(COMMAND_LINE, RELATIVE_OPTION,
                                f"the relative size must be at least 2^-52 ({MIN_RELATIVE:.3g}: smaller "
                                f"perturbations are rounded away) and below {MAX_RELATIVE:g} (1 + SIZE·u must stay "
                                f"positive), got {show(relative)}"))
        size = None
    seed_value = _whole(seed, SEED_OPTION, 0, None, "a whole number ≥ 0", problems)
    return count, size, seed_value


# ----------------------------------------------------------------------------------------------- parameters


def _value(scenario: Scenario, fmu: str, name: str) -> Value | None:
    instance = scenario.fmus[fmu]
    return instance.parameters.get(name, instance.model.variables[name].start)


def why_not_perturbed(scenario: Scenario, fmu: str, name: str) -> str | None:
    """Why ``<fmu>.<name>`` is not perturbed (None when it is): the rule of the module docstring."""
    variable = scenario.fmus[fmu].model.variables[name]
    if variable.causality != "parameter":
        return f"it is {'an' if variable.causality[0] in 'aeiou' else 'a'} {variable.causality}, not a parameter"
    if variable.fmi_type not in PERTURBED_TYPES:
        kind = variable.fmi_type if variable.type == "Real" else variable.type  # Float32; Integer, String, …
        return f"it is {'an' if kind[0] in 'AEIOU' else 'a'} {kind} parameter: only 64-bit floats are perturbed"
    if variable.variability == "constant":
        return "it is a constant"
    value = _value(scenario, fmu, name)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        return f"it has no finite value ({show(value)})"
    if value == 0:
        return "its value is 0, which a relative perturbation leaves at 0"
    return None


def perturbable(scenario: Scenario) -> list[Parameter]:
    """Every parameter of the scenario's FMUs that is perturbed by default, in FMU and model order."""
    found = []
    for fmu, instance in scenario.fmus.items():
        for name, variable in instance.model.variables.items():
            if why_not_perturbed(scenario, fmu, name) is None:
                found.append(Parameter(f"{fmu}.{name}", float(_value(scenario, fmu, name)), variable.unit))
    return found


def choose(scenario: Scenario, vary: Sequence[str], problems: list[Problem]) -> list[Parameter]:
    """The parameters to perturb: all of ``perturbable`` or, with ``vary``, those its names or fnmatch patterns
    select; a name that is not a variable, one that is not perturbable (and why) and a pattern that selects
    nothing append a ``Problem`` each."""
    candidates = perturbable(scenario)
    if not vary:
        if not candidates:
            problems.append(Problem(str(scenario.file), "fmus", "no parameter to perturb: no FMU has a parameter "
                                    "that is a 64-bit float with a finite, non-zero value"))
        return candidates
    chosen: dict[str, Parameter] = {}
    for text in vary:
        option = f"{VARY_OPTION} {text}"
        if not isinstance(text, str) or not text.strip():
            problems.append(Problem(COMMAND_LINE, option, "expected <fmu>.<parameter> or a pattern such as tether.*"))
            continue
        text = text.strip()
        if any(c in text for c in "*?["):
            matched = [p for p in candidates if fnmatch.fnmatchcase(p.key, text)]
            if not matched:
                problems.append(Problem(COMMAND_LINE, option, "the pattern selects none of the perturbable parameters"))
            chosen.update((p.key, p) for p in matched)
            continue
        fmu, _, name = text.partition(".")
        instance = scenario.fmus.get(fmu)
        if instance is None or not name:
            what = "" if instance is not None else f"; the scenario's FMUs: {', '.join(scenario.fmus)}"
            problems.append(Problem(COMMAND_LINE, option, f"expected <fmu>.<parameter>{what}"))
            continue
        if name not in instance.model.variables:
            close = fnmatch.filter(instance.model.variables, f"*{name[:4]}*")[:3]
            hint = f" (did you mean {', '.join(close)}?)" if close else ""
            problems.append(Problem(COMMAND_LINE, option, f"{instance.model.model_name} has no variable "
                                    f"{show(name)}{hint}"))
            continue
        why = why_not_perturbed(scenario, fmu, name)
        if why is not None:
            problems.append(Problem(COMMAND_LINE, option, f"{text} cannot be perturbed: {why}"))
            continue
        chosen.update((p.key, p) for p in candidates if p.key == text)
    return [p for p in candidates if p.key in chosen]


def draw_members(parameters: Sequence[Parameter], members: int, relative: float, seed: int) -> list[Member]:
    """Member 0 (no overrides) and members 1 … members − 1: each parameter p set to p + p·(relative·u), u uniform
    on [−1, 1] from ``random.Random(seed)``, members in order, parameters sorted by key."""
    rng = stdrandom.Random(seed)
    nominal = {p.key: p.nominal for p in parameters}
    keys = sorted(nominal)
    drawn = [Member(0, member_id(0), {}, {})]
    for index in range(1, members):
        u = {key: rng.uniform(-1.0, 1.0) for key in keys}
        drawn.append(Member(index, member_id(index), u,
                            {key: nominal[key] + nominal[key] * (relative * u[key]) for key in keys}))
    return drawn


def member_id(index: int) -> str:
    return f"member-{index:04d}"


# ----------------------------------------------------------------------------------------------- the plan


def plan_sensitivity(scenario_path: str | Path, *, members: int | str = DEFAULT_MEMBERS,
                     relative: float | str = DEFAULT_RELATIVE, seed: int | str = 0, vary: Sequence[str] = (),
                     overrides: Mapping[str, Value] | None = None, output_dir: Path | None = None,
                     record: bool = False, resolve: Resolver | None = None,
                     problems: Sequence[Problem] = ()) -> SensitivityPlan:
    """Check the options, load the scenario (``overrides``: ``--set``), choose the parameters, draw the members
    and validate them as sweep cases, before anything runs. Raises one ``SweepError`` listing every problem
    (``problems`` found earlier, e.g. in ``--set``, the options, the scenario's, ``vary``'s), each with its file
    and key. Records go to ``output_dir`` (default ``logs/sensitivity/<scenario name>/``), with ``record`` an MCAP
    log per member too."""
    problems = list(problems)
    count, size, seed_value = check_options(members, relative, seed, problems)
    resolve = resolve if resolve is not None else BuildingResolver()
    try:
        base = load_scenario(scenario_path, overrides, resolve=resolve)
    except ScenarioError as exc:
        raise SweepError(problems=[*problems, *exc.problems], what="sensitivity analysis") from None
    parameters = choose(base, vary, problems)
    name = base.simulation.name
    folder = (Path(output_dir) if output_dir is not None else Path.cwd() / "logs" / "sensitivity" / name).resolve()
    if folder.exists() and not folder.is_dir():
        problems.append(Problem(COMMAND_LINE, "-o", f"{folder} is a file, not a folder"))
    if problems or count is None or size is None or seed_value is None:
        raise SweepError(problems=problems, what="sensitivity analysis")
    drawn = draw_members(parameters, count, size, seed_value)
    cases = [Case(m.id, dict(m.overrides), COMMAND_LINE, f"member {m.index}") for m in drawn]
    validated = validate_cases(Path(scenario_path), cases, overrides,
                               resolve=MappedResolver.of_scenario(base, Path(scenario_path)))
    spec = SweepSpec(f"sensitivity {name}", tuple(all_outputs(base)))
    sweep = SweepPlan(spec, validated, folder, folder / MEMBERS_FILE, record)
    return SensitivityPlan(sweep, base, tuple(parameters), tuple(drawn), size, seed_value)


# ----------------------------------------------------------------------------------------------- spreads


def _identity(value: Any) -> tuple[str, str]:
    """Bit-for-bit identity of a value (0.0 and −0.0 differ, two NaNs of the same repr agree)."""
    return type(value).__name__, repr(value)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _std(values: Sequence[float]) -> float:
    try:
        return statistics.stdev(values)  # exact (rational) arithmetic, then rounded once
    except OverflowError:  # values near the float limit: the same, scaled
        scale = max(abs(v) for v in values)
        return statistics.stdev([v / scale for v in values]) * scale


def spread_of(key: str, unit: str, values: Sequence[Value], nominal: Value | None, relative: float) -> Spread:
    """The spread of one output's ``values`` (one per member that ended normally) about ``nominal`` (member 0's
    value, None if member 0 did not end normally)."""
    ids = {_identity(v) for v in values}
    identical = nominal is not None and ids == {_identity(nominal)}
    if not values or not all(_is_number(v) for v in values):
        counts: dict[tuple[str, str], list] = {}
        for v in values:
            counts.setdefault(_identity(v), [v, 0])[1] += 1
        return Spread(key, unit, "value", len(values), nominal, identical,
                      values=[(v, n) for v, n in counts.values()])
    numbers = [float(v) for v in values]
    nonfinite = sum(1 for v in numbers if not math.isfinite(v))
    item = Spread(key, unit, "number", len(values), nominal, identical, nonfinite=nonfinite)
    if nonfinite:
        return item
    item.min, item.max = min(numbers), max(numbers)
    item.std = _std(numbers) if len(numbers) > 1 else 0.0
    if _is_number(nominal) and math.isfinite(nominal):
        item.max_abs_delta = max(abs(v - nominal) for v in numbers)
        if nominal != 0:
            item.relative_spread = item.max_abs_delta / abs(nominal)
            item.amplification = item.relative_spread / relative
    return item


def spreads(plan: SensitivityPlan, results: Sequence[CaseResult]) -> list[Spread]:
    """The spread of every FMU output (model order), then of the run's end time, steps and status."""
    ok = [r for r in results if r.ok]
    member0 = results[0] if results and results[0].ok else None
    units = {f"{name}.{v.name}": v.unit for name, inst in plan.scenario.fmus.items()
             for v in inst.model.variables.values()}
    items = []
    for key in plan.sweep.spec.outputs:
        values = [r.outputs[key] for r in ok if key in r.outputs]
        nominal = member0.outputs.get(key) if member0 is not None else None
        items.append(spread_of(key, units.get(key, ""), values, nominal, plan.relative))
    for key, unit, get in ((RUN_END, "s", lambda r: r.sim_end_s), (RUN_STEPS, "", lambda r: r.steps),
                           (RUN_STATUS, "", lambda r: str(r.status))):
        values = [get(r) for r in ok if get(r) is not None]
        items.append(spread_of(key, unit, values, get(member0) if member0 is not None else None, plan.relative))
    return items


# ----------------------------------------------------------------------------------------------- running


def run_sensitivity(plan: SensitivityPlan, runner: Runner, *, force: bool = False, progress: bool = True,
                    case_timeout_s: float | None = None) -> SensitivityResult:
    """Run the plan's members on ``runner`` (closed at the end) with the sweep engine (members already
    recorded in the output folder are not run again, unless ``force``) and compute the spreads. After Ctrl-C
    the result says ``interrupted`` and its spreads are over the members done so far."""
    started = time.perf_counter()
    report = run_sweep(plan.sweep, runner, force=force, progress=progress, case_timeout_s=case_timeout_s)
    return SensitivityResult(plan.scenario.simulation.name, str(plan.scenario.file), plan.relative, plan.seed,
                             plan.parameters, plan.members, report.results, spreads(plan, report.results), report,
                             time.perf_counter() - started)


def sensitivity(scenario_path: str | Path, *, members: int = DEFAULT_MEMBERS, relative: float = DEFAULT_RELATIVE,
                seed: int = 0, vary: Sequence[str] = (), overrides: Mapping[str, Value] | None = None,
                workers: int | None = None, scheduler: str | None = None, output_dir: Path | None = None,
                record: bool = False, force: bool = False, progress: bool = False) -> SensitivityResult:
    """Plan and run an ensemble (``plan_sensitivity``, ``run_sensitivity``) on ``workers`` local processes or
    the Dask cluster at ``scheduler``; what ``spacecosim sensitivity`` computes."""
    plan = plan_sensitivity(scenario_path, members=members, relative=relative, seed=seed, vary=vary,
                            overrides=overrides, output_dir=output_dir, record=record)
    runner = make_runner(workers, scheduler)
    return run_sensitivity(plan, runner, force=force, progress=progress)


__all__ = ["DEFAULT_MEMBERS", "DEFAULT_RELATIVE", "Member", "Parameter", "SensitivityPlan", "SensitivityResult",
           "Spread", "choose", "draw_members", "perturbable", "plan_sensitivity", "run_sensitivity",
           "sensitivity", "spread_of", "spreads"]
