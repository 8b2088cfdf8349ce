//! Validation of the plants, the integrator and the coupling against closed-form results and
//! the paper's claims (issue 2, item 5).

use damper_firmware::DamperGeometry;
use damper_host::config::{Config, DamperKind};
use damper_host::coupling::integrator::{NoObserver, Observer, Simulator, StepSizes};
use damper_host::coupling::{
    DamperLink, DirectLink, LinearDamperLink, LinkError, StrutForce, StrutMotion,
};
use damper_host::model::road::{Obstacle, RoadInput, Scenario};
use damper_host::model::{gas_column_energy_j, HalfCar, OneDof, OneDofParams, Plant};
use damper_host::output::metrics::Metrics;
use damper_host::studies::half_car_run::{run_half_car, simulate_half_car};
use damper_host::studies::transmissibility::{
    linear_transmissibility, log_frequencies, one_dof_point, SteadyState, SweepDamper,
};
use nalgebra::SVector;

fn relative_difference(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-12)
}

/// Peak metrics compared by the convergence and coupling checks.
fn peaks(m: &Metrics) -> Vec<(&'static str, f64)> {
    let mut out = vec![
        ("peak heave", m.peak_heave_m),
        ("peak pitch", m.peak_pitch_rad),
        ("peak accel", m.peak_heave_accel_m_s2),
    ];
    for (strut, name) in m.struts.iter().zip(["front force", "rear force"]) {
        out.push((name, strut.peak_damper_force_n));
    }
    out
}

fn assert_peaks_within(reference: &Metrics, other: &Metrics, tolerance: f64, what: &str) {
    for ((name, a), (_, b)) in peaks(reference).into_iter().zip(peaks(other)) {
        let diff = relative_difference(b, a);
        assert!(
            diff < tolerance,
            "{what}: {name} differs by {:.3} % ({a} vs {b})",
            diff * 100.0
        );
    }
}

#[test]
fn linear_viscous_one_dof_matches_analytic_transmissibility() {
    let config = Config::default();
    let params = OneDofParams::PAPER;
    let xi = 0.7;
    let damping = 2.0 * xi * (params.mass_kg * params.spring_n_per_m).sqrt();
    let wn = params.natural_frequency_rad_s();
    for f in log_frequencies(0.1, 10.0, 13) {
        let point = one_dof_point(
            &config,
            SweepDamper::Linear {
                damping_n_s_per_m: damping,
            },
            f,
            SVector::zeros(),
            &SteadyState::default(),
        )
        .unwrap();
        let simulated = point
            .outcome
            .transmissibility()
            .expect("linear system is periodic");
        let analytic = linear_transmissibility(2.0 * std::f64::consts::PI * f / wn, xi);
        let diff = relative_difference(simulated, analytic);
        assert!(
            diff < 0.005,
            "{f:.3} Hz: {simulated} vs {analytic} ({:.3} %)",
            diff * 100.0
        );
    }
}

/// Total mechanical energy of the 1-DOF system, including the gas column.
struct EnergyMonitor {
    plant: OneDof,
    geometry: DamperGeometry,
    last_j: Option<f64>,
    worst_increase_j: f64,
}

impl Observer<1> for EnergyMonitor {
    fn substep(
        &mut self,
        _t: f64,
        body: &damper_host::model::BodyMotion,
        motions: &[StrutMotion; 1],
        _f: &[f64; 1],
    ) {
        let z = motions[0].relative_displacement_m;
        let v = motions[0].relative_velocity_m_s;
        let state = SVector::<f64, 2>::new(body.heave_m, v);
        let energy =
            self.plant.mechanical_energy_j(0.0, &state) + gas_column_energy_j(&self.geometry, z);
        if let Some(last) = self.last_j {
            self.worst_increase_j = self.worst_increase_j.max(energy - last);
        }
        self.last_j = Some(energy);
    }
}

#[test]
fn free_decay_never_gains_energy() {
    let config = Config::default();
    for kind in [DamperKind::Constant, DamperKind::Sequential] {
        let plant = OneDof::harmonic(config.one_dof, 0.0, 0.0);
        let strut = config.strut_config(kind, config.one_dof.spring_n_per_m);
        let link = DirectLink::new(&[strut], 1e-3).unwrap();
        let start = SVector::<f64, 2>::new(0.1, 0.0);
        let mut monitor = EnergyMonitor {
            plant: plant.clone(),
            geometry: config.damper,
            last_j: None,
            worst_increase_j: 0.0,
        };
        let initial =
            plant.mechanical_energy_j(0.0, &start) + gas_column_energy_j(&config.damper, 0.1);
        let mut sim = Simulator::new(&plant, link, start, StepSizes::DEFAULT);
        sim.run_until(10.0, &mut monitor).unwrap();
        assert!(
            monitor.worst_increase_j <= 1e-9 * initial,
            "{kind:?}: energy rose by {} J (of {initial} J)",
            monitor.worst_increase_j
        );
        assert!(
            monitor.last_j.unwrap() < 0.5 * initial,
            "{kind:?}: the damper dissipates"
        );
    }
}

#[test]
fn rk4_error_falls_sixteenfold_when_the_step_halves() {
    // Free vibration of a linear damped 1-DOF system: x(t) has a closed form.
    let params = OneDofParams::PAPER;
    let damping = 100.0;
    let plant = OneDof::harmonic(params, 0.0, 0.0);
    let exact = |t: f64| {
        let wn = params.natural_frequency_rad_s();
        let zeta = damping / (2.0 * (params.mass_kg * params.spring_n_per_m).sqrt());
        let wd = wn * (1.0 - zeta * zeta).sqrt();
        let x0 = 0.05;
        (-zeta * wn * t).exp() * x0 * ((wd * t).cos() + zeta * wn / wd * (wd * t).sin())
    };
    let error = |h: f64| {
        let steps = StepSizes {
            exchange_period_s: h,
            substeps_per_exchange: 1,
        };
        let link = LinearDamperLink {
            damping_n_s_per_m: damping,
        };
        let mut sim =
            Simulator::<_, _, 2, 1>::new(&plant, link, SVector::<f64, 2>::new(0.05, 0.0), steps);
        sim.run_until(1.0, &mut NoObserver).unwrap();
        (sim.state()[0] - exact(sim.time_s())).abs()
    };
    let ratio = error(4e-3) / error(2e-3);
    assert!((13.0..19.0).contains(&ratio), "error ratio {ratio}");
}

fn one_dof_transmissibility(kind: DamperKind, frequency_hz: f64) -> f64 {
    one_dof_point(
        &Config::default(),
        SweepDamper::Strut(kind),
        frequency_hz,
        SVector::zeros(),
        &SteadyState::default(),
    )
    .unwrap()
    .outcome
    .transmissibility()
    .unwrap_or_else(|| panic!("{kind:?} at {frequency_hz} Hz has no periodic state"))
}

#[test]
fn sequential_equals_constant_well_below_resonance() {
    for f in [0.1, 0.2, 0.4] {
        let constant = one_dof_transmissibility(DamperKind::Constant, f);
        let sequential = one_dof_transmissibility(DamperKind::Sequential, f);
        assert!(
            relative_difference(sequential, constant) < 0.01,
            "{f} Hz: sequential {sequential} vs constant {constant}"
        );
    }
}

#[test]
fn sequential_transmits_less_above_twice_resonance() {
    let resonance_hz = OneDofParams::PAPER.natural_frequency_rad_s() / (2.0 * std::f64::consts::PI);
    for ratio in [2.0, 3.0, 5.0] {
        let f = ratio * resonance_hz;
        let constant = one_dof_transmissibility(DamperKind::Constant, f);
        let sequential = one_dof_transmissibility(DamperKind::Sequential, f);
        assert!(
            sequential < constant,
            "{f:.2} Hz: sequential {sequential} >= constant {constant}"
        );
    }
}

#[test]
fn applied_orifice_force_never_exceeds_the_cap() {
    let config = Config::default();
    let [front, rear] = config.half_car_struts(DamperKind::Sequential);
    let alpha = f64::from(config.damper.effective_area_m2());
    for scenario in Scenario::ALL {
        let run = simulate_half_car(&config, scenario, DamperKind::Sequential, 3.0).unwrap();
        for (strut, cap_pa) in run.metrics.struts.iter().zip([front, rear]) {
            // F_D = F_d + F_a; the gas column adds well under 100 N over these strokes.
            let cap = alpha * f64::from(cap_pa.relief_pressure_pa);
            assert!(
                strut.peak_damper_force_n <= cap + 100.0,
                "{scenario:?} {}: {} N > cap {cap} N",
                strut.name,
                strut.peak_damper_force_n
            );
        }
    }
}

#[test]
fn half_car_at_rest_on_a_flat_road_stays_at_rest() {
    let config = Config::default();
    let plant = HalfCar::new(
        config.half_car,
        RoadInput::Obstacle {
            obstacle: Obstacle::Flat,
            speed_m_s: 11.11,
            initial_distance_m: 0.0,
            wheelbase_m: config.half_car.wheelbase_m(),
        },
    );
    for kind in [DamperKind::Constant, DamperKind::Sequential] {
        let link = DirectLink::new(&config.half_car_struts(kind), 1e-3).unwrap();
        let mut sim = Simulator::new(&plant, link, SVector::zeros(), StepSizes::DEFAULT);
        sim.run_until(2.0, &mut NoObserver).unwrap();
        assert_eq!(sim.state(), &SVector::<f64, 8>::zeros(), "{kind:?}");
    }
}

#[test]
fn front_only_input_pitches_the_body_nose_up() {
    let config = Config::default();
    // Before the rear wheel reaches the obstacle only the front is excited.
    let rear_arrival_s =
        (config.road.initial_distance_m + config.half_car.wheelbase_m()) / config.road.speed_m_s;
    let run = simulate_half_car(
        &config,
        Scenario::HalfRound,
        DamperKind::Constant,
        rear_arrival_s,
    )
    .unwrap();
    let first = run
        .trace
        .rows()
        .iter()
        .find(|r| r.body.pitch_rad.abs() > 1e-4)
        .expect("the body pitches");
    assert!(
        first.body.pitch_rad > 0.0,
        "pitch {} at {} s",
        first.body.pitch_rad,
        first.time_s
    );
}

#[test]
fn default_steps_are_converged_for_every_input_and_damper() {
    for scenario in Scenario::ALL {
        for kind in [DamperKind::Constant, DamperKind::Sequential] {
            let config = Config::default();
            let reference = simulate_half_car(&config, scenario, kind, 3.0).unwrap();
            let mut finer_rk4 = config;
            finer_rk4.numerics.substeps_per_exchange *= 2;
            let run = simulate_half_car(&finer_rk4, scenario, kind, 3.0).unwrap();
            assert_peaks_within(
                &reference.metrics,
                &run.metrics,
                0.005,
                &format!("{scenario:?} {kind:?} RK4 step halved"),
            );
            let mut finer_exchange = config;
            finer_exchange.numerics.exchange_period_s /= 2.0;
            let run = simulate_half_car(&finer_exchange, scenario, kind, 3.0).unwrap();
            assert_peaks_within(
                &reference.metrics,
                &run.metrics,
                0.005,
                &format!("{scenario:?} {kind:?} exchange period halved"),
            );
        }
    }
}

/// What the README claims for the 1 kHz coupling against a 20 kHz reference, on every peak
/// of every input over 3 s (measured worst: constant orifice 0.107 %, the heave over the
/// half-round; sequential 1.044 %, the pitch over the half-round, where the valve state is
/// sampled at 1 kHz).
const COUPLING_TOLERANCE_CONSTANT: f64 = 0.0011;
const COUPLING_TOLERANCE_SEQUENTIAL: f64 = 0.011;

#[test]
fn sampled_coupling_at_1_khz_is_within_0_11_and_1_1_percent_of_20_khz() {
    for scenario in Scenario::ALL {
        for (kind, tolerance) in [
            (DamperKind::Constant, COUPLING_TOLERANCE_CONSTANT),
            (DamperKind::Sequential, COUPLING_TOLERANCE_SEQUENTIAL),
        ] {
            let config = Config::default();
            let run = simulate_half_car(&config, scenario, kind, 3.0).unwrap();
            let mut fine = config;
            fine.numerics.exchange_period_s = 5e-5;
            fine.numerics.substeps_per_exchange = 1;
            let reference = simulate_half_car(&fine, scenario, kind, 3.0).unwrap();
            assert_peaks_within(
                &reference.metrics,
                &run.metrics,
                tolerance,
                &format!("{scenario:?} {kind:?}"),
            );
        }
    }
}

/// Drops the slope: the force is held constant over the period (zero-order hold).
struct ZeroOrderHold<L>(L);

impl<L: DamperLink<2>> DamperLink<2> for ZeroOrderHold<L> {
    fn exchange(
        &mut self,
        step: u64,
        motions: &[StrutMotion; 2],
    ) -> Result<[StrutForce; 2], LinkError> {
        Ok(self.0.exchange(step, motions)?.map(|f| StrutForce {
            slope_n_s_per_m: 0.0,
            ..f
        }))
    }
}

#[test]
fn the_slope_makes_the_sampled_coupling_more_accurate_than_a_held_force() {
    // Why the node reports dF/d(dZ): against a 20 kHz reference, the 1 kHz coupling with the
    // slope tracks the constant-orifice damper closer than a force held over the period.
    for scenario in Scenario::ALL {
        let config = Config::default();
        let mut fine = config;
        fine.numerics.exchange_period_s = 5e-5;
        fine.numerics.substeps_per_exchange = 1;
        let reference = simulate_half_car(&fine, scenario, DamperKind::Constant, 2.0).unwrap();
        let sloped = simulate_half_car(&config, scenario, DamperKind::Constant, 2.0).unwrap();
        let link = DirectLink::new(&config.half_car_struts(DamperKind::Constant), 1e-3).unwrap();
        let (held, _) = run_half_car(&config, scenario, ZeroOrderHold(link), 2.0).unwrap();
        let worst = |m: &Metrics| {
            peaks(&reference.metrics)
                .into_iter()
                .zip(peaks(m))
                .map(|((_, a), (_, b))| relative_difference(b, a))
                .fold(0.0, f64::max)
        };
        let (sloped_error, held_error) = (worst(&sloped.metrics), worst(&held.metrics));
        eprintln!(
            "{scenario:?}: worst peak error sloped {:.3} %, held {:.3} %",
            sloped_error * 100.0,
            held_error * 100.0
        );
        assert!(
            sloped_error < held_error,
            "{scenario:?}: sloped {sloped_error}, held {held_error}"
        );
    }
}

#[test]
fn half_car_plant_is_the_corrected_equations() {
    // One spring deflection at a time, the accelerations follow docs/design.md §3.3 by hand.
    let p = Config::default().half_car;
    let plant = HalfCar::new(
        p,
        RoadInput::Obstacle {
            obstacle: Obstacle::Flat,
            speed_m_s: 1.0,
            initial_distance_m: 0.0,
            wheelbase_m: p.wheelbase_m(),
        },
    );
    let mut x = SVector::<f64, 8>::zeros();
    x[2] = 0.01; // front wheel up 1 cm: Z_f = -0.01
    let motions = plant.strut_motions(0.0, &x);
    let dx = plant.derivative(0.0, &x, &motions, &[0.0, 0.0]);
    let front = p.front_spring_n_per_m * -0.01;
    assert!((dx[4] - (-front / p.sprung_mass_kg)).abs() < 1e-12);
    assert!((dx[5] - (-p.cg_to_front_axle_m * front / p.pitch_inertia_kg_m2)).abs() < 1e-12);
    assert!(
        (dx[6] - (front - p.front_tyre_n_per_m * 0.01) / p.front_unsprung_mass_kg).abs() < 1e-12
    );
    assert!(dx[5] > 0.0, "a compressed front spring pitches the nose up");
}
