"""FMI 2.0 co-simulation façade of the tether-deployment physics (``spacecosim_tether``).

A thin layer (docs/architecture.md): ``exit_initialization_mode`` builds a
:class:`spacecosim_tether.TetherSimulation` from the parameters (a non-physical value raises an error naming the
parameter); ``do_step`` advances it continuously to ``current_time + step_size`` (the physics integrates ahead
as far as its exact release rule needs and serves the communication point from dense output) and copies the
outputs. The release is an event: ``released`` turns True in the step that contains the cut, and the release
outputs are set once. After the cut the RLV flies :class:`spacecosim_tether.entry.EntryFlight` (gravity, drag,
lift) when ``rlv_atmospheric_entry`` is True, else a two-body orbit; the payload flies a two-body orbit.
"""

from __future__ import annotations

import math

import spacecosim_fmukit
from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real, String
from spacecosim_tether import TetherParameters, TetherSimulation
from spacecosim_tether.entry import EntryFlight, EntryVehicle
from spacecosim_tether.ephemeris import SolarDistance

_REAL_PARAMETERS = (
    ("rlv_mass_kg", 14000.0, "Mass of the RLV m1 [kg]"),
    ("payload_mass_kg", 4000.0, "Mass of the payload m2 [kg]"),
    ("tether_length_km", 62.2, "Final unstretched tether length L_max (Table 1 'tether length') [km]"),
    ("tether_density_kg_per_km", 1.0, "Tether linear density rho_t [kg/km]"),
    ("tether_stiffness_EA_N", 1e4, "Tether axial stiffness EA [N]"),
    ("damping_ratio", 0.0, "Axial damping ratio zeta of 2*zeta*sqrt(EA/(Me*L0))*(Ldot - L0dot) [1]"),
    ("initial_tether_length_m", 10.0, "Initial tether length L_t0 [m]"),
    ("perigee_radius_km", 6628.0, "Perigee radius of the starting orbit [km]"),
    ("start_eccentricity", 0.0356, "Eccentricity of the starting orbit [1]"),
    ("predeployment_true_anomaly_deg", 145.1, "True anomaly Psi0 at which reel-out starts [deg]"),
    ("release_orbits", 2.5, "Target release time: EA nearest forward crossing, EAED last before it [1]"),
    ("deployment_rate_per_s", 0.0, "Deployment rate C; 0 = the note's rule (0.0008, or 0.0007 from 100 km) [1/s]"),
    ("rlv_ballistic_coefficient_kg_per_m2", 350.0, "RLV ballistic coefficient m/(CD*A) for entry [kg/m2]"),
    ("rlv_lift_to_drag", 1.0, "RLV hypersonic lift-to-drag ratio for entry [1]"),
    ("rlv_bank_angle_deg", 70.0, "RLV constant bank angle during entry, 0 = lift up [deg]"),
    ("rlv_nose_radius_m", 0.6, "RLV nose radius (for stagnation heating downstream) [m]"),
    ("entry_end_speed_m_per_s", 1000.0, "Entry ends when the RLV speed falls below this [m/s]"),
    ("entry_end_altitude_km", 20.0, "Entry ends when the RLV altitude falls below this [km]"),
)

_STATES = (
    ("R_m", "Orbit radius R of the centre of mass S [m]"),
    ("R_dot_m_per_s", "Radial velocity dR/dt of S [m/s]"),
    ("theta_rad", "Argument of latitude theta of S [rad]"),
    ("theta_dot_rad_per_s", "Rate of theta [rad/s]"),
    ("beta_rad", "In-plane swing angle beta of the tether (positive forward) [rad]"),
    ("beta_dot_rad_per_s", "Rate of beta [rad/s]"),
    ("eta_rad", "Out-of-plane swing angle eta [rad]"),
    ("eta_dot_rad_per_s", "Rate of eta [rad/s]"),
    ("L_m", "Stretched distance L between the end bodies [m]"),
    ("L_dot_m_per_s", "Rate of L [m/s]"),
)

_REAL_OUTPUTS = (
    ("L0_m", "Unstretched deployed tether length L0 [m]"),
    ("tension_N", "Tension in the tether (0 when slack or cut) [N]"),
    ("altitude_km", "Altitude of the centre of mass (of m1 and m2 after the cut) [km]"),
    ("release_time_orbits", "Time of the cut in starting-orbit periods (0 before it) [1]"),
    ("tether_length_at_release_km", "Stretched tether length L at the cut [km]"),
    ("delta_at_release", "delta = beta_dot/n0 at the cut [1]"),
    ("rlv_perigee_altitude_km", "Perigee altitude of the RLV's orbit after the cut (Table 1 'RLV placed at') [km]"),
    ("payload_release_altitude_km", "Payload altitude at the cut (Table 1 'payload deployed at') [km]"),
    ("payload_perigee_altitude_km", "Perigee altitude of the payload's orbit after the cut [km]"),
    ("payload_apogee_altitude_km", "Apogee altitude of the payload's orbit after the cut [km]"),
    ("max_tension_N", "Largest tension since t = 0 (up to the cut) [N]"),
    ("rlv_altitude_km", "Altitude of the RLV [km]"),
    ("payload_altitude_km", "Altitude of the payload [km]"),
    ("rlv_speed_m_per_s", "Inertial speed of the RLV [m/s]"),
    ("rlv_flight_path_angle_deg", "Flight-path angle of the RLV above the local horizontal [deg]"),
    ("angular_momentum_m2_per_s", "System angular momentum per unit mass h (held at the cut) [m2/s]"),
    ("specific_energy_J_per_kg", "System energy per unit mass incl. strain energy (held at the cut) [J/kg]"),
    ("solar_distance_au", "Earth-Sun distance at epoch_utc + t (ERFA epv00) [AU]"),
)


@spacecosim_fmukit.fast_getters  # one attrgetter per request, not ~0.4 µs a value
class SpacecosimTether(Fmi2Slave):
    """Tethered payload deployment from an RLV (Eq. 1 of the tether note), FMI 2.0 co-simulation."""

    author = "spacecosim"
    description = ("Payload deployment by an RLV using an elastic tether: Eq. (1), EA/EAED reel-out, release at "
                   "the forward-swing zero crossing, post-release flight of both bodies")

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        fixed = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        for name, start, description in _REAL_PARAMETERS:
            setattr(self, name, start)
            self.register_variable(Real(name, description=description, **fixed))
        self.scheme = "EA"
        self.register_variable(String("scheme", description="Deployment scheme: EA (Eq. 14) or EAED (Eq. 15)",
                                      **fixed))
        self.epoch_utc = "2000-01-01T12:00:00Z"
        self.register_variable(String("epoch_utc", description="UTC date-time of simulation time 0 (ISO 8601)",
                                      **fixed))
        self.include_axial_velocity_at_release = False
        self.register_variable(Boolean("include_axial_velocity_at_release",
                                       description="Keep the dL/dt term of Eq. (2) at the cut (note: dropped)",
                                       **fixed))
        self.rlv_atmospheric_entry = True
        self.register_variable(Boolean("rlv_atmospheric_entry",
                                       description="After the cut the RLV flies with drag and lift (else two-body)",
                                       **fixed))
        # Start values of the outputs: the default case at t = 0 (release outputs 0 until the cut).
        for name, _ in _STATES + _REAL_OUTPUTS:
            setattr(self, name, 0.0)
        self.released = False
        self.entry_complete = False
        self._release_copied = False
        self._sim: TetherSimulation | None = TetherSimulation(TetherParameters())
        self._sun: SolarDistance | None = SolarDistance(self.epoch_utc)
        self._copy_outputs(0.0)
        exact = dict(causality=Fmi2Causality.output, initial=Fmi2Initial.exact)
        for name, description in _STATES + _REAL_OUTPUTS:
            self.register_variable(Real(name, description=description, **exact))
        discrete = dict(exact, variability=Fmi2Variability.discrete)
        self.register_variable(Boolean("released", description="The tether has been cut", **discrete))
        self.register_variable(Boolean("entry_complete", description="The RLV's entry flight has ended",
                                       **discrete))

    # -- lifecycle -------------------------------------------------------------------------------------------
    def exit_initialization_mode(self) -> None:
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
            try:  # checked now, not hours of simulated time later at the cut; named as the FMU names them
                vehicle = EntryVehicle(ballistic_coefficient_kg_per_m2=self.rlv_ballistic_coefficient_kg_per_m2,
                                       lift_to_drag=self.rlv_lift_to_drag, bank_angle_deg=self.rlv_bank_angle_deg,
                                       nose_radius_m=self.rlv_nose_radius_m)
            except ValueError as exc:
                raise ValueError(f"parameter rlv_{exc}") from None
            end_speed, end_altitude_m = self.entry_end_speed_m_per_s, self.entry_end_altitude_km * 1e3
            for name, value in (("entry_end_speed_m_per_s", end_speed), ("entry_end_altitude_km", end_altitude_m)):
                if not (math.isfinite(value) and value >= 0.0):
                    raise ValueError(f"parameter {name} must be a finite value >= 0, got {getattr(self, name)!r}")

            def rlv_flight(t0_s, position_m, velocity_m_per_s):
                return EntryFlight(t0_s, position_m, velocity_m_per_s, vehicle, end_speed, end_altitude_m,
                                   mu_m3_per_s2=params.mu_m3_per_s2, earth_radius_m=params.earth_radius_m)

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
