"""What a targeting found: ``TargetResult`` (the CLI prints it and writes it as JSON) and the evaluations table.

A status is ``converged`` only when every goal is within its tolerance at an evaluated point (the solution);
every other status says why not, and the solution is then the closest point found (the evaluated point with the
smallest largest |residual|/tolerance, or the least-squares minimum). See docs/targeting.md.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any

from ..sweep.results import cell
from .evaluate import Evaluation
from .spec import Achieve, TargetProblem, Vary


class TargetStatus(StrEnum):
    """How a targeting ended."""

    CONVERGED = "converged"  # every goal within its tolerance
    LEAST_SQUARES = "least-squares"  # more goals than variables: the least-squares minimum, not every goal met
    UNREACHABLE = "unreachable"  # not reachable within the bounds: the closest point is given
    DISCONTINUOUS = "discontinuous"  # the output jumps across the goal: a sign change without a root
    STALLED = "stalled"  # the corrector stopped (no progress) away from the goals and from the bounds
    MAX_ITERATIONS = "max-iterations"  # the iteration limit came first
    FAILED = "failed"  # a run the solver needed failed (the start, the scan, a Jacobian column)
    INTERRUPTED = "interrupted"  # Ctrl-C or SIGTERM: rerun the same command to resume

    @property
    def success(self) -> bool:
        """What was asked was done: the goals met, or (more goals than variables) their least-squares fit."""
        return self in (TargetStatus.CONVERGED, TargetStatus.LEAST_SQUARES)


@dataclass(frozen=True)
class Root:
    """One root of a one-variable problem: found in a bracket of the scan (or at a scan point)."""

    value: float  # the variable at the end of the search (the root when converged)
    status: TargetStatus
    message: str
    evaluation: Evaluation | None  # the evaluated point it is
    bracket: tuple[float, float] | None = None  # the scan interval with the sign change
    bracket_outputs: tuple[float, float] | None = None  # the goal's output at the bracket's ends

    @property
    def slope(self) -> float | None:
        """d(output)/d(variable) across the bracket (a secant; None without one)."""
        if self.bracket is None or self.bracket_outputs is None:
            return None
        return (self.bracket_outputs[1] - self.bracket_outputs[0]) / (self.bracket[1] - self.bracket[0])

    def to_dict(self) -> dict[str, Any]:
        return {"value": self.value, "status": str(self.status), "message": self.message,
                "bracket": list(self.bracket) if self.bracket else None,
                "bracket_outputs": list(self.bracket_outputs) if self.bracket_outputs else None,
                "evaluation": self.evaluation.number if self.evaluation else None}


@dataclass
class TargetResult:
    """The outcome of one targeting problem."""

    scenario: str  # the scenario's name
    file: str
    status: TargetStatus
    message: str
    method: str  # e.g. "bracket: scan of 9 points + Brent's method (scipy brentq)"
    vary: tuple[Vary, ...]
    achieve: tuple[Achieve, ...]
    solution: Evaluation | None  # the converged point, or the closest point found
    evaluations: list[Evaluation] = field(default_factory=list)
    roots: list[Root] = field(default_factory=list)
    runs_run: int = 0  # runs of this targeting (all problems of target_many) done now
    runs_cached: int = 0  # ... found in the output folder's records
    wall_time_s: float = 0.0
    runner: str = ""
    output_dir: str = ""
    evaluations_csv: str = ""
    solver_message: str = ""  # scipy's own words, when it stopped

    @property
    def converged(self) -> bool:
        return self.status == TargetStatus.CONVERGED

    @property
    def values(self) -> dict[str, float]:
        """The solution's variables (empty without a solution)."""
        return dict(self.solution.variables) if self.solution else {}

    @property
    def achieved(self) -> dict[str, float | None]:
        """The goals' outputs at the solution."""
        return dict(self.solution.outputs) if self.solution else {}

    @property
    def runs(self) -> int:
        """Evaluations of this problem (each a run now, a record found, or a run shared with another problem)."""
        return len(self.evaluations)

    @property
    def iterations(self) -> list[Evaluation]:
        """The solver's iterates: every evaluation but the Jacobian's columns."""
        return [e for e in self.evaluations if e.phase != "jacobian"]

    def on_bound(self) -> dict[str, str]:
        """The solution's variables that sit on a bound: name → "lower"/"upper"."""
        found = {}
        for v in self.vary:
            x = self.values.get(v.name)
            if x is not None and x <= v.low + 1e-9 * v.width:
                found[v.name] = "lower"
            elif x is not None and x >= v.high - 1e-9 * v.width:
                found[v.name] = "upper"
        return found

    def to_dict(self) -> dict[str, Any]:
        bound = self.on_bound()
        solution = self.solution
        return {
            "scenario": self.scenario, "file": self.file, "status": str(self.status), "converged": self.converged,
            "message": self.message, "method": self.method, "solver_message": self.solver_message,
            "solution": self.values,
            "variables": [{"name": v.name, "low": v.low, "high": v.high, "start": v.start_value,
                           "value": self.values.get(v.name), "on_bound": bound.get(v.name)} for v in self.vary],
            "goals": [{"output": a.output, "goal": a.goal, "tolerance": a.tol,
                       "achieved": solution.outputs.get(a.output) if solution else None,
                       "residual": solution.residuals.get(a.output) if solution else None,
                       "met": bool(solution and solution.scaled_residuals.get(a.output) is not None
                                   and abs(solution.scaled_residuals[a.output]) <= 1.0)} for a in self.achieve],
            "achieved": self.achieved,
            "solution_evaluation": solution.number if solution else None,
            "solution_log": solution.log if solution else "",
            "roots": [r.to_dict() for r in self.roots],
            "iterations": [e.to_dict() for e in self.iterations],
            "runs": self.runs, "runs_run": self.runs_run, "runs_cached": self.runs_cached,
            "wall_time_s": self.wall_time_s, "runner": self.runner, "output_dir": self.output_dir,
            "evaluations_csv": self.evaluations_csv,
        }


def empty_result(problem: TargetProblem, status: TargetStatus, message: str, method: str,
                 evaluations: Sequence[Evaluation] = (), solution: Evaluation | None = None) -> TargetResult:
    return TargetResult(problem.base.simulation.name, str(problem.scenario_path), status, message, method,
                        problem.vary, problem.achieve, solution, list(evaluations))


def closest(evaluations: Sequence[Evaluation]) -> Evaluation | None:
    """The evaluated point nearest the goals (smallest max |residual|/tolerance); None when none gave values."""
    usable = [e for e in evaluations if e.ok]
    return min(usable, key=lambda e: (e.scaled, e.number)) if usable else None


def evaluation_columns(problem: TargetProblem) -> list[str]:
    return ["evaluation", "iteration", "phase", "bracket", *(v.name for v in problem.vary),
            *(a.output for a in problem.achieve), *(f"residual:{a.output}" for a in problem.achieve),
            "max_scaled_residual", "status", "source", "error", "hash", "log"]


def write_evaluations(path: Path, problem: TargetProblem, evaluations: Sequence[Evaluation]) -> Path:
    """Every evaluation of a problem as CSV (floats as repr, so they read back exactly), written atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    staged = path.with_name(path.name + ".tmp")
    with open(staged, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=evaluation_columns(problem))
        writer.writeheader()
        for e in evaluations:
            row = {"evaluation": e.number, "iteration": e.iteration, "phase": e.phase, "bracket": cell(e.bracket),
                   **{k: cell(v) for k, v in e.variables.items()}, **{k: cell(v) for k, v in e.outputs.items()},
                   **{f"residual:{k}": cell(v) for k, v in e.residuals.items()},
                   "max_scaled_residual": cell(e.scaled if math.isfinite(e.scaled) else None),
                   "status": e.status, "source": e.source, "error": e.error, "hash": e.hash, "log": e.log}
            writer.writerow(row)
    os.replace(staged, path)
    return path
