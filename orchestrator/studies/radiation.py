"""The SPE study: total mission dose against the onset day of an August-1972-size SPE, EVE 2010 vs EME 2006.

For each mission (a trajectory → radiation scenario) the study runs, through the sweep engine, one case per
onset day (``radiation.spe_onset_day`` = 0, 1, …, N − 1, N the mission's whole days; coarser with
``every_days``) and one GCR-only case (``spe_onset_day = −1``). Every number comes from the FMUs' outputs: the
cases' final outputs (the results table) and, for the factor and activity index in force at a given day, the
recorded GCR-only run (the trajectory, hence the scale factor, does not depend on the SPE). A limit is its
margin plus the dose it refers to (the FMU's ``margin = limit − dose``), so no parameter is read twice.

Folders: ``<output>/<parameter set>/<mission>/onsets/`` (one record per onset, logs with ``record``) and
``…/gcr-only/`` (always recorded). Resume is the sweep engine's (by case hash): a second call runs nothing.
See docs/radiation-study.md.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..build import REPO_ROOT
from ..compose import COMMAND_LINE
from ..errors import Problem, SweepError
from ..model import Value
from ..resolver import BuildingResolver, Resolver
from ..scenario import load_scenario
from ..sweep.cases import Case
from ..sweep.engine import SweepPlan, SweepReport
from ..sweep.plan import make_plan
from ..sweep.results import CaseResult

DAY_S = 86_400.0
RADIATION = "radiation"  # the radiation FMU's instance name in the mission scenarios
TRAJECTORY = "trajectory"
ONSET = f"{RADIATION}.spe_onset_day"
GCR_CASE = "gcr-only"


@dataclass(frozen=True)
class Mission:
    key: str
    label: str
    scenario: Path


MISSIONS = {
    "eve2010": Mission("eve2010", "EVE 2010", REPO_ROOT / "scenarios" / "eve2010.toml"),
    "eme2006": Mission("eme2006", "EME 2006", REPO_ROOT / "scenarios" / "eme2006.toml"),
}
PARAMETER_SETS = {
    "public": None,
    "note-calibrated": REPO_ROOT / "scenarios" / "include" / "radiation_note_calibrated.toml",
}


@dataclass(frozen=True)
class Limit:
    """A limit of the radiation FMU: its margin and flag outputs and the dose output the margin refers to."""

    key: str
    label: str
    dose: str
    margin: str
    flag: str


LIMITS = (
    Limit("mission", "mission", "cumulative_dose_rem", "mission_limit_margin_rem", "mission_limit_exceeded"),
    Limit("bfo_30day", "30-day BFO", "dose_30day_max_rem", "bfo_30day_margin_rem", "bfo_30day_limit_exceeded"),
    Limit("bfo_annual", "annual BFO", "dose_365day_max_rem", "bfo_annual_margin_rem", "bfo_annual_limit_exceeded"),
    Limit("career", "career", "cumulative_dose_rem", "career_margin_rem", "career_limit_exceeded"),
)
DOSES = ("cumulative_dose_rem", "gcr_dose_rem", "spe_dose_rem", "dose_30day_max_rem", "dose_365day_max_rem")
OUTPUTS = (
    *(f"{RADIATION}.{name}" for name in DOSES),
    *(f"{RADIATION}.{name}" for limit in LIMITS for name in (limit.margin, limit.flag)),
    f"{RADIATION}.spe_scale_factor",
    f"{RADIATION}.solar_activity_index",
    f"{TRAJECTORY}.min_solar_distance_au",
    f"{TRAJECTORY}.min_solar_distance_day",
)
CSV_COLUMNS = ("mission", "onset_day", *DOSES, *(n for lim in LIMITS for n in (lim.margin, lim.flag)), "status")

SweepRunner = Callable[[SweepPlan], SweepReport]


def parameter_overrides(name: str) -> dict[str, Value]:
    """The ``radiation.<parameter>`` overrides of a named parameter set (none for ``public``)."""
    if name not in PARAMETER_SETS:
        raise SweepError(f"unknown parameter set {name!r}; choose one of {', '.join(PARAMETER_SETS)}")
    path = PARAMETER_SETS[name]
    if path is None:
        return {}
    try:
        with open(path, "rb") as handle:
            table = tomllib.load(handle)["fmus"][RADIATION]["parameters"]
    except (OSError, KeyError, tomllib.TOMLDecodeError) as exc:
        raise SweepError(f"{path}: cannot read [fmus.{RADIATION}.parameters] ({exc})") from None
    return {f"{RADIATION}.{key}": value for key, value in table.items()}


def onset_days(stop_s: float, every_days: int = 1) -> list[int]:
    """Whole onset days 0, every, 2·every, … below the mission's end (``stop_s``)."""
    if every_days < 1:
        raise SweepError(f"--every-days must be a positive whole number of days, got {every_days}")
    return list(range(0, int(math.floor(stop_s / DAY_S + 1e-9)), every_days))


def onset_case_id(day: int) -> str:
    return f"onset-{day:04d}"


def parse_missions(text: str) -> list[Mission]:
    keys = [k.strip() for k in text.split(",") if k.strip()]
    unknown = [k for k in keys if k not in MISSIONS]
    if unknown or not keys:
        raise SweepError(f"unknown mission(s) {', '.join(unknown) or '(none)'}; choose from {', '.join(MISSIONS)}")
    return [MISSIONS[k] for k in dict.fromkeys(keys)]


@dataclass(frozen=True)
class MissionPlans:
    mission: Mission
    days: list[int]
    gcr: SweepPlan
    onsets: SweepPlan


def plan_mission(mission: Mission, output_dir: Path, parameter_set: str, every_days: int = 1,
                 record: bool = False, resolve: Resolver | None = None) -> MissionPlans:
    """The two validated sweeps of a mission: the GCR-only case (recorded) and one case per onset day; the
    FMUs resolved by ``resolve`` (the command's, shared by every mission; a new one by default)."""
    overrides = parameter_overrides(parameter_set)
    resolve = resolve if resolve is not None else BuildingResolver()
    base = load_scenario(mission.scenario, overrides, resolve=resolve)
    if RADIATION not in base.fmus or TRAJECTORY not in base.fmus:
        raise SweepError(f"{mission.scenario}: expected FMU instances '{TRAJECTORY}' and '{RADIATION}'")
    if base.simulation.stop_ns is None:
        raise SweepError(f"{mission.scenario}: the study needs simulation.stop (the mission's end)")
    days = onset_days(base.simulation.stop_ns / 1e9, every_days)
    folder = output_dir / parameter_set / mission.key
    where = "radiation-study"
    gcr = make_plan(mission.scenario, overrides=overrides, output_dir=folder / GCR_CASE,
                    cases=[Case(GCR_CASE, {ONSET: -1.0}, COMMAND_LINE, where)], outputs=OUTPUTS, record=True,
                    resolve=resolve)
    onsets = make_plan(mission.scenario, overrides=overrides, output_dir=folder / "onsets",
                       cases=[Case(onset_case_id(d), {ONSET: float(d)}, COMMAND_LINE, where) for d in days],
                       outputs=OUTPUTS, record=record, resolve=resolve)
    return MissionPlans(mission, days, gcr, onsets)


# ----------------------------------------------------------------------------------------------- analysis


@dataclass
class MissionStudy:
    """A mission's results: the GCR-only case, one result per onset day, and the study's figures."""

    mission: Mission
    gcr: CaseResult
    onsets: list[tuple[int, CaseResult]]
    factor_by_day: Callable[[float], tuple[float, float]]  # day -> (spe_scale_factor, solar_activity_index)
    summary: dict[str, Any] = field(default_factory=dict)


def _out(result: CaseResult, name: str, fmu: str = RADIATION) -> float:
    value = result.outputs.get(f"{fmu}.{name}")
    if not isinstance(value, int | float):
        raise SweepError(f"case {result.case}: output {fmu}.{name} missing from its record")
    return float(value)


def limit_values(gcr: CaseResult) -> dict[str, float]:
    """Each limit [rem] as margin + the dose it refers to (from the GCR-only run)."""
    return {lim.key: _out(gcr, lim.margin) + _out(gcr, lim.dose) for lim in LIMITS}


def exceedances(result: CaseResult, limits: Mapping[str, float]) -> dict[str, dict[str, Any]]:
    """Per limit: the limit, the dose compared with it, the margin, the flag and the excess (−margin, ≥ 0)."""
    out = {}
    for lim in LIMITS:
        margin = _out(result, lim.margin)
        out[lim.key] = {"limit_rem": limits[lim.key], "dose_rem": _out(result, lim.dose), "margin_rem": margin,
                        "exceeded": bool(result.outputs.get(f"{RADIATION}.{lim.flag}")),
                        "excess_rem": max(0.0, -margin)}
    return out


def log_lookup(log_path: str) -> Callable[[float], tuple[float, float]]:
    """From the recorded GCR-only run: day -> (SPE scale factor, activity index) held over the step from that
    day (the first record after it: an output at t_k refers to the step that ends at t_k)."""
    from ..replay.reader import open_log, series  # the MCAP reader, only where a log is read

    with open_log(log_path) as log:
        wanted = {f"{RADIATION}.spe_scale_factor", f"{RADIATION}.solar_activity_index"}
        signals = [s for s in log.signals() if s.key in wanted]
        if len(signals) != 2:
            raise SweepError(f"{log_path}: the GCR-only log lacks {', '.join(sorted(wanted))}")
        data = series(log, signals)
    times, factors = data[f"{RADIATION}.spe_scale_factor"]
    _, activity = data[f"{RADIATION}.solar_activity_index"]

    def at(day: float) -> tuple[float, float]:
        t = day * DAY_S
        k = next((i for i, ti in enumerate(times) if ti > t + 1e-6), len(times) - 1)
        return factors[k], activity[k]

    return at


def summarize(study: MissionStudy) -> dict[str, Any]:
    """The mission's figures (JSON-ready)."""
    gcr = study.gcr
    limits = limit_values(gcr)
    done = [(day, r) for day, r in study.onsets if r.ok]
    r_min = _out(gcr, "min_solar_distance_au", TRAJECTORY)
    summary: dict[str, Any] = {
        "label": study.mission.label, "scenario": str(study.mission.scenario.relative_to(REPO_ROOT)),
        "onsets_run": len(done), "onsets_failed": [r.case for _, r in study.onsets if not r.ok],
        "limits_rem": limits,
        "r_min_au": r_min, "r_min_day": _out(gcr, "min_solar_distance_day", TRAJECTORY),
        "scale_factor_r_min": 1.0 / r_min**2,
        "gcr_only": {"total_rem": _out(gcr, "cumulative_dose_rem"), "gcr_rem": _out(gcr, "gcr_dose_rem"),
                     "spe_rem": _out(gcr, "spe_dose_rem"), "limits": exceedances(gcr, limits)},
    }
    if done:
        day, worst = max(done, key=lambda item: _out(item[1], "cumulative_dose_rem"))
        factor, activity = study.factor_by_day(day)
        summary["worst"] = {
            "onset_day": day, "total_rem": _out(worst, "cumulative_dose_rem"), "gcr_rem": _out(worst, "gcr_dose_rem"),
            "spe_rem": _out(worst, "spe_dose_rem"), "scale_factor_at_onset": factor,
            "activity_index_at_onset": activity, "limits": exceedances(worst, limits)}
    study.summary = summary
    return summary


def compare(summaries: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """The note's two qualitative statements, when both missions are in the study."""
    eve, eme = summaries.get("eve2010"), summaries.get("eme2006")
    if not (eve and eme and "worst" in eve and "worst" in eme):
        return {}
    return {"eme_worse_for_an_spe": eme["worst"]["spe_rem"] > eve["worst"]["spe_rem"],
            "eve_better_overall": eve["worst"]["total_rem"] < eme["worst"]["total_rem"],
            "worst_spe_rem": {"eve2010": eve["worst"]["spe_rem"], "eme2006": eme["worst"]["spe_rem"]},
            "worst_total_rem": {"eve2010": eve["worst"]["total_rem"], "eme2006": eme["worst"]["total_rem"]}}


def csv_rows(studies: Sequence[MissionStudy]) -> list[dict[str, Any]]:
    rows = []
    for study in studies:
        for day, result in study.onsets:
            row: dict[str, Any] = {"mission": study.mission.key, "onset_day": day, "status": result.status}
            for name in CSV_COLUMNS[2:-1]:
                row[name] = result.outputs.get(f"{RADIATION}.{name}")
            rows.append(row)
    return rows


def problems_of(reports: Sequence[SweepReport]) -> list[Problem]:
    return [Problem(str(report.results_path), r.case, f"{r.status}: {r.error}")
            for report in reports for r in report.results if not r.ok]


def run_mission(plans: MissionPlans, run: SweepRunner) -> tuple[MissionStudy, list[SweepReport]]:
    """Run a mission's two sweeps with ``run`` (plan → report) and gather the results."""
    gcr_report = run(plans.gcr)
    gcr = gcr_report.results[0]
    if not gcr.ok or not gcr.log_path:
        raise SweepError(f"{plans.mission.label}: the GCR-only case did not complete ({gcr.status}: {gcr.error}); "
                         f"see {gcr_report.results_path}")
    onset_report = run(plans.onsets)
    by_id = {r.case: r for r in onset_report.results}
    onsets = [(day, by_id[onset_case_id(day)]) for day in plans.days]
    study = MissionStudy(plans.mission, gcr, onsets, log_lookup(gcr.log_path))
    return study, [gcr_report, onset_report]


# ----------------------------------------------------------------------------------------------- output


def _limit_cell(entry: Mapping[str, Any]) -> str:
    if entry["exceeded"]:
        return f"+{entry['excess_rem']:.2f}"
    return f"no ({entry['margin_rem']:.2f} left)"


def format_table(summaries: Mapping[str, Mapping[str, Any]], parameter_set: str, every_days: int) -> str:
    """The study's table, one column per mission."""
    keys = list(summaries)
    rows: list[tuple[str, ...]] = []

    def row(label: str, fmt: Callable[[Mapping[str, Any]], str]) -> None:
        cells = []
        for key in keys:
            try:
                cells.append(fmt(summaries[key]))
            except KeyError:
                cells.append("—")
        rows.append((label, *cells))

    row("onset days run", lambda s: f"{s['onsets_run']}" + (f" ({len(s['onsets_failed'])} failed)"
                                                            if s["onsets_failed"] else ""))
    row("closest approach to the sun", lambda s: f"{s['r_min_au']:.4f} AU, day {s['r_min_day']:.1f}")
    row("SPE scale factor (1/r_min)^2", lambda s: f"{s['scale_factor_r_min']:.3f}")
    row("GCR-only mission dose, rem", lambda s: f"{s['gcr_only']['total_rem']:.2f}")
    row("worst onset, mission day", lambda s: f"{s['worst']['onset_day']}")
    row("  mission dose, rem", lambda s: f"{s['worst']['total_rem']:.2f}")
    row("  of which GCR + SPE, rem", lambda s: f"{s['worst']['gcr_rem']:.2f} + {s['worst']['spe_rem']:.2f}")
    row("  SPE scale factor at the onset", lambda s: f"{s['worst']['scale_factor_at_onset']:.3f}")
    row("  solar activity index there", lambda s: f"{s['worst']['activity_index_at_onset']:.2f}")
    for case, title in (("worst", "limit exceeded by, rem (worst onset)"), ("gcr_only", "limit exceeded by, rem "
                                                                                      "(GCR only)")):
        rows.append((title, *("" for _ in keys)))
        for lim in LIMITS:
            row(f"  {lim.label} ({_limit_text(summaries, lim.key)} rem)",
                lambda s, c=case, k=lim.key: _limit_cell(s[c]["limits"][k]))
    labels = [summaries[k]["label"] for k in keys]
    width = max(len(r[0]) for r in rows)
    cols = [max(len(labels[i]), *(len(r[i + 1]) for r in rows)) for i in range(len(keys))]
    every = "every mission day" if every_days == 1 else f"every {every_days} days"
    out = [f"radiation study ({parameter_set} parameter set): SPE onset on {every}, plus one GCR-only run",
           " " * width + "".join(f"  {label:>{c}}" for label, c in zip(labels, cols, strict=True))]
    out += [f"{r[0]:<{width}}" + "".join(f"  {cell:>{c}}" for cell, c in zip(r[1:], cols, strict=True))
            for r in rows]
    return "\n".join(out)


def _limit_text(summaries: Mapping[str, Mapping[str, Any]], key: str) -> str:
    values = sorted({f"{s['limits_rem'][key]:g}" for s in summaries.values()})
    return "/".join(values)


def plot_study(studies: Sequence[MissionStudy], output: Path, parameter_set: str, dpi: int = 120) -> Path:
    """Total mission dose against onset day, one panel per mission: mission limit, GCR-only level, worst onset,
    closest approach to the sun."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(studies), 1, figsize=(10, 3.6 * len(studies)), squeeze=False, sharey=True)
    for ax, study in zip(axes[:, 0], studies, strict=True):
        s = study.summary
        ok = [(day, r) for day, r in study.onsets if r.ok]
        days = [day for day, _ in ok]
        ax.plot(days, [_out(r, "cumulative_dose_rem") for _, r in ok], lw=1.4, color="C0",
                marker="." if len(days) < 60 else None, label="mission dose with an SPE at that onset")
        limit = s["limits_rem"]["mission"]
        ax.axhline(limit, color="C3", lw=1.2, label=f"mission limit {limit:g} rem")
        ax.axhline(s["gcr_only"]["total_rem"], color="0.4", lw=1.0, ls="--",
                   label=f"GCR only {s['gcr_only']['total_rem']:.2f} rem")
        ax.axvline(s["r_min_day"], color="C2", lw=1.0, ls=":",
                   label=f"closest approach to the sun, day {s['r_min_day']:.1f} "
                         f"({s['r_min_au']:.3f} AU, factor {s['scale_factor_r_min']:.2f})")
        if "worst" in s:
            w = s["worst"]
            ax.plot([w["onset_day"]], [w["total_rem"]], "o", color="C1", ms=7,
                    label=f"worst onset day {w['onset_day']}: {w['total_rem']:.2f} rem")
            right = w["onset_day"] > 0.8 * max(days)
            ax.annotate(f"{w['total_rem']:.1f} rem", (w["onset_day"], w["total_rem"]), textcoords="offset points",
                        xytext=(-8 if right else 8, 5), ha="right" if right else "left", fontsize=8)
        ax.set_title(f"{s['label']} ({parameter_set} parameters)", fontsize=10)
        ax.set_xlabel("SPE onset, mission day")
        ax.set_ylabel("total mission BFO dose, rem")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7.5, loc="lower center", ncol=2, framealpha=0.9)
    low = min(min(st.summary["gcr_only"]["total_rem"], st.summary["limits_rem"]["mission"]) for st in studies)
    high = max(st.summary.get("worst", {}).get("total_rem", low) for st in studies)
    axes[0, 0].set_ylim(low - 0.45 * (high - low), high + 0.08 * (high - low))  # room for the legend below
    fig.tight_layout()
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(output, dpi=dpi)
    plt.close(fig)
    return output
