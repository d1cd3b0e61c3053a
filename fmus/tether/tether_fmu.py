"""FMI 2.0 co-simulation façade of the tether-deployment physics (``spacecosim_tether``).

A thin layer (docs/architecture.md): the variables are declared once in ``VARIABLES``;
``exit_initialization_mode`` builds a :class:`spacecosim_tether.TetherSimulation` from the parameters (a value the
model refuses raises a ``spacecosim_fmukit.ParameterError`` naming the FMU parameter); ``do_step`` advances it
continuously to ``current_time + step_size`` (the physics integrates ahead as far as its exact release rule needs
and serves the communication point from dense output) and copies the outputs. The release is an event:
``released`` turns True in the step that contains the cut, and the release outputs are set once. After the cut
the RLV flies :class:`spacecosim_tether.entry.EntryFlight` (gravity, drag, lift) when ``rlv_atmospheric_entry``
is True, else a two-body orbit; the payload flies a two-body orbit.
"""

from __future__ import annotations

import math
from functools import partial

import spacecosim_fmukit
from pythonfmu import Boolean, Fmi2Slave, Real, String
from spacecosim_fmukit import Var, Variables

with spacecosim_fmukit.host_packages(__file__):  # a package missing from the host: an FMI error naming it
    from spacecosim_tether import TetherParameters, TetherSimulation
    from spacecosim_tether.entry import EntryFlight, EntryVehicle
    from spacecosim_tether.ephemeris import SolarDistance

Parameter, Output = Var.parameter, Var.output
# Start values of the outputs: 0 here; __init__ then copies the default case at t = 0 (release outputs stay 0
# until the cut).
VARIABLES = Variables(
    Parameter(Real, "rlv_mass_kg", 14000.0, "Mass of the RLV m1", "kg"),
    Parameter(Real, "payload_mass_kg", 4000.0, "Mass of the payload m2", "kg"),
    Parameter(Real, "tether_length_km", 62.2, "Final unstretched tether length L_max (Table 1 'tether length')",
              "km"),
    Parameter(Real, "tether_density_kg_per_km", 1.0, "Tether linear density rho_t", "kg/km"),
    Parameter(Real, "tether_stiffness_EA_N", 1e4, "Tether axial stiffness EA", "N"),
    Parameter(Real, "damping_ratio", 0.0, "Axial damping ratio zeta of 2*zeta*sqrt(EA/(Me*L0))*(Ldot - L0dot)", "1"),
    Parameter(Real, "initial_tether_length_m", 10.0, "Initial tether length L_t0", "m"),
    Parameter(Real, "perigee_radius_km", 6628.0, "Perigee radius of the starting orbit", "km"),
    Parameter(Real, "start_eccentricity", 0.0356, "Eccentricity of the starting orbit", "1"),
    Parameter(Real, "predeployment_true_anomaly_deg", 145.1, "True anomaly Psi0 at which reel-out starts", "deg"),
    Parameter(Real, "release_orbits", 2.5, "Target release time: EA nearest forward crossing, EAED last before it",
              "1"),
    Parameter(Real, "deployment_rate_per_s", 0.0,
              "Deployment rate C; 0 = the note's rule (0.0008, or 0.0007 from 100 km)", "1/s"),
    # the RLV's entry vehicle (spacecosim_tether.entry.EntryVehicle) names its fields without "rlv_"
    Parameter(Real, "rlv_ballistic_coefficient_kg_per_m2", 350.0, "RLV ballistic coefficient m/(CD*A) for entry",
              "kg/m2", attribute="ballistic_coefficient_kg_per_m2"),
    Parameter(Real, "rlv_lift_to_drag", 1.0, "RLV hypersonic lift-to-drag ratio for entry", "1",
              attribute="lift_to_drag"),
    Parameter(Real, "rlv_bank_angle_deg", 70.0, "RLV constant bank angle during entry, 0 = lift up", "deg",
              attribute="bank_angle_deg"),
    Parameter(Real, "rlv_nose_radius_m", 0.6, "RLV nose radius (for stagnation heating downstream)", "m",
              attribute="nose_radius_m"),
    Parameter(Real, "entry_end_speed_m_per_s", 1000.0, "Entry ends when the RLV speed falls below this", "m/s"),
    Parameter(Real, "entry_end_altitude_km", 20.0, "Entry ends when the RLV altitude falls below this", "km"),
    Parameter(String, "scheme", "EA", "Deployment scheme: EA (Eq. 14) or EAED (Eq. 15)"),
    Parameter(String, "epoch_utc", "2000-01-01T12:00:00Z", "UTC date-time of simulation time 0 (ISO 8601)"),
    Parameter(Boolean, "include_axial_velocity_at_release", False,
              "Keep the dL/dt term of Eq. (2) at the cut (note: dropped)"),
    Parameter(Boolean, "rlv_atmospheric_entry", True,
              "After the cut the RLV flies with drag and lift (else two-body)"),
    Output(Real, "R_m", 0.0, "Orbit radius R of the centre of mass S", "m"),
    Output(Real, "R_dot_m_per_s", 0.0, "Radial velocity dR/dt of S", "m/s"),
    Output(Real, "theta_rad", 0.0, "Argument of latitude theta of S", "rad"),
    Output(Real, "theta_dot_rad_per_s", 0.0, "Rate of theta", "rad/s"),
    Output(Real, "beta_rad", 0.0, "In-plane swing angle beta of the tether (positive forward)", "rad"),
    Output(Real, "beta_dot_rad_per_s", 0.0, "Rate of beta", "rad/s"),
    Output(Real, "eta_rad", 0.0, "Out-of-plane swing angle eta", "rad"),
    Output(Real, "eta_dot_rad_per_s", 0.0, "Rate of eta", "rad/s"),
    Output(Real, "L_m", 0.0, "Stretched distance L between the end bodies", "m"),
    Output(Real, "L_dot_m_per_s", 0.0, "Rate of L", "m/s"),
    Output(Real, "L0_m", 0.0, "Unstretched deployed tether length L0", "m"),
    Output(Real, "tension_N", 0.0, "Tension in the tether (0 when slack or cut)", "N"),
    Output(Real, "altitude_km", 0.0, "Altitude of the centre of mass (of m1 and m2 after the cut)", "km"),
    Output(Real, "release_time_orbits", 0.0, "Time of the cut in starting-orbit periods (0 before it)", "1"),
    Output(Real, "tether_length_at_release_km", 0.0, "Stretched tether length L at the cut", "km"),
    Output(Real, "delta_at_release", 0.0, "delta = beta_dot/n0 at the cut", "1"),
    Output(Real, "rlv_perigee_altitude_km", 0.0,
           "Perigee altitude of the RLV's orbit after the cut (Table 1 'RLV placed at')", "km"),
    Output(Real, "payload_release_altitude_km", 0.0,
           "Payload altitude at the cut (Table 1 'payload deployed at')", "km"),
    Output(Real, "payload_perigee_altitude_km", 0.0, "Perigee altitude of the payload's orbit after the cut", "km"),
    Output(Real, "payload_apogee_altitude_km", 0.0, "Apogee altitude of the payload's orbit after the cut", "km"),
    Output(Real, "max_tension_N", 0.0, "Largest tension since t = 0 (up to the cut)", "N"),
    Output(Real, "rlv_altitude_km", 0.0, "Altitude of the RLV", "km"),
    Output(Real, "payload_altitude_km", 0.0, "Altitude of the payload", "km"),
    Output(Real, "rlv_speed_m_per_s", 0.0, "Inertial speed of the RLV", "m/s"),
    Output(Real, "rlv_flight_path_angle_deg", 0.0, "Flight-path angle of the RLV above the local horizontal", "deg"),
    Output(Real, "angular_momentum_m2_per_s", 0.0, "System angular momentum per unit mass h (held at the cut)",
           "m2/s"),
    Output(Real, "specific_energy_J_per_kg", 0.0,
           "System energy per unit mass incl. strain energy (held at the cut)", "J/kg"),
    Output(Real, "solar_distance_au", 0.0, "Earth-Sun distance at epoch_utc + t (ERFA epv00)", "AU"),
    Output(Boolean, "released", False, "The tether has been cut"),
    Output(Boolean, "entry_complete", False, "The RLV's entry flight has ended"),
)


@spacecosim_fmukit.full_fmu_state  # fmi2Get/SetFMUstate, (de)serialization: the whole slave, pickled
@spacecosim_fmukit.fast_getters  # one attrgetter per request, not ~0.4 µs a value
class SpacecosimTether(Fmi2Slave):
    """Tethered payload deployment from an RLV (Eq. 1 of the tether note), FMI 2.0 co-simulation."""

    author = "spacecosim"
    description = ("Payload deployment by an RLV using an elastic tether: Eq. (1), EA/EAED reel-out, release at "
                   "the forward-swing zero crossing, post-release flight of both bodies")

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        VARIABLES.declare(self)
        self._release_copied = False
        self._sim: TetherSimulation | None = TetherSimulation(TetherParameters())
        self._sun: SolarDistance | None = SolarDistance(self.epoch_utc)
        self._copy_outputs(0.0)

    # -- lifecycle -------------------------------------------------------------------------------------------
    def exit_initialization_mode(self) -> None:
        with VARIABLES.model_parameters(self):
            params = TetherParameters.from_mission_units(
                rlv_mass_kg=self.rlv_mass_kg, payload_mass_kg=self.payload_mass_kg,
                tether_length_km=self.tether_length_km, tether_density_kg_per_km=self.tether_density_kg_per_km,
                tether_stiffness_EA_N=self.tether_stiffness_EA_N, damping_ratio=self.damping_ratio,
                initial_tether_length_m=self.initial_tether_length_m, perigee_radius_km=self.perigee_radius_km,
                start_eccentricity=self.start_eccentricity,
                predeployment_true_anomaly_deg=self.predeployment_true_anomaly_deg, scheme=str(self.scheme).strip(),
                release_orbits=self.release_orbits, deployment_rate_per_s=self.deployment_rate_per_s,
                include_axial_velocity_at_release=bool(self.include_axial_velocity_at_release))
        rlv_flight = None
        if self.rlv_atmospheric_entry:
            # checked now, not hours of simulated time later at the cut
            with VARIABLES.model_parameters(self):
                vehicle = EntryVehicle(ballistic_coefficient_kg_per_m2=self.rlv_ballistic_coefficient_kg_per_m2,
                                       lift_to_drag=self.rlv_lift_to_drag, bank_angle_deg=self.rlv_bank_angle_deg,
                                       nose_radius_m=self.rlv_nose_radius_m)
            for name in ("entry_end_speed_m_per_s", "entry_end_altitude_km"):
                value = getattr(self, name)
                if not (math.isfinite(value) and value >= 0.0):
                    raise spacecosim_fmukit.ParameterError(name, value, "must be a finite value >= 0")
            # a partial, not a closure: it is part of the FMU state, which is pickled
            rlv_flight = partial(EntryFlight, vehicle=vehicle, end_speed_m_per_s=self.entry_end_speed_m_per_s,
                                 end_altitude_m=self.entry_end_altitude_km * 1e3, mu_m3_per_s2=params.mu_m3_per_s2,
                                 earth_radius_m=params.earth_radius_m)

        self._sun = SolarDistance(self.epoch_utc)
        self._sim = TetherSimulation(params, rlv_flight=rlv_flight)
        self._release_copied = False
        self._copy_outputs(0.0)

    def do_step(self, current_time: float, step_size: float) -> bool:
        t_end = current_time + step_size
        self._sim.advance(t_end)
        self._copy_outputs(t_end)
        return True

    # -- outputs ---------------------------------------------------------------------------------------------
    def _copy_outputs(self, t_s: float) -> None:
        sim = self._sim
        if not sim.released:
            (self.R_m, self.R_dot_m_per_s, self.theta_rad, self.theta_dot_rad_per_s, self.beta_rad,
             self.beta_dot_rad_per_s, self.eta_rad, self.eta_dot_rad_per_s, self.L_m,
             self.L_dot_m_per_s) = sim.state.tolist()
            self.L0_m = sim.unstretched_length_m
            self.angular_momentum_m2_per_s = sim.angular_momentum_m2_per_s()
            self.specific_energy_J_per_kg = sim.specific_energy_J_per_kg()
        elif not self._release_copied:
            self._copy_release()
        self.tension_N = sim.tension_N
        self.max_tension_N = sim.max_tension_N
        self.altitude_km = sim.centre_of_mass_altitude_m() * 1e-3
        rlv_alt, rlv_speed, rlv_fpa, payload_alt = sim.bodies()
        self.rlv_altitude_km = rlv_alt * 1e-3
        self.rlv_speed_m_per_s = rlv_speed
        self.rlv_flight_path_angle_deg = math.degrees(rlv_fpa)
        self.payload_altitude_km = payload_alt * 1e-3
        if sim.released:
            self.entry_complete = bool(sim.rlv.entry_complete)
        self.solar_distance_au = self._sun.au(t_s)

    def _copy_release(self) -> None:
        sim = self._sim
        rel = sim.release
        (self.R_m, self.R_dot_m_per_s, self.theta_rad, self.theta_dot_rad_per_s, self.beta_rad,
         self.beta_dot_rad_per_s, self.eta_rad, self.eta_dot_rad_per_s, self.L_m,
         self.L_dot_m_per_s) = rel.state.tolist()
        self.L0_m = rel.unstretched_length_m
        self.angular_momentum_m2_per_s = sim.angular_momentum_m2_per_s()
        self.specific_energy_J_per_kg = sim.specific_energy_J_per_kg()
        self.released = True
        self.release_time_orbits = rel.time_orbits
        self.tether_length_at_release_km = rel.tether_length_at_release_m * 1e-3
        self.delta_at_release = rel.delta
        self.rlv_perigee_altitude_km = rel.rlv_perigee_altitude_m * 1e-3
        self.payload_release_altitude_km = rel.payload_release_altitude_m * 1e-3
        self.payload_perigee_altitude_km = rel.payload_perigee_altitude_m * 1e-3
        self.payload_apogee_altitude_km = rel.payload_apogee_altitude_m * 1e-3
        self._release_copied = True
        self.log(f"tether cut at t = {rel.time_s:.3f} s ({rel.time_orbits:.4f} orbits): RLV perigee "
                 f"{self.rlv_perigee_altitude_km:.2f} km, payload at {self.payload_release_altitude_km:.2f} km")
