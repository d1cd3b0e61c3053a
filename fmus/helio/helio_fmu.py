"""The heliocentric trajectory FMU: a ballistic Earth–planet–Earth flyby, defined by its dates (a thin façade).

``exit_initialization_mode`` solves the two Lambert arcs once (``spacecosim_helio.FlybyTrajectory``);
``do_step`` only propagates the current arc in closed form (universal-variable Kepler) to the end of the step
and copies the state into the outputs. Position and velocity are heliocentric in the J2000 mean ecliptic and
equinox frame. FMU time 0 is ``epoch_utc``; the mission day counts from ``departure_utc``. Before departure
and after return the spacecraft is with the Earth. ``min_solar_distance_au`` is the exact minimum of the
solar distance since the start of the run (the perihelia passed inside a step are included).
See docs/trajectories.md.
"""

import spacecosim_fmukit
from pythonfmu import Fmi2Slave, Integer, Real, String
from spacecosim_fmukit import Var, Variables

with spacecosim_fmukit.host_packages(__file__):  # a package missing from the host: an FMI error naming it
    from spacecosim_helio import FlybyTrajectory, Phase
    from spacecosim_helio.constants import AU_KM, DAY_S
    from spacecosim_helio.dates import DateFormatError, utc_to_tt_jd
    from spacecosim_twobody.vectors import norm3

Parameter, Output = Var.parameter, Var.output
# The default trajectory: the EVE 2010 member chosen with `spacecosim flyby-search` (docs/trajectories.md).
# The start values of the outputs are what a host reads before exit_initialization_mode computes the state
# (e.g. libcosim, which transfers values during initialization mode): a point at 1 AU on the x axis, Earth's
# mean distance, so that a consumer of the solar distance never sees a non-physical 0.
VARIABLES = Variables(
    Parameter(String, "departure_utc", "2010-08-01T21:18:00Z", "Departure from Earth, ISO 8601 UTC",
              attribute="departure_tt_jd"),
    Parameter(String, "flyby_utc", "2010-12-02T17:23:00Z",
              "Closest approach to the flyby planet (patched conic: at its centre), ISO 8601 UTC",
              attribute="flyby_tt_jd"),
    Parameter(String, "return_utc", "2011-08-19T18:48:00Z", "Return to Earth, ISO 8601 UTC",
              attribute="return_tt_jd"),
    Parameter(String, "flyby_planet", "venus", "Flyby planet: venus or mars"),
    Parameter(String, "epoch_utc", "2010-08-01T21:18:00Z", "UTC of FMU time 0 (set from the scenario epoch), ISO 8601"),
    Output(Real, "x_au", 1.0, "Heliocentric x, J2000 ecliptic (towards the J2000 equinox)", "AU"),
    Output(Real, "y_au", 0.0, "Heliocentric y, J2000 ecliptic", "AU"),
    Output(Real, "z_au", 0.0, "Heliocentric z, J2000 ecliptic (north ecliptic pole)", "AU"),
    Output(Real, "vx_km_per_s", 0.0, "Heliocentric velocity x, J2000 ecliptic", "km/s"),
    Output(Real, "vy_km_per_s", 0.0, "Heliocentric velocity y, J2000 ecliptic", "km/s"),
    Output(Real, "vz_km_per_s", 0.0, "Heliocentric velocity z, J2000 ecliptic", "km/s"),
    Output(Real, "solar_distance_au", 1.0, "Distance from the Sun", "AU"),
    Output(Real, "speed_km_per_s", 0.0, "Heliocentric speed", "km/s"),
    Output(Real, "mission_day", 0.0, "Days since departure (negative before)", "d"),
    Output(Real, "min_solar_distance_au", 1.0, "Smallest distance from the Sun since the start of the run", "AU"),
    Output(Real, "min_solar_distance_day", 0.0, "Mission day of min_solar_distance_au", "d"),
    Output(Real, "c3_km2_per_s2", 0.0, "Departure energy C3 of the trajectory", "km2/s2"),
    Output(Real, "vinf_in_km_per_s", 0.0, "Hyperbolic excess speed arriving at the flyby planet", "km/s"),
    Output(Real, "vinf_out_km_per_s", 0.0, "Hyperbolic excess speed leaving the flyby planet", "km/s"),
    Output(Real, "flyby_altitude_km", 0.0, "Flyby periapsis altitude above the equatorial radius", "km"),
    Output(Real, "vinf_return_km_per_s", 0.0, "Hyperbolic excess speed at Earth return", "km/s"),
    Output(Real, "flyby_half_width_d", 0.0,
           "Half-width of the flyby phase: sphere-of-influence radius / v-infinity", "d"),
    Output(Integer, "phase", 0, "Phase: 0 before departure, 1 outbound, 2 flyby (within flyby_half_width_d of the "
                                "flyby), 3 return, 4 after return"),
    Output(String, "phase_name", "before_departure",
           "Phase name: before_departure, outbound, flyby, return, after_return"),
)
_DATES = ("departure_utc", "flyby_utc", "return_utc", "epoch_utc")
_PHASE_NAMES = {p.value: p.name.lower() for p in Phase}


@spacecosim_fmukit.full_fmu_state  # fmi2Get/SetFMUstate, (de)serialization: the whole slave, pickled
@spacecosim_fmukit.fast_getters  # one attrgetter per request, not ~0.4 µs a value
class SpacecosimHelio(Fmi2Slave):
    description = "Heliocentric ballistic Earth-planet-Earth flyby trajectory (patched conics, Lambert arcs)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        VARIABLES.declare(self)
        self._trajectory = None
        self._epoch_jd = 0.0
        self._start_time_s = 0.0
        self._minima = ()  # (TT JD, r km): the closest approach on each arc

    def setup_experiment(self, start_time: float, stop_time: float | None = None,
                         tolerance: float | None = None) -> None:
        self._start_time_s = float(start_time or 0.0)

    def exit_initialization_mode(self) -> None:
        dates = {}
        for name in _DATES:
            try:
                dates[name] = utc_to_tt_jd(getattr(self, name))
            except DateFormatError as exc:
                raise spacecosim_fmukit.ParameterError(name, exc.text, exc.reason) from None
        with VARIABLES.model_parameters(self):
            self._trajectory = FlybyTrajectory.from_dates(dates["departure_utc"], dates["flyby_utc"],
                                                          dates["return_utc"], self.flyby_planet)
        self._epoch_jd = dates["epoch_utc"]
        t = self._trajectory
        summary = t.summary()
        self.c3_km2_per_s2 = summary.c3_km2_per_s2
        self.vinf_in_km_per_s = summary.vinf_in_km_per_s
        self.vinf_out_km_per_s = summary.vinf_out_km_per_s
        self.flyby_altitude_km = summary.flyby_altitude_km
        self.vinf_return_km_per_s = summary.vinf_return_km_per_s
        self.flyby_half_width_d = t.flyby_half_width_days
        minima = []
        for arc in (t.outbound, t.inbound):
            r_km, jd = arc.min_solar_distance()
            minima.append((jd, r_km))  # a perihelion inside the arc or an end of it (the flyby)
        self._minima = tuple(minima)
        self.min_solar_distance_au = float("inf")
        self._update(self._start_time_s, None)

    def do_step(self, current_time: float, step_size: float) -> bool:
        self._update(current_time + step_size, current_time)
        return True

    def _update(self, time_s, previous_time_s):
        """Outputs at ``time_s``; the running minimum also covers perihelia in (previous, time]."""
        t = self._trajectory
        jd = self._epoch_jd + time_s / DAY_S
        r_km, v_km_per_s = t.state_at(jd)
        distance = norm3(r_km)
        self.x_au, self.y_au, self.z_au = (float(c) / AU_KM for c in r_km)
        self.vx_km_per_s, self.vy_km_per_s, self.vz_km_per_s = (float(c) for c in v_km_per_s)
        self.solar_distance_au = distance / AU_KM
        self.speed_km_per_s = norm3(v_km_per_s)
        self.mission_day = t.mission_day(jd)
        candidates = [(self.solar_distance_au, self.mission_day)]
        if previous_time_s is not None:
            jd_prev = self._epoch_jd + previous_time_s / DAY_S
            candidates += [(r / AU_KM, t.mission_day(j)) for j, r in self._minima if jd_prev < j <= jd]
        for r_au, day in candidates:
            if r_au < self.min_solar_distance_au:
                self.min_solar_distance_au, self.min_solar_distance_day = r_au, day
        phase = t.phase_at(jd)
        self.phase = int(phase)
        self.phase_name = _PHASE_NAMES[self.phase]
