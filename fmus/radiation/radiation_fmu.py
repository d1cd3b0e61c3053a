"""The radiation-environment FMU: crew BFO dose along a trajectory fed its solar distance (a thin façade).

Input ``solar_distance_au`` is held over each communication step; ``do_step`` integrates the GCR and SPE doses
exactly over the step (``spacecosim_radiation.DoseAccumulator``) and copies the state into the outputs.
Margins and flags refer to the worst value over the run so far: the cumulative dose for the mission and career
limits, the largest trailing 30-day / 365-day dose seen at a communication point for the NCRP-98 window limits.
See docs/radiation.md for the model, every default and its source.
"""

import math

import spacecosim_fmukit
from pythonfmu import Boolean, Fmi2Slave, Real, String
from spacecosim_fmukit import Var, Variables

with spacecosim_fmukit.host_packages(__file__):  # a package missing from the host: an FMI error naming it
    from spacecosim_radiation import (
        DEFAULT_PARAMETERS,
        SECONDS_PER_DAY,
        DoseAccumulator,
        ExposureLimits,
        GcrParameters,
        RadiationEnvironment,
        RadiationParameterError,
        RadiationParameters,
        SolarCycleParameters,
        SpeParameters,
        onset_seconds,
    )

_D = DEFAULT_PARAMETERS
_CYCLE_NAMES = ("solar_cycle23_min_year", "solar_cycle23_max_year", "solar_cycle24_min_year",
                "solar_cycle24_max_year", "solar_cycle25_min_year")
_CYCLE_WORDS = ("cycle-23 minimum", "cycle-23 maximum", "cycle-24 minimum", "cycle-24 maximum", "cycle-25 minimum")

Parameter, Input, Output = Var.parameter, Var.input, Var.output
VARIABLES = Variables(
    Input(Real, "solar_distance_au", 1.0, "Distance of the spacecraft from the sun", "AU"),
    Parameter(String, "epoch_utc", "2000-01-01T12:00:00Z",
              "ISO 8601 UTC date-time of t = 0 (fixes the solar-cycle phase)"),
    Parameter(String, "spe_scaling_rule", _D.spe.scaling_rule,
              "SPE radial scaling: 'ecss' (1/r^2 inside 1 AU, none outside, ECSS-E-ST-10-04C 9.2.2.2) or "
              "'inverse-square'"),
    Parameter(Real, "shield_areal_density_g_per_cm2", _D.shield_areal_density_g_per_cm2,
              "Areal density of the uniform water shield", "g/cm2"),
    Parameter(Real, "gcr_solar_min_rem_per_yr", _D.gcr.solar_min_rem_per_yr,
              "GCR BFO dose-equivalent rate at 1 AU at solar minimum, behind the shield", "rem/yr"),
    Parameter(Real, "gcr_solar_max_rem_per_yr", _D.gcr.solar_max_rem_per_yr,
              "GCR BFO dose-equivalent rate at 1 AU at solar maximum, behind the shield", "rem/yr"),
    Parameter(Real, "gcr_radial_gradient_per_au", _D.gcr.radial_gradient_per_au,
              "Radial gradient g of the GCR rate, H = H_1AU*(1 + g*(r - 1))", "1/AU"),
    # the model names the k-th year of its extrema solar_cycle.extrema_year[k]
    *(Parameter(Real, name, float(year), f"Solar {words} as a Julian epoch year", "yr",
                attribute=f"solar_cycle.extrema_year[{k}]")
      for k, (name, year, words) in enumerate(zip(_CYCLE_NAMES, _D.solar_cycle.extrema_year, _CYCLE_WORDS,
                                                  strict=True))),
    Parameter(Real, "spe_reference_dose_rem", _D.spe.reference_dose_rem,
              "BFO dose equivalent of the reference SPE (Aug 1972) at 1 AU behind the reference shield", "rem"),
    Parameter(Real, "spe_reference_shield_g_per_cm2", _D.spe.reference_shield_g_per_cm2,
              "Water areal density behind which spe_reference_dose_rem is given", "g/cm2"),
    Parameter(Real, "spe_attenuation_length_g_per_cm2", _D.spe.attenuation_length_g_per_cm2,
              "Exponential attenuation length of the SPE dose in water", "g/cm2"),
    Parameter(Real, "spe_rise_time_h", _D.spe.rise_time_h, "Rise e-folding time of the SPE dose-rate profile", "h"),
    Parameter(Real, "spe_decay_time_h", _D.spe.decay_time_h, "Decay e-folding time of the SPE dose-rate profile",
              "h"),
    Parameter(Real, "spe_duration_days", _D.spe.duration_days, "Total SPE duration from onset", "d"),
    Parameter(Real, "spe_onset_day", -1.0, "SPE onset, days since t = 0 (the epoch); negative: no SPE", "d",
              tunable=True),
    Parameter(Real, "mission_limit_rem", _D.limits.mission_limit_rem, "Limit on the cumulative mission BFO dose",
              "rem"),
    Parameter(Real, "bfo_30day_limit_rem", _D.limits.bfo_30day_limit_rem, "NCRP-98 BFO limit per 30 days", "rem"),
    Parameter(Real, "bfo_annual_limit_rem", _D.limits.bfo_annual_limit_rem, "NCRP-98 BFO limit per year (365 d)",
              "rem"),
    Parameter(Real, "career_limit_rem", _D.limits.career_limit_rem,
              "Career BFO limit, compared with this mission's dose", "rem"),
    Output(Real, "gcr_rate_rem_per_day", 0.0, "GCR BFO dose-equivalent rate at the end of the step", "rem/d"),
    Output(Real, "spe_rate_rem_per_day", 0.0, "SPE BFO dose-equivalent rate at the end of the step", "rem/d"),
    Output(Real, "total_rate_rem_per_day", 0.0, "GCR + SPE dose-equivalent rate", "rem/d"),
    Output(Real, "cumulative_dose_rem", 0.0, "Cumulative BFO dose equivalent since the start", "rem"),
    Output(Real, "gcr_dose_rem", 0.0, "Cumulative GCR dose equivalent", "rem"),
    Output(Real, "spe_dose_rem", 0.0, "Cumulative SPE dose equivalent", "rem"),
    Output(Real, "dose_30day_rem", 0.0, "Dose equivalent in the trailing 30 days", "rem"),
    Output(Real, "dose_365day_rem", 0.0, "Dose equivalent in the trailing 365 days", "rem"),
    Output(Real, "dose_30day_max_rem", 0.0, "Largest trailing 30-day dose at a communication point so far", "rem"),
    Output(Real, "dose_365day_max_rem", 0.0, "Largest trailing 365-day dose at a communication point so far",
           "rem"),
    Output(Real, "spe_scale_factor", 1.0, "SPE radial scale factor at the held solar distance", "1"),
    Output(Real, "solar_activity_index", 0.0, "Solar activity (SPE likelihood) index, 0 at minimum, 1 at maximum",
           "1"),
    Output(Real, "mission_day", 0.0, "Days since t = 0 (the epoch)", "d"),
    Output(Real, "mission_limit_margin_rem", _D.limits.mission_limit_rem, "mission_limit_rem - cumulative dose",
           "rem"),
    Output(Real, "bfo_30day_margin_rem", _D.limits.bfo_30day_limit_rem,
           "bfo_30day_limit_rem - largest trailing 30-day dose so far", "rem"),
    Output(Real, "bfo_annual_margin_rem", _D.limits.bfo_annual_limit_rem,
           "bfo_annual_limit_rem - largest trailing 365-day dose so far", "rem"),
    Output(Real, "career_margin_rem", _D.limits.career_limit_rem, "career_limit_rem - cumulative dose", "rem"),
    Output(Boolean, "mission_limit_exceeded", False, "Cumulative dose above mission_limit_rem"),
    Output(Boolean, "bfo_30day_limit_exceeded", False, "A trailing 30-day dose above bfo_30day_limit_rem so far"),
    Output(Boolean, "bfo_annual_limit_exceeded", False, "A trailing 365-day dose above bfo_annual_limit_rem so far"),
    Output(Boolean, "career_limit_exceeded", False, "Cumulative dose above career_limit_rem"),
)


@spacecosim_fmukit.full_fmu_state  # fmi2Get/SetFMUstate, (de)serialization: the whole slave, pickled
@spacecosim_fmukit.fast_getters  # one attrgetter per request, not ~0.4 µs a value
class SpacecosimRadiation(Fmi2Slave):
    author = "spacecosim"
    description = "Crew BFO dose from GCR and an August-1972-size SPE behind a water shield (spacecosim)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        VARIABLES.declare(self)
        self._start_time_s = 0.0
        self._acc = None

    def setup_experiment(self, start_time: float, stop_time: float | None = None,
                         tolerance: float | None = None) -> None:
        self._start_time_s = float(start_time or 0.0)

    def _parameters(self) -> RadiationParameters:
        return RadiationParameters(
            shield_areal_density_g_per_cm2=self.shield_areal_density_g_per_cm2,
            gcr=GcrParameters(self.gcr_solar_min_rem_per_yr, self.gcr_solar_max_rem_per_yr,
                              self.gcr_radial_gradient_per_au),
            spe=SpeParameters(self.spe_reference_dose_rem, self.spe_reference_shield_g_per_cm2,
                              self.spe_attenuation_length_g_per_cm2, self.spe_rise_time_h, self.spe_decay_time_h,
                              self.spe_duration_days, str(self.spe_scaling_rule)),
            solar_cycle=SolarCycleParameters(tuple(getattr(self, name) for name in _CYCLE_NAMES)),
            limits=ExposureLimits(self.mission_limit_rem, self.bfo_30day_limit_rem, self.bfo_annual_limit_rem,
                                  self.career_limit_rem),
        )

    def exit_initialization_mode(self) -> None:
        with VARIABLES.model_parameters(self):
            environment = RadiationEnvironment(self._parameters(), str(self.epoch_utc))
            onset_s = onset_seconds(self.spe_onset_day)
        self._limits = environment.params.limits
        # The input is checked where it is used, in do_step: a host may not have passed a meaningful value yet
        # (libcosim transfers values during initialization mode, when a source FMU's outputs are still their
        # start values). The rates reported at t0 then use 1 AU; the doses are 0 either way.
        distance = self.solar_distance_au
        if not (distance > 0.0 and math.isfinite(distance)):
            distance = 1.0
        self._acc = DoseAccumulator(environment, self._start_time_s, distance, onset_s)
        self._publish(self._acc)

    def do_step(self, current_time: float, step_size: float) -> bool:
        acc = self._acc
        if abs(current_time - acc.t_s) > 1e-6 * max(1.0, step_size):
            raise RadiationParameterError("current_time", current_time,
                                          f"must continue the previous step, which ended at {acc.t_s!r} s")
        distance = self.solar_distance_au
        if not (distance > 0.0 and math.isfinite(distance)):
            raise RadiationParameterError("solar_distance_au", distance,
                                          f"must be a finite distance > 0 AU (input held over the step from "
                                          f"t = {current_time!r} s, mission day {current_time / SECONDS_PER_DAY:g})")
        acc.advance(current_time + step_size, distance, onset_seconds(self.spe_onset_day))
        self._publish(acc)
        return True

    def _publish(self, acc: DoseAccumulator) -> None:
        limits = self._limits
        self.gcr_rate_rem_per_day = gcr_rate = acc.gcr_rate_rem_per_s * SECONDS_PER_DAY
        self.spe_rate_rem_per_day = spe_rate = acc.spe_rate_rem_per_s * SECONDS_PER_DAY
        self.total_rate_rem_per_day = gcr_rate + spe_rate
        self.cumulative_dose_rem = dose = acc.cumulative_dose_rem
        self.gcr_dose_rem = acc.gcr_dose_rem
        self.spe_dose_rem = acc.spe_dose_rem
        self.dose_30day_rem = acc.dose_30day_rem
        self.dose_365day_rem = acc.dose_365day_rem
        self.dose_30day_max_rem = acc.dose_30day_max_rem
        self.dose_365day_max_rem = acc.dose_365day_max_rem
        self.spe_scale_factor = acc.spe_scale_factor
        self.solar_activity_index = acc.solar_activity_index
        self.mission_day = acc.t_s / SECONDS_PER_DAY
        (self.mission_limit_margin_rem, self.bfo_30day_margin_rem, self.bfo_annual_margin_rem,
         self.career_margin_rem) = margins = limits.margins_rem(dose, acc.dose_30day_max_rem, acc.dose_365day_max_rem)
        (self.mission_limit_exceeded, self.bfo_30day_limit_exceeded, self.bfo_annual_limit_exceeded,
         self.career_limit_exceeded) = (margin < 0.0 for margin in margins)
