"""The solvers: bracketing for one variable and one goal, a bounded differential corrector otherwise.

* **Bracketing** (one variable, one goal): a scan of ``scan_points`` evenly spaced points of the bounds (one batch
  of runs), then Brent's method (``scipy.optimize.brentq``: R. P. Brent, *Algorithms for Minimization without
  Derivatives*, Prentice-Hall 1973, ch. 4) in every interval where the residual changes sign, all brackets at
  once. Several sign changes give several roots; the solution is the converged root nearest the start. Without
  a sign change the goal is not reachable within the bounds, unless the closest scan point is inside the bounds:
  then a bounded Brent minimization of |residual| (``scipy.optimize.minimize_scalar``, method ``bounded``)
  between its neighbours finds the closest point (or a root the scan stepped over, where the residual touches
  zero without changing sign).
* **Differential corrector** (n variables, m ≥ n goals): ``scipy.optimize.least_squares`` on the residuals
  (achieved − goal)/tolerance of the variables scaled to [0, 1] by their bounds, with a forward-difference Jacobian
  whose columns scipy computes through ``workers`` (one batch of runs per Jacobian), by one of its bounded
  trust-region methods: ``dogbox`` (default; C. Voglis, I. E. Lagaris, "A Rectangular Trust Region Dogleg Approach
  for Unconstrained and Bound Constrained Nonlinear Optimization", WSEAS 2004) or ``trf`` (M. A. Branch,
  T. F. Coleman, Y. Li, "A Subspace, Interior, and Conjugate Gradient Method for Large-Scale Bound-Constrained
  Minimization Problems", SIAM J. Sci. Comput. 21(1), 1999). With m = n this is a bounded Newton iteration with a
  trust region, the differential corrector of STK Astrogator and GMAT; with m > n it is the least-squares fit,
  reported as such.

Both stop at an evaluated point where every goal is within its tolerance; otherwise they report why they
stopped (docs/targeting.md). A solver runs in a thread of the ``Lockstep`` (lockstep.py); its runs go through
``ProblemEvaluator.evaluate``.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from functools import partial

from .evaluate import Evaluation, ProblemEvaluator
from .lockstep import Interrupted, Lockstep
from .result import Root, TargetResult, TargetStatus, closest, empty_result
from .spec import TargetProblem

BRENT_XTOL = 1e-10  # Brent's bracket tolerance, as a fraction of the bounds: a sign change this narrow is a jump
CLOSEST_XATOL = 1e-6  # the closest-point search's tolerance, as a fraction of the bounds
BOUND_FRACTION = 1e-6  # a variable this close to a bound (fraction of its bounds) sits on it
ON_BOUND_ITERATIONS = 3  # the corrector stops after this many iterations with a variable on a bound, goals unmet
INITIAL_OFFSET = 1e-10  # least_squares' trf starts strictly inside the bounds: a start on a bound moves this much


class _Met(Exception):  # noqa: N818 - a signal, not an error: an evaluated point meets every goal
    def __init__(self, evaluation: Evaluation):
        self.evaluation = evaluation


class _Failed(Exception):  # noqa: N818 - a run the solver needs gave no value
    def __init__(self, evaluation: Evaluation):
        self.evaluation = evaluation


def solve(evaluator: ProblemEvaluator) -> TargetResult:
    """Solve ``evaluator.problem`` with its method (called in a solver thread)."""
    if evaluator.problem.method == "bracket":
        return solve_bracket(evaluator)
    return solve_corrector(evaluator, evaluator.problem.method)


def describe(e: Evaluation | None, problem: TargetProblem) -> str:
    """``tether.e = 0.0357: tether.h = 800.0002 (goal 800 ± 0.0008)``."""
    if e is None:
        return "no point gave a value"
    point = ", ".join(f"{k} = {_value(v)}" for k, v in e.variables.items())
    goals = ", ".join(f"{a.output} = {_value(e.outputs.get(a.output))} (goal {a.goal:.10g} ± {a.tol:.3g})"
                      for a in problem.achieve)
    return f"{point}: {goals}"


def _value(value: float | None) -> str:
    """Five significant digits (a message's precision; the result keeps every digit)."""
    return "no value" if value is None else f"{value:#.5g}"


# ----------------------------------------------------------------------------------------------- one variable


def solve_bracket(evaluator: ProblemEvaluator) -> TargetResult:
    """Scan, then Brent's method in every sign change; without one, the closest point."""
    import numpy as np

    problem = evaluator.problem
    vary, options = problem.vary[0], problem.options
    method = (f"bracket: a scan of {options.scan_points} points, then Brent's method (scipy.optimize.brentq) in "
              "each sign change")
    xs = [float(x) for x in np.linspace(vary.low, vary.high, options.scan_points)]
    xs[0], xs[-1] = vary.low, vary.high
    try:
        scan = evaluator.evaluate([[x] for x in xs], "scan", 0)
    except Interrupted:
        return _interrupted(problem, method, evaluator)
    failed = [e for e in scan if not e.ok]
    if len(failed) == len(scan):
        return empty_result(problem, TargetStatus.FAILED, f"every run of the scan failed; the first: "
                            f"{failed[0].error or failed[0].status}", method, evaluator.evaluations)
    roots = [Root(e.variables[vary.name], TargetStatus.CONVERGED, "the goal is met at a scan point", e)
             for e in scan if e.met]
    brackets = [i for i in range(len(xs) - 1) if _sign_change(scan[i], scan[i + 1])]
    jobs = [partial(_refine, evaluator, scan[i], scan[i + 1], number) for number, i in enumerate(brackets, start=1)]
    for outcome in evaluator.lockstep.map(jobs):
        if outcome.error is not None:
            raise outcome.error
        roots.append(outcome.value)
    roots.sort(key=lambda r: r.value)
    note = f" ({len(failed)} of {len(scan)} scan runs failed: {failed[0].error or failed[0].status})" if failed else ""
    if not roots:
        return _closest_point(evaluator, xs, scan, method, note)
    start = vary.start_value
    for status in (TargetStatus.INTERRUPTED, TargetStatus.CONVERGED, TargetStatus.MAX_ITERATIONS,
                   TargetStatus.DISCONTINUOUS, TargetStatus.FAILED):
        chosen = [r for r in roots if r.status == status]
        if chosen:
            break
    root = min(chosen, key=lambda r: (abs(r.value - start), r.value))
    solution = root.evaluation
    changes = f"{len(brackets)} sign change{'s' if len(brackets) != 1 else ''} in the scan"
    if root.status == TargetStatus.CONVERGED:
        converged = [r for r in roots if r.status == TargetStatus.CONVERGED]
        which = (f"; the root nearest the start ({start:.6g}) of {len(converged)} roots" if len(converged) > 1
                 else "")
        message = f"every goal within its tolerance{which}; {changes}"
    elif root.status == TargetStatus.INTERRUPTED:
        return _interrupted(problem, method, evaluator, roots)
    else:
        message = f"not converged: {root.message}; {changes}"
    result = empty_result(problem, root.status, message + note, method, evaluator.evaluations, solution)
    result.roots = roots
    return result


def _sign_change(a: Evaluation, b: Evaluation) -> bool:
    """The residual changes sign from ``a`` to ``b``, neither of which meets the goal."""
    return (a.ok and b.ok and not a.met and not b.met
            and math.copysign(1.0, a.signed()) != math.copysign(1.0, b.signed()))


def _refine(evaluator: ProblemEvaluator, lo: Evaluation, hi: Evaluation, number: int) -> Root:
    """Brent's method in one bracket of the scan; stops at the first point within the tolerance."""
    from scipy.optimize import brentq

    problem = evaluator.problem
    vary, options = problem.vary[0], problem.options
    name = vary.name
    a, b = lo.variables[name], hi.variables[name]
    bracket, outputs = (a, b), (lo.outputs[problem.achieve[0].output], hi.outputs[problem.achieve[0].output])
    steps = [0]
    seen: list[Evaluation] = []

    def residual(x: float) -> float:
        e = evaluator.evaluate([[x]], "bracket", steps[0] + 1, bracket=number)[0]
        if e is not lo and e is not hi:
            steps[0] += 1
            seen.append(e)
        if not e.ok:
            raise _Failed(e)
        if e.met:
            raise _Met(e)
        return e.signed()

    try:
        x, info = brentq(residual, a, b, xtol=BRENT_XTOL * vary.width, rtol=4 * sys.float_info.epsilon,
                         maxiter=options.max_iterations, full_output=True, disp=False)
    except _Met as met:
        return Root(met.evaluation.variables[name], TargetStatus.CONVERGED, "converged", met.evaluation, bracket,
                    outputs)
    except _Failed as failed:
        e = failed.evaluation
        return Root(e.variables[name], TargetStatus.FAILED, f"a run in the bracket [{a:.6g}, {b:.6g}] failed at "
                    f"{name} = {_value(e.variables[name])}: {e.error or e.status}", e, bracket, outputs)
    except Interrupted:
        return Root(a, TargetStatus.INTERRUPTED, "interrupted", None, bracket, outputs)
    best = closest([lo, hi, *seen])
    if not info.converged:
        return Root(best.variables[name], TargetStatus.MAX_ITERATIONS,
                    f"no point within the tolerance after {options.max_iterations} Brent steps in the bracket "
                    f"[{a:.6g}, {b:.6g}]; closest: {describe(best, problem)}", best, bracket, outputs)
    low_side = [e for e in [lo, *seen] if math.copysign(1, e.signed()) == math.copysign(1, lo.signed())]
    high_side = [e for e in [hi, *seen] if math.copysign(1, e.signed()) != math.copysign(1, lo.signed())]
    left = min(low_side, key=lambda e: abs(e.variables[name] - x))
    right = min(high_side, key=lambda e: abs(e.variables[name] - x))
    output = problem.achieve[0].output
    return Root(best.variables[name], TargetStatus.DISCONTINUOUS,
                f"{output} jumps across the goal between {name} = {left.variables[name]:.12g} and "
                f"{right.variables[name]:.12g} (from {_value(left.outputs[output])} to "
                f"{_value(right.outputs[output])}): a discontinuity of the output, or a tolerance below its "
                "numerical noise", best, bracket, outputs)


def _closest_point(evaluator: ProblemEvaluator, xs: Sequence[float], scan: Sequence[Evaluation], method: str,
                   note: str) -> TargetResult:
    """No sign change: search the closest point near the best scan point (if inside the bounds)."""
    from scipy.optimize import minimize_scalar

    problem = evaluator.problem
    vary, options = problem.vary[0], problem.options
    best = closest(scan)
    i = scan.index(best)
    found = None
    if 0 < i < len(xs) - 1:
        steps = [0]

        def size(x: float) -> float:
            steps[0] += 1
            e = evaluator.evaluate([[x]], "closest", steps[0])[0]
            if e.met:
                raise _Met(e)
            return e.scaled if e.ok else 1e300

        try:
            minimize_scalar(size, bounds=(xs[i - 1], xs[i + 1]), method="bounded",
                            options={"xatol": CLOSEST_XATOL * vary.width, "maxiter": options.max_iterations})
        except _Met as met:
            found = met.evaluation
        except Interrupted:
            return _interrupted(problem, method + ", then a closest-point search", evaluator)
        method += ", then a bounded Brent search for the closest point (scipy.optimize.minimize_scalar)"
    if found is not None:
        return empty_result(problem, TargetStatus.CONVERGED, "every goal within its tolerance, where the residual "
                            "touches zero without changing sign (no sign change in the scan)" + note,
                            method, evaluator.evaluations, found)
    best = closest(evaluator.evaluations)
    result = empty_result(problem, TargetStatus.UNREACHABLE, "", method, evaluator.evaluations, best)
    bound = result.on_bound().get(vary.name)
    where = f" ({vary.name} on its {bound} bound)" if bound else ""
    result.message = (f"not reachable within the bounds [{vary.low:.6g}, {vary.high:.6g}] of {vary.name}: no sign "
                      f"change in the scan; closest point found{where}: {describe(best, problem)}" + note)
    return result


def _interrupted(problem: TargetProblem, method: str, evaluator: ProblemEvaluator,
                 roots: Sequence[Root] = ()) -> TargetResult:
    best = closest(evaluator.evaluations)
    result = empty_result(problem, TargetStatus.INTERRUPTED, "Ctrl-C or SIGTERM; the runs done are kept, and the "
                          "same command resumes", method, evaluator.evaluations, best)
    result.roots = list(roots)
    return result


# ----------------------------------------------------------------------------------------------- n variables


def solve_corrector(evaluator: ProblemEvaluator, method_name: str = "dogbox") -> TargetResult:
    """Bounded least squares (``method_name``: dogbox or trf) on the scaled residuals, a forward-difference
    Jacobian through ``workers``."""
    import numpy as np
    from scipy.optimize import least_squares

    problem = evaluator.problem
    options = problem.options
    n, m = len(problem.vary), len(problem.achieve)
    kind = ("a bounded Newton iteration (differential corrector)" if m == n else
            f"least squares ({m} goals, {n} variable{'s' if n != 1 else ''})")
    name = {"dogbox": "dogbox, a rectangular trust region", "trf": "trf, trust region reflective"}[method_name]
    method = (f"corrector: {kind}, scipy.optimize.least_squares ({name}), forward-difference Jacobian with a step "
              f"of {options.diff_step:g} of the bounds")

    def point(z: Sequence[float]) -> list[float]:
        return [min(max(v.low + float(zi) * v.width, v.low), v.high) for v, zi in zip(problem.vary, z, strict=True)]

    def scaled(e: Evaluation) -> np.ndarray:
        return np.array([math.nan if e.scaled_residuals[a.output] is None else e.scaled_residuals[a.output]
                         for a in problem.achieve])

    inset = INITIAL_OFFSET if method_name == "trf" else 0.0
    z0 = np.array([min(max((v.start_value - v.low) / v.width, inset), 1 - inset) for v in problem.vary])
    state = {"iteration": 0, "jacobians": 0, "near_bound": 0, "on_bound": False}
    try:
        start = evaluator.evaluate([point(z0)], "start", 0)[0]
    except Interrupted:
        return _interrupted(problem, method, evaluator)
    if not start.ok:
        return empty_result(problem, TargetStatus.FAILED, f"the run at the start failed: {start.error or start.status}"
                            f" ({describe(start, problem)})", method, evaluator.evaluations)
    if start.met:
        return empty_result(problem, TargetStatus.CONVERGED, "every goal within its tolerance at the start",
                            method, evaluator.evaluations, start)

    def residuals(z: np.ndarray) -> np.ndarray:
        e = evaluator.evaluate([point(z)], "step", state["iteration"] + 1)[0]
        if e.met:  # an evaluated point within every tolerance: the solution (no Jacobian needed there)
            raise _Met(e)
        return scaled(e)

    def columns(function, points) -> list:
        points = [np.array(p, dtype=float) for p in points]
        iteration = state["iteration"] + 1 if state["jacobians"] else 0
        state["jacobians"] += 1
        done = evaluator.evaluate([point(p) for p in points], "jacobian", iteration)
        failed = [e for e in done if not e.ok]
        if failed:
            raise _Failed(failed[0])
        return [function(p) for p in points]

    def callback(intermediate_result) -> None:  # the name makes scipy pass an OptimizeResult
        state["iteration"] = int(intermediate_result.nit)
        if np.all(np.abs(intermediate_result.fun) <= 1.0):
            raise StopIteration
        z = np.asarray(intermediate_result.x)
        near = bool(np.any((z <= BOUND_FRACTION) | (z >= 1 - BOUND_FRACTION)))
        state["near_bound"] = state["near_bound"] + 1 if near else 0
        if state["near_bound"] >= ON_BOUND_ITERATIONS:
            state["on_bound"] = True
            raise StopIteration

    try:
        fit = least_squares(residuals, z0, jac="2-point", bounds=(0.0, 1.0), method=method_name,
                            diff_step=options.diff_step, max_nfev=options.max_iterations, callback=callback,
                            workers=columns)
    except _Met as met:
        return empty_result(problem, TargetStatus.CONVERGED, "every goal within its tolerance",
                            method, evaluator.evaluations, met.evaluation)
    except _Failed as failed:
        e = failed.evaluation
        return empty_result(problem, TargetStatus.FAILED, f"a run of the Jacobian failed: {e.error or e.status} "
                            f"({describe(e, problem)})", method, evaluator.evaluations, closest(evaluator.evaluations))
    except Interrupted:
        return _interrupted(problem, method, evaluator)
    solution = evaluator.evaluate([point(fit.x)], "step", state["iteration"])[0]
    result = empty_result(problem, TargetStatus.STALLED, "", method, evaluator.evaluations, solution)
    result.solver_message = str(fit.message)
    bound = result.on_bound()
    near = {v.name: ("lower" if z <= 0.5 else "upper") for v, z in zip(problem.vary, fit.x, strict=True)
            if z <= BOUND_FRACTION or z >= 1 - BOUND_FRACTION}
    bound = {**near, **bound}
    on = ", ".join(f"{k} on its {side} bound" for k, side in bound.items())
    met = [a.output for a in problem.achieve if solution.scaled_residuals[a.output] is not None
           and abs(solution.scaled_residuals[a.output]) <= 1.0]
    if solution.met:
        result.status, result.message = TargetStatus.CONVERGED, "every goal within its tolerance"
    elif m > n:
        result.status = TargetStatus.LEAST_SQUARES
        result.message = (f"least squares: {m} goals for {n} variable{'s' if n != 1 else ''}, the minimum of "
                          f"Σ((achieved − goal)/tolerance)² is at {describe(solution, problem)}; {len(met)} of {m} "
                          "goals within their tolerance" + (f"; {on}" if on else ""))
    elif state["on_bound"] or (bound and fit.status != 0):
        result.status = TargetStatus.UNREACHABLE
        result.message = (f"not reachable within the bounds: the corrector stopped with {on}; closest point found: "
                          f"{describe(solution, problem)}")
    elif fit.status == 0:
        result.status = TargetStatus.MAX_ITERATIONS
        result.message = (f"not converged after {options.max_iterations} iterations; closest point: "
                          f"{describe(solution, problem)}")
    else:
        result.message = (f"not converged: the corrector stalled ({fit.message}) at {describe(solution, problem)}: a "
                          "local minimum of the residuals, or outputs that do not change smoothly with the variables"
                          + (f"; {on}" if on else ""))
    return result


def run_all(lockstep: Lockstep, evaluators: Sequence[ProblemEvaluator]) -> list[TargetResult]:
    """Solve every problem, their runs batched together; re-raises a solver's unexpected error."""
    outcomes = lockstep.run([partial(solve, e) for e in evaluators])
    for outcome in outcomes:
        if outcome.error is not None:
            raise outcome.error
    return [o.value for o in outcomes]
