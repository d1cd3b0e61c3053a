"""FMU façade of the TPS model: heating along a trajectory and the cheapest surviving material.

A thin pythonfmu wrapper around ``spacecosim_tps`` (physics) and ``spacecosim_atmosphere``: see
docs/architecture.md and docs/tps.md.
"""

import spacecosim_fmukit
from pythonfmu import Boolean, Fmi2Slave, Integer, Real, String
from spacecosim_fmukit import Var, Variables

with spacecosim_fmukit.host_packages(__file__):  # a package missing from the host: an FMI error naming it
    from spacecosim_tps import CostParameters, TpsZone, kelvin_to_fahrenheit, load_materials

Parameter, Input, Output = Var.parameter, Var.input, Var.output
VARIABLES = Variables(
    Input(Real, "altitude_km", 1000.0, "Geometric altitude of the vehicle", "km"),
    Input(Real, "speed_m_per_s", 0.0, "Speed of the vehicle relative to the air", "m/s"),
    Parameter(Real, "nose_radius_m", 0.6, "Nose radius for stagnation heating", "m"),
    Parameter(Real, "emissivity", 0.85, "Surface emissivity of the TPS", "1"),
    Parameter(Real, "acreage_heating_fraction", 0.3,
              "Heat flux of the TPS zone as a fraction of the stagnation heat flux; materials are judged at this "
              "zone's peak temperature", "1"),
    Parameter(Real, "tps_area_ft2", 1000.0, "Area of the TPS zone to cost", "ft2"),
    Parameter(Real, "interface_altitude_km", 120.0, "Altitude below which the vehicle is in the atmosphere", "km",
              attribute="interface_altitude_m"),
    Parameter(Real, "flight_rate_per_year", 10.0, "Flights per year", "1/yr"),
    Parameter(Real, "interest_rate_percent_per_year", 7.0, "Yearly interest rate", "%/yr",
              attribute="interest_rate_per_year"),
    Parameter(Real, "labour_rate_USD_per_hr", 100.0, "Labour cost", "USD/hr", attribute="labour_rate_per_hour"),
    Parameter(Real, "payload_cost_USD_per_lbm", 1000.0, "Cost of payload to orbit", "USD/lbm",
              attribute="payload_cost_per_lbm"),
    Parameter(Real, "payload_lbm_per_tps_lbm", 1.0, "Payload lost per pound of TPS", "1",
              attribute="payload_per_tps_weight"),
    Parameter(Integer, "flights", 100, "Flights of the programme (N_f)", "1"),
    Output(Real, "heat_flux_W_per_m2", 0.0, "Sutton-Graves convective heat flux at the stagnation point", "W/m2"),
    Output(Real, "wall_temperature_K", 0.0, "Radiative-equilibrium wall temperature at the stagnation point", "K"),
    Output(Real, "wall_temperature_F", -459.67, "Radiative-equilibrium wall temperature at the stagnation point",
           "degF"),
    Output(Real, "peak_heat_flux_W_per_m2", 0.0, "Peak stagnation-point convective heat flux so far", "W/m2"),
    Output(Real, "peak_wall_temperature_K", 0.0, "Peak stagnation-point wall temperature so far", "K"),
    Output(Real, "peak_wall_temperature_F", -459.67, "Peak stagnation-point wall temperature so far", "degF"),
    Output(Real, "zone_peak_wall_temperature_K", 0.0, "Peak wall temperature of the TPS zone so far", "K"),
    Output(Real, "zone_peak_wall_temperature_F", -459.67, "Peak wall temperature of the TPS zone so far", "degF"),
    Output(Real, "heat_load_J_per_m2", 0.0, "Integrated stagnation-point heat load so far", "J/m2"),
    Output(Real, "cheapest_cost_per_ft2_flight", 0.0,
           "Life-cycle cost of the cheapest surviving material per ft2 and flight, 0 if none survives", "USD/ft2"),
    Output(Real, "cheapest_cost_per_flight", 0.0,
           "Life-cycle cost of the cheapest surviving material for the zone area per flight, 0 if none", "USD"),
    Output(Integer, "feasible_material_count", 13, "Materials that survive the zone's peak temperature", "1"),
    Output(String, "cheapest_material", "", "Cheapest surviving material by life-cycle cost"),
    Output(String, "surviving_materials", "", "Materials that survive the peak, cheapest first, comma-separated"),
    Output(Boolean, "in_atmosphere", False, "Altitude below the interface altitude"),
)


@spacecosim_fmukit.full_fmu_state  # fmi2Get/SetFMUstate, (de)serialization: the whole slave, pickled
@spacecosim_fmukit.fast_getters  # one attrgetter per request, not ~0.4 µs a value
class SpacecosimTps(Fmi2Slave):
    author = "spacecosim"
    description = "TPS heating (Sutton-Graves, radiative equilibrium) and life-cycle cost of 13 materials"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        VARIABLES.declare(self)
        # read from this instance's resources: the module's own folder may be another instance's, deleted since
        self._materials = load_materials(spacecosim_fmukit.bundled_file(self, "spacecosim_tps", "materials.csv"))
        self._zone = TpsZone(nose_radius_m=0.6, heating_fraction=0.3, area_ft2=1000.0,  # the start values
                             materials=self._materials)
        self._copy_materials()

    def exit_initialization_mode(self) -> None:
        with VARIABLES.model_parameters(self):
            cost = CostParameters(interest_rate_per_year=self.interest_rate_percent_per_year / 100.0,
                                  flight_rate_per_year=self.flight_rate_per_year, flights=int(self.flights),
                                  labour_rate_per_hour=self.labour_rate_USD_per_hr,
                                  payload_cost_per_lbm=self.payload_cost_USD_per_lbm,
                                  payload_per_tps_weight=self.payload_lbm_per_tps_lbm)
            self._zone = TpsZone(self.nose_radius_m, self.emissivity, self.acreage_heating_fraction,
                                 self.tps_area_ft2, self.interface_altitude_km * 1e3, cost, self._materials)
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
