"""FMU façade of the TPS model: heating along a trajectory and the cheapest surviving material.

A thin pythonfmu wrapper around ``spacecosim_tps`` (physics) and ``spacecosim_atmosphere``: see
docs/architecture.md and docs/tps.md.
"""

import spacecosim_fmukit
from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real, String
from spacecosim_tps import CostParameters, TpsZone, kelvin_to_fahrenheit

_PARAMETERS = (
    ("nose_radius_m", 0.6, "Nose radius for stagnation heating [m]"),
    ("emissivity", 0.85, "Surface emissivity of the TPS [1]"),
    ("acreage_heating_fraction", 0.3,
     "Heat flux of the TPS zone as a fraction of the stagnation heat flux; materials are judged at this zone's "
     "peak temperature [1]"),
    ("tps_area_ft2", 1000.0, "Area of the TPS zone to cost [ft2]"),
    ("interface_altitude_km", 120.0, "Altitude below which the vehicle is in the atmosphere [km]"),
    ("flight_rate_per_year", 10.0, "Flights per year [1/yr]"),
    ("interest_rate_percent_per_year", 7.0, "Yearly interest rate [%/yr]"),
    ("labour_rate_USD_per_hr", 100.0, "Labour cost [USD/hr]"),
    ("payload_cost_USD_per_lbm", 1000.0, "Cost of payload to orbit [USD/lbm]"),
    ("payload_lbm_per_tps_lbm", 1.0, "Payload lost per pound of TPS [1]"),
)

_OUTPUTS = (
    ("heat_flux_W_per_m2", 0.0, "Sutton-Graves convective heat flux at the stagnation point [W/m2]"),
    ("wall_temperature_K", 0.0, "Radiative-equilibrium wall temperature at the stagnation point [K]"),
    ("wall_temperature_F", -459.67, "Radiative-equilibrium wall temperature at the stagnation point [degF]"),
    ("peak_heat_flux_W_per_m2", 0.0, "Peak stagnation-point convective heat flux so far [W/m2]"),
    ("peak_wall_temperature_K", 0.0, "Peak stagnation-point wall temperature so far [K]"),
    ("peak_wall_temperature_F", -459.67, "Peak stagnation-point wall temperature so far [degF]"),
    ("zone_peak_wall_temperature_K", 0.0, "Peak wall temperature of the TPS zone so far [K]"),
    ("zone_peak_wall_temperature_F", -459.67, "Peak wall temperature of the TPS zone so far [degF]"),
    ("heat_load_J_per_m2", 0.0, "Integrated stagnation-point heat load so far [J/m2]"),
    ("cheapest_cost_per_ft2_flight", 0.0,
     "Life-cycle cost of the cheapest surviving material per ft2 and flight, 0 if none survives [USD/ft2]"),
    ("cheapest_cost_per_flight", 0.0,
     "Life-cycle cost of the cheapest surviving material for the zone area per flight, 0 if none [USD]"),
)


@spacecosim_fmukit.fast_getters  # one attrgetter per request, not ~0.4 µs a value
class SpacecosimTps(Fmi2Slave):
    author = "spacecosim"
    description = "TPS heating (Sutton-Graves, radiative equilibrium) and life-cycle cost of 13 materials"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.altitude_km = 1000.0
        self.speed_m_per_s = 0.0
        self.register_variable(Real("altitude_km", causality=Fmi2Causality.input,
                                    description="Geometric altitude of the vehicle [km]"))
        self.register_variable(Real("speed_m_per_s", causality=Fmi2Causality.input,
                                    description="Speed of the vehicle relative to the air [m/s]"))
        for name, start, text in _PARAMETERS:
            setattr(self, name, start)
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed, description=text))
        self.flights = 100
        self.register_variable(Integer("flights", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed,
                                       description="Flights of the programme (N_f) [1]"))
        for name, start, text in _OUTPUTS:
            setattr(self, name, start)
            self.register_variable(Real(name, causality=Fmi2Causality.output, initial=Fmi2Initial.exact,
                                        description=text))
        self.feasible_material_count = 13
        self.register_variable(Integer("feasible_material_count", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete, initial=Fmi2Initial.exact,
                                       description="Materials that survive the zone's peak temperature [1]"))
        self.cheapest_material = ""
        self.register_variable(String("cheapest_material", causality=Fmi2Causality.output,
                                      variability=Fmi2Variability.discrete, initial=Fmi2Initial.exact,
                                      description="Cheapest surviving material by life-cycle cost"))
        self.surviving_materials = ""
        self.register_variable(String("surviving_materials", causality=Fmi2Causality.output,
                                      variability=Fmi2Variability.discrete, initial=Fmi2Initial.exact,
                                      description="Materials that survive the peak, cheapest first, comma-separated"))
        self.in_atmosphere = False
        self.register_variable(Boolean("in_atmosphere", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete, initial=Fmi2Initial.exact,
                                       description="Altitude below the interface altitude"))
        self._zone = TpsZone(nose_radius_m=0.6, heating_fraction=0.3, area_ft2=1000.0)  # the start values
        self._copy_materials()

    def exit_initialization_mode(self) -> None:
        try:
            cost = CostParameters(interest_rate_per_year=self.interest_rate_percent_per_year / 100.0,
                                  flight_rate_per_year=self.flight_rate_per_year, flights=int(self.flights),
                                  labour_rate_per_hour=self.labour_rate_USD_per_hr,
                                  payload_cost_per_lbm=self.payload_cost_USD_per_lbm,
                                  payload_per_tps_weight=self.payload_lbm_per_tps_lbm)
        except ValueError as exc:
            raise ValueError(f"cost parameters: {exc}") from None
        self._zone = TpsZone(self.nose_radius_m, self.emissivity, self.acreage_heating_fraction, self.tps_area_ft2,
                             self.interface_altitude_km * 1e3, cost)
        self._copy_materials()

    def _copy_materials(self):
        zone = self._zone
        self.feasible_material_count = len(zone.feasible)
        self.surviving_materials = ", ".join(c.material for c in zone.feasible)
        cheapest = zone.cheapest
        self.cheapest_material = cheapest.material if cheapest else ""
        self.cheapest_cost_per_ft2_flight = cheapest.total_per_ft2_flight if cheapest else 0.0
        self.cheapest_cost_per_flight = zone.cheapest_cost_per_flight_USD

    def do_step(self, current_time: float, step_size: float) -> bool:
        # The inputs are the trajectory state handed over for this step (held over it): one heating sample.
        zone = self._zone
        judged = zone.feasible
        zone.advance(current_time, self.altitude_km * 1e3, self.speed_m_per_s)
        self.in_atmosphere = zone.in_atmosphere
        self.heat_flux_W_per_m2 = zone.heat_flux_W_per_m2
        self.wall_temperature_K = zone.wall_temperature_K
        self.wall_temperature_F = kelvin_to_fahrenheit(zone.wall_temperature_K)
        self.peak_heat_flux_W_per_m2 = zone.peak_heat_flux_W_per_m2
        self.peak_wall_temperature_K = zone.peak_wall_temperature_K
        self.peak_wall_temperature_F = kelvin_to_fahrenheit(zone.peak_wall_temperature_K)
        self.zone_peak_wall_temperature_K = zone.zone_peak_wall_temperature_K
        self.zone_peak_wall_temperature_F = kelvin_to_fahrenheit(zone.zone_peak_wall_temperature_K)
        self.heat_load_J_per_m2 = zone.heat_load_J_per_m2
        if zone.feasible is not judged:
            self._copy_materials()
        return True
