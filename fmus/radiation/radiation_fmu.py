"""The radiation-environment FMU: crew BFO dose along a trajectory fed its solar distance (a thin façade).

Input ``solar_distance_au`` is held over each communication step; ``do_step`` integrates the GCR and SPE doses
exactly over the step (``spacecosim_radiation.DoseAccumulator``) and copies the state into the outputs.
Margins and flags refer to the worst value over the run so far: the cumulative dose for the mission and career
limits, the largest trailing 30-day / 365-day dose seen at a communication point for the NCRP-98 window limits.
See docs/radiation.md for the model, every default and its source.
"""

import math

import spacecosim_fmukit
from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real, String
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

# (name, default, description, tunable): fixed parameters except where marked
_REAL_PARAMETERS = (
    ("shield_areal_density_g_per_cm2", _D.shield_areal_density_g_per_cm2,
     "Areal density of the uniform water shield [g/cm2]", False),
    ("gcr_solar_min_rem_per_yr", _D.gcr.solar_min_rem_per_yr,
     "GCR BFO dose-equivalent rate at 1 AU at solar minimum, behind the shield [rem/yr]", False),
    ("gcr_solar_max_rem_per_yr", _D.gcr.solar_max_rem_per_yr,
     "GCR BFO dose-equivalent rate at 1 AU at solar maximum, behind the shield [rem/yr]", False),
    ("gcr_radial_gradient_per_au", _D.gcr.radial_gradient_per_au,
     "Radial gradient g of the GCR rate, H = H_1AU*(1 + g*(r - 1)) [1/AU]", False),
    *((name, year, f"Solar {words} as a Julian epoch year [yr]", False)
      for name, year, words in zip(_CYCLE_NAMES, _D.solar_cycle.extrema_year, _CYCLE_WORDS, strict=True)),
    ("spe_reference_dose_rem", _D.spe.reference_dose_rem,
     "BFO dose equivalent of the reference SPE (Aug 1972) at 1 AU behind the reference shield [rem]", False),
    ("spe_reference_shield_g_per_cm2", _D.spe.reference_shield_g_per_cm2,
     "Water areal density behind which spe_reference_dose_rem is given [g/cm2]", False),
    ("spe_attenuation_length_g_per_cm2", _D.spe.attenuation_length_g_per_cm2,
     "Exponential attenuation length of the SPE dose in water [g/cm2]", False),
    ("spe_rise_time_h", _D.spe.rise_time_h, "Rise e-folding time of the SPE dose-rate profile [h]", False),
    ("spe_decay_time_h", _D.spe.decay_time_h, "Decay e-folding time of the SPE dose-rate profile [h]", False),
    ("spe_duration_days", _D.spe.duration_days, "Total SPE duration from onset [d]", False),
    ("spe_onset_day", -1.0, "SPE onset, days since t = 0 (the epoch); negative: no SPE [d]", True),
    ("mission_limit_rem", _D.limits.mission_limit_rem, "Limit on the cumulative mission BFO dose [rem]", False),
    ("bfo_30day_limit_rem", _D.limits.bfo_30day_limit_rem, "NCRP-98 BFO limit per 30 days [rem]", False),
    ("bfo_annual_limit_rem", _D.limits.bfo_annual_limit_rem, "NCRP-98 BFO limit per year (365 d) [rem]", False),
    ("career_limit_rem", _D.limits.career_limit_rem,
     "Career BFO limit, compared with this mission's dose [rem]", False),
)

_REAL_OUTPUTS = (
    ("gcr_rate_rem_per_day", "GCR BFO dose-equivalent rate at the end of the step [rem/d]"),
    ("spe_rate_rem_per_day", "SPE BFO dose-equivalent rate at the end of the step [rem/d]"),
    ("total_rate_rem_per_day", "GCR + SPE dose-equivalent rate [rem/d]"),
    ("cumulative_dose_rem", "Cumulative BFO dose equivalent since the start [rem]"),
    ("gcr_dose_rem", "Cumulative GCR dose equivalent [rem]"),
    ("spe_dose_rem", "Cumulative SPE dose equivalent [rem]"),
    ("dose_30day_rem", "Dose equivalent in the trailing 30 days [rem]"),
    ("dose_365day_rem", "Dose equivalent in the trailing 365 days [rem]"),
    ("dose_30day_max_rem", "Largest trailing 30-day dose at a communication point so far [rem]"),
    ("dose_365day_max_rem", "Largest trailing 365-day dose at a communication point so far [rem]"),
    ("spe_scale_factor", "SPE radial scale factor at the held solar distance [1]"),
    ("solar_activity_index", "Solar activity (SPE likelihood) index, 0 at minimum, 1 at maximum [1]"),
    ("mission_day", "Days since t = 0 (the epoch) [d]"),
    ("mission_limit_margin_rem", "mission_limit_rem - cumulative dose [rem]"),
    ("bfo_30day_margin_rem", "bfo_30day_limit_rem - largest trailing 30-day dose so far [rem]"),
    ("bfo_annual_margin_rem", "bfo_annual_limit_rem - largest trailing 365-day dose so far [rem]"),
    ("career_margin_rem", "career_limit_rem - cumulative dose [rem]"),
)

_BOOLEAN_OUTPUTS = (
    ("mission_limit_exceeded", "Cumulative dose above mission_limit_rem"),
    ("bfo_30day_limit_exceeded", "A trailing 30-day dose above bfo_30day_limit_rem so far"),
    ("bfo_annual_limit_exceeded", "A trailing 365-day dose above bfo_annual_limit_rem so far"),
    ("career_limit_exceeded", "Cumulative dose above career_limit_rem"),
)


@spacecosim_fmukit.fast_getters  # one attrgetter per request, not ~0.4 µs a value
class SpacecosimRadiation(Fmi2Slave):
    author = "spacecosim"
    description = "Crew BFO dose from GCR and an August-1972-size SPE behind a water shield (spacecosim)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.solar_distance_au = 1.0
        self.epoch_utc = "2000-01-01T12:00:00Z"
        self.spe_scaling_rule = _D.spe.scaling_rule
        for name, default, _, _ in _REAL_PARAMETERS:
            setattr(self, name, float(default))
        for name, _ in _REAL_OUTPUTS:
            setattr(self, name, 0.0)
        for name, _ in _BOOLEAN_OUTPUTS:
            setattr(self, name, False)
        self.spe_scale_factor = 1.0
        self.mission_limit_margin_rem = self.mission_limit_rem
        self.bfo_30day_margin_rem = self.bfo_30day_limit_rem
        self.bfo_annual_margin_rem = self.bfo_annual_limit_rem
        self.career_margin_rem = self.career_limit_rem
        self._start_time_s = 0.0
        self._acc = None

        self.register_variable(Real("solar_distance_au", causality=Fmi2Causality.input,
                                    description="Distance of the spacecraft from the sun [AU]"))
        self.register_variable(String("epoch_utc", causality=Fmi2Causality.parameter,
                                      variability=Fmi2Variability.fixed,
                                      description="ISO 8601 UTC date-time of t = 0 (fixes the solar-cycle phase)"))
        self.register_variable(String("spe_scaling_rule", causality=Fmi2Causality.parameter,
                                      variability=Fmi2Variability.fixed,
                                      description="SPE radial scaling: 'ecss' (1/r^2 inside 1 AU, none outside, "
                                                  "ECSS-E-ST-10-04C 9.2.2.2) or 'inverse-square'"))
        for name, _, description, tunable in _REAL_PARAMETERS:
            variability = Fmi2Variability.tunable if tunable else Fmi2Variability.fixed
            self.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=variability,
                                        description=description))
        for name, description in _REAL_OUTPUTS:
            self.register_variable(Real(name, causality=Fmi2Causality.output, initial=Fmi2Initial.exact,
                                        description=description))
        for name, description in _BOOLEAN_OUTPUTS:
            self.register_variable(Boolean(name, causality=Fmi2Causality.output, initial=Fmi2Initial.exact,
                                           variability=Fmi2Variability.discrete, description=description))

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
        environment = RadiationEnvironment(self._parameters(), str(self.epoch_utc))
        self._limits = environment.params.limits
        # The input is checked where it is used, in do_step: a host may not have passed a meaningful value yet
        # (libcosim transfers values during initialization mode, when a source FMU's outputs are still their
        # start values). The rates reported at t0 then use 1 AU; the doses are 0 either way.
        distance = self.solar_distance_au
        if not (distance > 0.0 and math.isfinite(distance)):
            distance = 1.0
        self._acc = DoseAccumulator(environment, self._start_time_s, distance, onset_seconds(self.spe_onset_day))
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
