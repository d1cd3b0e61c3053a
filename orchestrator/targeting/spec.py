"""What a targeting problem is: the varied parameters (``--vary``), the goals (``--achieve``), the options.

``--vary NAME=LOW:HIGH[:START]`` names a Real FMU parameter (``<fmu>.<parameter>``), its bounds and its starting
value (default: the middle of the bounds); ``--achieve OUTPUT=VALUE[:TOL]`` names a numeric FMU output, the value
it must reach at the end of the run and the tolerance (default ``DEFAULT_RELATIVE_TOLERANCE``·max(1, |VALUE|), in
the output's unit). ``parse_vary``/``parse_achieve`` read the texts; ``make_problem`` checks them against the
scenario's model descriptions and raises one ``UsageError`` listing every problem, each with the option it is in.
See docs/targeting.md.
"""

from __future__ import annotations

import fnmatch
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from ..compose import COMMAND_LINE
from ..errors import Problem, ScenarioError, UsageError, show
from ..model import Scenario, Value
from ..resolver import MappedResolver, Resolver
from ..scenario import load_scenario

DEFAULT_RELATIVE_TOLERANCE = 1e-6  # a goal's default tolerance: 1e-6·max(1, |VALUE|) in the output's unit
DEFAULT_SCAN_POINTS = 9  # the bracketing scan: 9 evenly spaced points, bounds included (8 intervals)
DEFAULT_MAX_ITERATIONS = 50  # Brent steps per bracket; corrector iterations (least_squares' max_nfev)
DEFAULT_DIFF_STEP = 1e-4  # the finite-difference step of the Jacobian, as a fraction of each variable's bounds
METHODS = ("auto", "bracket", "dogbox", "trf")  # bracketing; least_squares' two bounded trust-region methods
VARY, ACHIEVE = "--vary", "--achieve"
NUMERIC_OUTPUTS = ("Real", "Integer")


@dataclass(frozen=True)
class Vary:
    """A varied parameter: ``name`` (``<fmu>.<parameter>``) within [``low``, ``high``], starting at ``start``."""

    name: str
    low: float
    high: float
    start: float | None = None  # None: the middle of the bounds

    @property
    def start_value(self) -> float:
        return self.start if self.start is not None else 0.5 * (self.low + self.high)

    @property
    def width(self) -> float:
        return self.high - self.low

    def text(self) -> str:
        return f"{self.name}={self.low:.17g}:{self.high:.17g}" + (
            f":{self.start:.17g}" if self.start is not None else "")


@dataclass(frozen=True)
class Achieve:
    """A goal: the output ``output`` (``<fmu>.<output>``) at the end of the run equals ``goal`` within
    ``tolerance`` (None: ``default_tolerance(goal)``)."""

    output: str
    goal: float
    tolerance: float | None = None

    @property
    def tol(self) -> float:
        return self.tolerance if self.tolerance is not None else default_tolerance(self.goal)

    def text(self) -> str:
        return f"{self.output}={self.goal:.17g}" + (f":{self.tolerance:.17g}" if self.tolerance is not None else "")


def default_tolerance(goal: float) -> float:
    """A goal's tolerance when none is given: ``DEFAULT_RELATIVE_TOLERANCE``·max(1, |goal|)."""
    return DEFAULT_RELATIVE_TOLERANCE * max(1.0, abs(goal))


@dataclass(frozen=True)
class TargetOptions:
    """How to solve: ``method`` (auto: bracketing for one variable and one goal, otherwise the corrector with
    least_squares' ``dogbox``; ``trf`` is its other bounded method), the scan's points, the iteration limit and
    the Jacobian's step."""

    method: str = "auto"
    scan_points: int = DEFAULT_SCAN_POINTS
    max_iterations: int = DEFAULT_MAX_ITERATIONS
    diff_step: float = DEFAULT_DIFF_STEP


@dataclass(frozen=True)
class TargetProblem:
    """A validated targeting problem: the scenario (composed with ``overrides``), what varies, what to achieve."""

    scenario_path: Path
    base: Scenario
    vary: tuple[Vary, ...]
    achieve: tuple[Achieve, ...]
    overrides: Mapping[str, Value] = field(default_factory=dict)
    options: TargetOptions = TargetOptions()
    name: str = ""  # names the problem in target_many's files (default: the scenario's name)

    @property
    def method(self) -> str:
        if self.options.method != "auto":
            return self.options.method
        return "bracket" if len(self.vary) == 1 and len(self.achieve) == 1 else "dogbox"


# ----------------------------------------------------------------------------------------------- texts


def _number(text: str) -> float:
    value = float(text)  # ValueError for anything else
    if not math.isfinite(value):
        raise ValueError
    return value


def _fields(text: str, flag: str, counts: tuple[int, ...], usage: str, numbers: str,
            problems: list[Problem]) -> tuple[str, list[float], str] | None:
    """``NAME=N1:N2…`` with one of ``counts`` numbers → (name, the numbers, where); a problem (and None) when
    malformed: ``usage`` for the form, ``numbers`` for a number that is not one."""
    name, sep, rest = str(text).partition("=")
    parts = rest.split(":")
    name = name.strip()
    where = f"{flag} {show(text)}"
    if not sep or not name or len(parts) not in counts:
        problems.append(Problem(COMMAND_LINE, where, usage))
        return None
    try:
        return name, [_number(p) for p in parts], where
    except ValueError:
        problems.append(Problem(COMMAND_LINE, where, numbers))
        return None


def parse_vary(text: str, problems: list[Problem]) -> Vary | None:
    """``NAME=LOW:HIGH[:START]`` → ``Vary``; a problem (and None) when malformed."""
    found = _fields(text, VARY, (2, 3), "expected NAME=LOW:HIGH or NAME=LOW:HIGH:START "
                    "(e.g. tether.start_eccentricity=0.02:0.05)", "LOW, HIGH and START must be finite numbers",
                    problems)
    if found is None:
        return None
    name, (low, high, *start), where = found
    return _checked_vary(Vary(name, low, high, start[0] if start else None), where, problems)


def _checked_vary(vary: Vary, where: str, problems: list[Problem]) -> Vary | None:
    if not vary.low < vary.high:
        problems.append(Problem(COMMAND_LINE, where, f"LOW ({vary.low:g}) must be below HIGH ({vary.high:g})"))
        return None
    if not math.isfinite(vary.width):
        problems.append(Problem(COMMAND_LINE, where, "the bounds are too far apart for a 64-bit float"))
        return None
    if vary.start is not None and not vary.low <= vary.start <= vary.high:
        problems.append(Problem(COMMAND_LINE, where, f"START ({vary.start:g}) must be within the bounds "
                                                     f"[{vary.low:g}, {vary.high:g}]"))
        return None
    return vary


def parse_achieve(text: str, problems: list[Problem]) -> Achieve | None:
    """``OUTPUT=VALUE[:TOL]`` → ``Achieve``; a problem (and None) when malformed."""
    found = _fields(text, ACHIEVE, (1, 2), "expected OUTPUT=VALUE or OUTPUT=VALUE:TOL "
                    "(e.g. tether.payload_release_altitude_km=800:0.01)", "VALUE and TOL must be finite numbers",
                    problems)
    if found is None:
        return None
    output, (goal, *tol), where = found
    return _checked_achieve(Achieve(output, goal, tol[0] if tol else None), where, problems)


def _checked_achieve(achieve: Achieve, where: str, problems: list[Problem]) -> Achieve | None:
    if achieve.tolerance is not None and not achieve.tolerance > 0:
        problems.append(Problem(COMMAND_LINE, where, f"TOL must be positive, got {achieve.tolerance:g}"))
        return None
    return achieve


def _as_vary(item: object, value: object, problems: list[Problem]) -> Vary | None:
    """One ``vary`` entry of the Python API: a ``Vary``, a text, or ``name: (low, high[, start])``/``"LOW:HIGH"``."""
    if isinstance(item, Vary):
        return _checked_vary(item, f"{VARY} {show(item.text())}", problems)
    if value is None:
        return parse_vary(str(item), problems)
    if isinstance(value, str):
        return parse_vary(f"{item}={value}", problems)
    if isinstance(value, Sequence) and len(value) in (2, 3):
        return parse_vary(f"{item}=" + ":".join(_text(v) for v in value), problems)
    problems.append(Problem(COMMAND_LINE, f"{VARY} {show(item)}", f"expected (low, high) or (low, high, start), "
                                                                  f"got {show(value)}"))
    return None


def _as_achieve(item: object, value: object, problems: list[Problem]) -> Achieve | None:
    """One ``achieve`` entry of the Python API: an ``Achieve``, a text, or ``output: value``/``(value, tol)``."""
    if isinstance(item, Achieve):
        return _checked_achieve(item, f"{ACHIEVE} {show(item.text())}", problems)
    if value is None:
        return parse_achieve(str(item), problems)
    if isinstance(value, str):
        return parse_achieve(f"{item}={value}", problems)
    if isinstance(value, Sequence) and len(value) in (1, 2):
        return parse_achieve(f"{item}=" + ":".join(_text(v) for v in value), problems)
    if isinstance(value, int | float) and not isinstance(value, bool):
        return parse_achieve(f"{item}={_text(value)}", problems)
    problems.append(Problem(COMMAND_LINE, f"{ACHIEVE} {show(item)}", f"expected a value or (value, tol), "
                                                                     f"got {show(value)}"))
    return None


def _text(value: object) -> str:
    if isinstance(value, bool):
        return str(value)  # not a number: refused by the parser
    return f"{value:.17g}" if isinstance(value, float) else str(value)


def _entries(given: object, option: str, problems: list[Problem]) -> list[tuple[object, object]]:
    """The entries of the API's ``vary``/``achieve``: a mapping's items, a sequence's items, or one item."""
    if isinstance(given, Mapping):
        return list(given.items())
    if isinstance(given, str | Vary | Achieve):
        return [(given, None)]
    if isinstance(given, Sequence):
        return [(item, None) for item in given]
    problems.append(Problem(COMMAND_LINE, option, f"expected texts, a mapping or a list, got {show(given)}"))
    return []


# ----------------------------------------------------------------------------------------------- against the scenario


def _variable_problem(scenario: Scenario, name: str, outputs: bool) -> str | None:
    """Why ``name`` cannot be varied (``outputs`` False) or achieved (True); None when it can."""
    fmu, dot, variable_name = name.partition(".")
    if not dot or not fmu or not variable_name:
        return "expected <fmu>.<" + ("output>" if outputs else "parameter>")
    instance = scenario.fmus.get(fmu)
    if instance is None:
        return f"no FMU named {show(fmu)} in the scenario (it has {', '.join(sorted(scenario.fmus)) or 'none'})"
    variable = instance.model.variables.get(variable_name)
    if variable is None:
        wanted = "output" if outputs else "parameter"
        close = [v for v in fnmatch.filter(instance.model.variables, f"*{variable_name[:4]}*")
                 if (instance.model.variables[v].causality == wanted)][:3]
        hint = f" (did you mean {', '.join(close)}?)" if close else ""
        return f"FMU '{fmu}' ({instance.model.model_name}) has no variable {show(variable_name)}{hint}"
    if outputs:
        if variable.causality != "output":
            return f"'{name}' is a {variable.causality}, not an output"
        if variable.type not in NUMERIC_OUTPUTS:
            return f"'{name}' is a {variable.type} output: a goal needs a number (Real or Integer)"
        return None
    if variable.causality != "parameter" or variable.variability == "constant":
        return f"'{name}' is a {variable.variability} {variable.causality}: only parameters can be varied"
    if variable.type != "Real":
        return f"'{name}' is {variable.type}: only Real parameters can be varied (a solver moves continuously)"
    return None


def make_problem(scenario_path: str | Path, vary: object, achieve: object, *,
                 overrides: Mapping[str, Value] | None = None, options: TargetOptions | None = None,
                 name: str = "", resolve: Resolver | None = None, base: Scenario | None = None) -> TargetProblem:
    """Check a targeting problem against its scenario; one ``UsageError`` lists every problem of the options.

    ``vary`` and ``achieve`` are texts (``NAME=LOW:HIGH[:START]``, ``OUTPUT=VALUE[:TOL]``), ``Vary``/``Achieve``
    objects, or mappings ``{name: (low, high[, start])}`` and ``{output: value or (value, tol)}``. A bad base
    scenario (or ``--set``) raises the loader's ``ScenarioError`` instead, as ``spacecosim run`` does.
    """
    path = Path(scenario_path)
    overrides = dict(overrides or {})
    if base is None:
        base = load_scenario(path, overrides, resolve=resolve)
    options = options or TargetOptions()
    problems: list[Problem] = []
    varies = [v for item, value in _entries(vary, VARY, problems)
              if (v := _as_vary(item, value, problems)) is not None]
    goals = [a for item, value in _entries(achieve, ACHIEVE, problems)
             if (a := _as_achieve(item, value, problems)) is not None]
    for v in varies:
        why = _variable_problem(base, v.name, outputs=False)
        if why is None and v.name in overrides:
            why = "is also given by --set: vary it or set it, not both"
        if why is not None:
            problems.append(Problem(COMMAND_LINE, f"{VARY} {show(v.text())}", why))
    for a in goals:
        why = _variable_problem(base, a.output, outputs=True)
        if why is not None:
            problems.append(Problem(COMMAND_LINE, f"{ACHIEVE} {show(a.text())}", why))
    for what, names in ((VARY, [v.name for v in varies]), (ACHIEVE, [a.output for a in goals])):
        for repeated in sorted({n for n in names if names.count(n) > 1}):
            problems.append(Problem(COMMAND_LINE, what, f"{repeated} is given more than once"))
    problems += _option_problems(options, len(varies), len(goals), bool(problems))
    if not problems:
        problems += _probe_bounds(path, base, overrides, varies)
    if problems:
        raise UsageError(problems, "targeting options")
    return TargetProblem(path, base, tuple(varies), tuple(goals), overrides, options, name or base.simulation.name)


def _option_problems(options: TargetOptions, n_vary: int, n_goals: int, bad_entries: bool) -> list[Problem]:
    problems = []

    def problem(key: str, message: str) -> None:
        problems.append(Problem(COMMAND_LINE, key, message))

    if n_vary == 0 and not bad_entries:
        problem(VARY, "nothing to vary: give at least one --vary NAME=LOW:HIGH[:START]")
    if n_goals == 0 and not bad_entries:
        problem(ACHIEVE, "no goal: give at least one --achieve OUTPUT=VALUE[:TOL]")
    if n_vary and n_goals and n_goals < n_vary:
        problem(ACHIEVE, f"{n_goals} goal(s) for {n_vary} variables: the solution would not be unique; fix "
                         f"{n_vary - n_goals} of the variables with --set, or add goals")
    if options.method not in METHODS:
        problem("--method", f"must be one of {', '.join(METHODS)}, got {show(options.method)}")
    elif options.method == "bracket" and (n_vary, n_goals) != (1, 1) and n_vary and n_goals:
        problem("--method", f"bracket needs one variable and one goal, not {n_vary} and {n_goals}")
    if isinstance(options.scan_points, bool) or not isinstance(options.scan_points, int) or options.scan_points < 2:
        problem("--scan", f"must be a whole number of points, at least 2 (the bounds), got {show(options.scan_points)}")
    if (isinstance(options.max_iterations, bool) or not isinstance(options.max_iterations, int)
            or options.max_iterations < 1):
        problem("--max-iterations", f"must be a positive whole number, got {show(options.max_iterations)}")
    if not isinstance(options.diff_step, int | float) or not 0 < options.diff_step <= 0.1:
        problem("--diff-step", f"must be a fraction of the bounds in (0, 0.1], got {show(options.diff_step)}")
    return problems


def _probe_bounds(path: Path, base: Scenario, overrides: Mapping[str, Value], varies: Sequence[Vary]) -> list[Problem]:
    """Compose the scenario with every variable at its bounds (and start): a scenario problem there is a problem
    of that ``--vary`` (e.g. a value the loader refuses)."""
    problems = []
    resolve = MappedResolver.of_scenario(base, path)
    for v in varies:
        for value in dict.fromkeys((v.low, v.high, v.start_value)):
            try:
                load_scenario(path, {**overrides, v.name: value}, resolve=resolve)
            except ScenarioError as exc:
                problems.append(Problem(COMMAND_LINE, f"{VARY} {show(v.text())}",
                                        f"at {v.name} = {value:g}: " + "; ".join(p.message for p in exc.problems)))
                break
    return problems
