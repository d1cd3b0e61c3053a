"""DOP853 (Dormand–Prince 8(5,3) with dense output of order 7), in fixed-order scalar arithmetic.

The tether model's own integrator, replacing ``scipy.integrate.DOP853`` (docs/tether.md, "Numerics"):

- **The same bits on every machine.** scipy forms each stage, the solution, the error estimate and the dense
  output with ``np.dot`` on the stage matrix, i.e. BLAS, whose kernel (chosen per CPU at load time) sums in its
  own order and fuses multiply–adds as it likes; the last bits, and through the step-size control the steps
  themselves, then depend on the machine. Here every linear combination is a sum of exact-rounded IEEE-754
  products written in one order (increasing stage index, non-zero coefficients only), on Python floats:
  the same result on any IEEE-754 machine, any BLAS, any thread count, any numpy.
- **The same algorithm as scipy's DOP853** (and Hairer's ``dop853.f`` it follows): the coefficients of
  :mod:`.dop853_coefficients`; the error norm of Hairer, Nørsett & Wanner (1993), Sec. II.10, Eq. (10.17)
  with the 5th- and 3rd-order estimates, err = |h|·‖e5‖² / √(n·(‖e5‖² + 0.01‖e3‖²)) (RMS norms scaled by
  atol + rtol·max(|y|, |y_new|)); scipy's step-size controller h ← h·min(10, 0.9·err^(−1/8)), at most 0.2×
  smaller after a rejection and never larger right after one; its initial step (HNW Sec. II.4, "Starting
  step size"); its dense output (HNW Sec. II.6, three extra stages). Results agree with scipy's to the
  integration tolerance, not to the bit.
- **Cheaper per step**: the state vectors are short (6 or 10), where a Python loop over floats beats numpy's
  per-call overhead; ``bench/bench_integrator.py`` measures it against scipy's.

The solver pickles without its right-hand side (a closure): after unpickling, set :attr:`Dop853.fun` again.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from . import dop853_coefficients as coef

RightHandSide = Callable[[float, list[float]], Sequence[float]]
"""``fun(t [s], y) -> dy/dt``; y is a list of floats, the result any sequence of floats of the same length."""

SAFETY = 0.9
"""Safety factor of the step-size controller (scipy's ``SAFETY``; dop853.f's ``safe``)."""
MIN_FACTOR = 0.2
"""Smallest factor by which one rejection shrinks the step (scipy's ``MIN_FACTOR``)."""
MAX_FACTOR = 10.0
"""Largest factor by which one step may grow (scipy's ``MAX_FACTOR``)."""
ERROR_EXPONENT = -1.0 / 8.0
"""−1/(q + 1) for the error estimator's order q = 7."""

_N = coef.N_STAGES


def _compile(terms: tuple[tuple[int, float], ...], with_state: bool) -> Callable:
    """A function for one fixed linear combination of the stages, written out term by term.

    With ``with_state``: ``f(y, h, K) = [y_i + (c_j0·K_j0[i] + c_j1·K_j1[i] + …)·h]``; without:
    ``f(K) = [c_j0·K_j0[i] + c_j1·K_j1[i] + …]``. The terms stand in increasing j and Python evaluates a sum left
    to right, so each component is one fixed sequence of rounded products and sums. The coefficients are
    written as ``repr`` literals, which read back as the same doubles. Generated (like the methods of a
    dataclass) because a straight-line expression per combination is several times faster than a loop over
    the terms, for the same operations in the same order.
    """
    names = [f"k{j}" for j, _ in terms]
    expr = " + ".join(f"{c!r} * k{j}" for j, c in terms)
    columns = ", ".join(f"K[{j}]" for j, _ in terms)
    if with_state:
        source = (f"def combination(y, h, K):\n"
                  f"    return [yi + ({expr}) * h for yi, {', '.join(names)} in zip(y, {columns})]\n")
    else:
        source = (f"def combination(K):\n"
                  f"    return [{expr} for {', '.join(names)}, in zip({columns})]\n")
    namespace: dict[str, Callable] = {}
    exec(compile(source, f"<dop853 combination {terms[0][0]}..{terms[-1][0]}>", "exec"), namespace)
    return namespace["combination"]


_STAGE_POINT = tuple(_compile(row, True) if row else None for row in coef.A)
"""y + h·Σ_j a_sj·K_j: the point where stage s is evaluated (s = 1…11, and 13…15 for the dense output)."""
_SOLUTION = _compile(coef.B, True)
"""y + h·Σ_j b_j·K_j: the 8th-order solution."""
_ERROR5 = _compile(coef.E5, False)
_ERROR3 = _compile(coef.E3, False)
_DENSE_ROWS = tuple(_compile(row, False) for row in coef.D)


def _rms(values: Sequence[float]) -> float:
    acc = 0.0
    for v in values:
        acc += v * v
    return math.sqrt(acc / len(values))


class Dop853DenseOutput:
    """The step's interpolant of order 7: ``y(t)`` for t in [t_old, t] (HNW Sec. II.6; dop853.f's ``contd8``).

    Attributes
    ----------
    t_old, t : float
        Ends of the step [s].
    """

    __slots__ = ("t_old", "t", "_h", "_y_old", "_rows")

    def __init__(self, t_old: float, t: float, y_old: list[float], rows: list[list[float]]) -> None:
        self.t_old = t_old
        self.t = t
        self._h = t - t_old
        self._y_old = y_old
        self._rows = rows[::-1]

    def values(self, t: float) -> list[float]:
        """y(t) as a list of floats: Horner's scheme in x = (t − t_old)/h, alternately ×x and ×(1 − x)."""
        x = (t - self.t_old) / self._h
        one_minus_x = 1.0 - x
        rows = self._rows
        out = []
        for i, y0 in enumerate(self._y_old):
            acc = 0.0
            for r, row in enumerate(rows):
                acc = (acc + row[i]) * (x if r % 2 == 0 else one_minus_x)
            out.append(acc + y0)
        return out

    def __call__(self, t: float) -> NDArray[np.float64]:
        """y(t) [the state's units] as an array, shape (n,)."""
        return np.array(self.values(float(t)))

    def __getstate__(self) -> tuple:
        return self.t_old, self.t, self._h, self._y_old, self._rows

    def __setstate__(self, state: tuple) -> None:
        self.t_old, self.t, self._h, self._y_old, self._rows = state


class Dop853:
    """Explicit Runge–Kutta 8(5,3) solver of y' = fun(t, y), stepped one accepted step at a time.

    The interface is the part of ``scipy.integrate.DOP853`` that the tether model uses: :meth:`step`,
    :meth:`dense_output`, :attr:`t`, :attr:`t_old`, :attr:`y`, :attr:`status`, :attr:`nfev`.

    Parameters
    ----------
    fun : callable
        Right-hand side ``fun(t, y)``, see :data:`RightHandSide`; it must have no side effects.
    t0 : float
        Initial time [s].
    y0 : sequence of float
        Initial state.
    t_bound : float
        Time the integration does not step past [s] (``math.inf`` for none); must be ≥ ``t0``.
    rtol : float
        Relative tolerance (> 0).
    atol : float or sequence of float
        Absolute tolerance, one for all or per component (≥ 0).
    max_step : float
        Largest step [s] (default unbounded).
    """

    def __init__(self, fun: RightHandSide, t0: float, y0: Sequence[float], t_bound: float, *, rtol: float,
                 atol: float | Sequence[float], max_step: float = math.inf) -> None:
        y = [float(v) for v in y0]
        n = len(y)
        atol_list = [float(atol)] * n if np.ndim(atol) == 0 else [float(v) for v in atol]
        if n == 0 or len(atol_list) != n:
            raise ValueError(f"y0 must be a non-empty vector and atol scalar or of its length, got {n} and "
                             f"{len(atol_list)}")
        if not (rtol > 0.0 and all(a >= 0.0 for a in atol_list) and max_step > 0.0 and t_bound >= t0):
            raise ValueError("need rtol > 0, atol >= 0, max_step > 0 and t_bound >= t0")
        self.fun = fun
        self.t = float(t0)
        self.t_old: float | None = None
        self.t_bound = float(t_bound)
        self.rtol = float(rtol)
        self.atol = atol_list
        self.max_step = float(max_step)
        self.status = "running"
        self.nfev = 0
        self._y = y
        self._y_old: list[float] | None = None
        self._stages: list[list[float]] = [[]] * coef.N_STAGES_EXTENDED
        self._f = self._eval(self.t, y)
        self._h_abs = self._initial_step()
        self._h_previous = 0.0

    # -- state -----------------------------------------------------------------------------------------------
    @property
    def y(self) -> NDArray[np.float64]:
        """The state at :attr:`t` as an array, shape (n,)."""
        return np.array(self._y)

    def __getstate__(self) -> dict[str, object]:
        """Everything but the right-hand side, which is a closure of its owner: set :attr:`fun` after loading."""
        state = self.__dict__.copy()
        state["fun"] = None
        return state

    # -- the method ------------------------------------------------------------------------------------------
    def _eval(self, t: float, y: list[float]) -> list[float]:
        self.nfev += 1
        f = self.fun(t, y)
        if type(f) is list:  # already Python numbers (an int mixes with floats exactly as its float would)
            return f
        return f.tolist() if isinstance(f, np.ndarray) else [float(v) for v in f]

    def _initial_step(self) -> float:
        """HNW Sec. II.4, "Starting step size", with scipy's ``select_initial_step`` constants."""
        interval = self.t_bound - self.t
        if interval == 0.0:
            return 0.0
        y, f, rtol = self._y, self._f, self.rtol
        scale = [a + abs(v) * rtol for a, v in zip(self.atol, y, strict=True)]
        d0 = _rms([v / s for v, s in zip(y, scale, strict=True)])
        d1 = _rms([v / s for v, s in zip(f, scale, strict=True)])
        h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
        h0 = min(h0, interval)
        f1 = self._eval(self.t + h0, [v + h0 * d for v, d in zip(y, f, strict=True)])
        d2 = _rms([(b - a) / s for a, b, s in zip(f, f1, scale, strict=True)]) / h0
        h1 = max(1e-6, h0 * 1e-3) if d1 <= 1e-15 and d2 <= 1e-15 else (0.01 / max(d1, d2)) ** (1.0 / 8.0)
        return min(100.0 * h0, h1, interval, self.max_step)

    def _try(self, h: float) -> tuple[list[float], list[float], float]:
        """One trial step of size h: (y_new, f_new, error norm); leaves the stages in ``self._stages``."""
        t, y, stages = self.t, self._y, self._stages
        stages[0] = self._f
        for s in range(1, _N):
            stages[s] = self._eval(t + coef.C[s] * h, _STAGE_POINT[s](y, h, stages))
        y_new = _SOLUTION(y, h, stages)
        f_new = self._eval(t + h, y_new)
        stages[_N] = f_new
        rtol = self.rtol
        scale = [a + max(abs(u), abs(v)) * rtol for a, u, v in zip(self.atol, y, y_new, strict=True)]
        e5 = _ERROR5(stages)
        e3 = _ERROR3(stages)
        e5_sq = e3_sq = 0.0
        for a, b, s in zip(e5, e3, scale, strict=True):
            a /= s
            b /= s
            e5_sq += a * a
            e3_sq += b * b
        if e5_sq == 0.0 and e3_sq == 0.0:
            return y_new, f_new, 0.0
        return y_new, f_new, abs(h) * e5_sq / math.sqrt((e5_sq + 0.01 * e3_sq) * len(y))

    def step(self) -> str | None:
        """Take one accepted step (rejected trials included); returns a message when the solver fails.

        After it, :attr:`status` is ``"running"``, ``"finished"`` (``t_bound`` reached) or ``"failed"``.
        """
        if self.status != "running":
            raise RuntimeError("attempt to step on a failed or finished solver")
        t = self.t
        if t == self.t_bound:
            self.t_old = t
            self.status = "finished"
            return None
        min_step = 10.0 * abs(math.nextafter(t, math.inf) - t)
        h_abs = min(max(self._h_abs, min_step), self.max_step)
        rejected = False
        while True:
            if h_abs < min_step:
                self.status = "failed"
                return "Required step size is less than spacing between numbers."
            t_new = min(t + h_abs, self.t_bound)
            h = t_new - t
            h_abs = abs(h)
            y_new, f_new, error = self._try(h)
            if error < 1.0:
                factor = MAX_FACTOR if error == 0.0 else min(MAX_FACTOR, SAFETY * error ** ERROR_EXPONENT)
                if rejected:
                    factor = min(1.0, factor)
                self._h_abs = h_abs * factor
                break
            h_abs *= max(MIN_FACTOR, SAFETY * error ** ERROR_EXPONENT)
            rejected = True
        self._h_previous = h
        self._y_old, self._y, self._f = self._y, y_new, f_new
        self.t_old, self.t = t, t_new
        if t_new >= self.t_bound:
            self.status = "finished"
        return None

    def dense_output(self) -> Dop853DenseOutput:
        """The interpolant over the last accepted step (three more right-hand-side evaluations)."""
        if self._y_old is None:
            raise RuntimeError("dense output before the first step")
        h, t_old, y_old, y, stages = self._h_previous, self.t_old, self._y_old, self._y, self._stages
        for s in range(_N + 1, coef.N_STAGES_EXTENDED):
            stages[s] = self._eval(t_old + coef.C[s] * h, _STAGE_POINT[s](y_old, h, stages))
        f_old, f_new = stages[0], self._f
        delta = [b - a for a, b in zip(y_old, y, strict=True)]
        rows = [delta,
                [h * fo - d for fo, d in zip(f_old, delta, strict=True)],
                [2.0 * d - h * (fn + fo) for d, fn, fo in zip(delta, f_new, f_old, strict=True)]]
        rows += [[h * v for v in row(stages)] for row in _DENSE_ROWS]
        return Dop853DenseOutput(t_old, self.t, y_old, rows)
