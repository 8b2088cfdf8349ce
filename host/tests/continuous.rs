//! The continuous coupling (adaptive Tsitouras 5(4), events, corners) against the sampled one,
//! against itself at a tight tolerance, and on the inputs it must refuse or stop on.

use damper_host::cancel::{CancelToken, Interruption};
use damper_host::config::{Config, Coupling, DamperKind};
use damper_host::coupling::continuous::ContinuousSettings;
use damper_host::coupling::integrator::SimError;
use damper_host::model::road::Scenario;
use damper_host::model::{HalfCar, Plant};
use damper_host::output::metrics::Metrics;
use damper_host::output::trace::Trace;
use damper_host::studies::half_car_run::{continuous_half_car, simulate_half_car, RunError};

const KINDS: [DamperKind; 2] = [DamperKind::Constant, DamperKind::Sequential];

fn continuous(relative_tolerance: f64) -> Config {
    let mut config = Config::default();
    config.numerics.coupling = Some(Coupling::Continuous);
    config.numerics.relative_tolerance = relative_tolerance;
    config
}

/// Every peak metrics.json reports, in the order of [`TIGHT_REFERENCE`]: heave, pitch, C.G.
/// acceleration, then per strut |F_D| and |dZ|.
fn peaks(m: &Metrics) -> Vec<f64> {
    let mut peaks = vec![m.peak_heave_m, m.peak_pitch_rad, m.peak_heave_accel_m_s2];
    for strut in &m.struts {
        peaks.extend([strut.peak_damper_force_n, strut.peak_relative_velocity_m_s]);
    }
    peaks
}

fn worst_difference(a: &Metrics, b: &Metrics) -> f64 {
    relative_differences(&peaks(a), &peaks(b)).fold(0.0, f64::max)
}

fn relative_differences<'a>(a: &'a [f64], b: &'a [f64]) -> impl Iterator<Item = f64> + 'a {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs() / y.abs())
}

/// The seven peaks of each paper case (5 s) from an independent solution of the same
/// continuous equations: `bench/scipy_continuous.py` (SciPy DOP853 at rtol 1e-12, atol 1e-14,
/// piecewise between the road corners, every peak refined on the dense output: its `peaks`).
/// Order: heave [m], pitch [rad], C.G. acceleration [m/s^2], front |F_D| [N],
/// front |dZ| [m/s], rear |F_D|, rear |dZ|.
const TIGHT_REFERENCE: [(Scenario, DamperKind, [f64; 7]); 6] = [
    (
        Scenario::HalfRound,
        DamperKind::Constant,
        [
            5.163990969e-02,
            2.499716013e-02,
            8.037414216e+01,
            1.991822456e+04,
            1.463596227e+00,
            1.834641363e+04,
            1.404683017e+00,
        ],
    ),
    (
        Scenario::HalfRound,
        DamperKind::Sequential,
        [
            2.576252213e-02,
            1.690601683e-02,
            3.191290175e+01,
            1.259067155e+03,
            1.321580691e+01,
            1.114372493e+03,
            1.361966590e+01,
        ],
    ),
    (
        Scenario::SineBump,
        DamperKind::Constant,
        [
            1.015171384e-01,
            5.100432621e-02,
            1.029358664e+02,
            2.367257921e+04,
            1.595825334e+00,
            2.229533652e+04,
            1.548567833e+00,
        ],
    ),
    (
        Scenario::SineBump,
        DamperKind::Sequential,
        [
            5.395232236e-02,
            3.888660321e-02,
            3.566771705e+01,
            1.267976892e+03,
            1.398358729e+01,
            1.126496217e+03,
            1.436570499e+01,
        ],
    ),
    (
        Scenario::Ramp,
        DamperKind::Constant,
        [
            2.075791613e-01,
            7.504832211e-02,
            8.125898742e+01,
            2.004586775e+04,
            1.468277804e+00,
            1.670624991e+04,
            1.340306481e+00,
        ],
    ),
    (
        Scenario::Ramp,
        DamperKind::Sequential,
        [
            2.206619756e-01,
            8.994289468e-02,
            2.322226175e+01,
            1.275124259e+03,
            9.186120807e+00,
            1.128650445e+03,
            9.779041183e+00,
        ],
    ),
];

/// At the default tolerance every one of the 42 peaks of the six cases is within 0.05 % of
/// the independent tight solution: the strut peaks too, read off the interpolant (at the
/// steps' ends alone the front |dZ| over the half-round was 1.6 % low).
#[test]
fn every_peak_is_within_the_default_tolerance_of_an_independent_tight_solution() {
    for (scenario, kind, reference) in TIGHT_REFERENCE {
        let config = continuous(ContinuousSettings::DEFAULT_RELATIVE_TOLERANCE);
        let run = simulate_half_car(&config, scenario, kind, 5.0).unwrap();
        let ours = peaks(&run.metrics);
        for (index, difference) in relative_differences(&ours, &reference).enumerate() {
            assert!(
                difference < 5e-4,
                "{scenario:?} {kind:?}: peak {index} is {} against {} ({:.4} %)",
                ours[index],
                reference[index],
                difference * 100.0
            );
        }
    }
}

/// The sampled coupling is within ~1 % of the continuous equations (docs/physics-and-results.md):
/// the two couplings of the same damper law agree to that, in all six cases.
#[test]
fn the_two_couplings_agree_to_the_sampled_couplings_error() {
    let sampled = Config::default();
    for scenario in Scenario::ALL {
        for kind in KINDS {
            let a = simulate_half_car(&continuous(1e-5), scenario, kind, 5.0).unwrap();
            let b = simulate_half_car(&sampled, scenario, kind, 5.0).unwrap();
            let worst = worst_difference(&b.metrics, &a.metrics);
            assert!(worst < 0.015, "{scenario:?} {kind:?}: {worst}");
        }
    }
}

/// Tightening the tolerance converges: against a run at 1e-9, the error at 1e-6 is below
/// 5e-5 (a tenth of the 0.05 % the default tolerance is chosen for) and below the error at
/// 1e-3, in all six cases.
#[test]
fn tightening_the_tolerance_converges_on_every_case() {
    for scenario in Scenario::ALL {
        for kind in KINDS {
            let run = |rtol| simulate_half_car(&continuous(rtol), scenario, kind, 5.0).unwrap();
            let reference = run(1e-9).metrics;
            let loose = worst_difference(&run(1e-3).metrics, &reference);
            let tight = worst_difference(&run(1e-6).metrics, &reference);
            assert!(tight < 5e-5, "{scenario:?} {kind:?}: {tight} at 1e-6");
            assert!(tight < loose, "{scenario:?} {kind:?}: {tight} !< {loose}");
        }
    }
}

/// Located events keep the orifice force at the relief cap: on every recorded row the force
/// less its gas part stays within alpha (P12)_0 (to the f32 law's rounding), and the valve was
/// open on some rows.
#[test]
fn located_valve_events_keep_the_force_at_the_cap() {
    let config = continuous(1e-5);
    let struts = config.half_car_struts(DamperKind::Sequential);
    let laws = struts.map(|s| damper_firmware::Strut::new(&s).unwrap());
    let trace = Trace::new(HalfCar::STRUT_NAMES);
    let never = CancelToken::new();
    let (partial, stats) = continuous_half_car(
        &config,
        Scenario::HalfRound,
        DamperKind::Sequential,
        2.0,
        Some(trace),
        &never,
    )
    .unwrap();
    assert!(partial.error.is_none());
    assert!(stats.valve_events > 0);
    let mut open_rows = 0;
    for row in partial.run.trace.rows() {
        for ((law, motion), (force, status)) in laws
            .iter()
            .zip(&row.motions)
            .zip(row.damper_forces_n.iter().zip(&row.status))
        {
            let (gas, _) = law.gas_force_n(motion.relative_displacement_m as f32);
            let orifice = force - f64::from(gas);
            let cap = f64::from(law.force_cap_n());
            assert!(
                orifice.abs() <= cap * (1.0 + 1e-5),
                "{orifice} > {cap} at {}",
                row.time_s
            );
            open_rows += usize::from(status.relief_open);
        }
    }
    assert!(open_rows > 10, "{open_rows} rows with an open valve");
}

#[test]
fn a_valve_time_constant_is_refused_with_the_coupling_that_models_it() {
    let mut config = continuous(1e-5);
    config.relief.valve_time_constant_s = 0.005;
    let error = simulate_half_car(&config, Scenario::Ramp, DamperKind::Sequential, 1.0)
        .unwrap_err()
        .to_string();
    assert!(error.contains("sampled-data coupling"), "{error}");
    assert_eq!(config.design_study_coupling(), Coupling::Continuous);
    config.numerics.coupling = None;
    assert_eq!(config.design_study_coupling(), Coupling::Sampled);
}

/// A small, soft gas column bottoms out on the ramp: the run stops at the located event, as
/// the sampled run does, near the same time.
#[test]
fn bottoming_out_stops_the_run_at_the_located_event() {
    let mut small_gas = continuous(1e-5);
    small_gas.damper.gas_volume_m3 = 1.5e-6;
    small_gas.damper.gas_pressure_pa = 1.0e3;
    let stopped = |config: &Config| match simulate_half_car(
        config,
        Scenario::Ramp,
        DamperKind::Constant,
        2.0,
    ) {
        Err(RunError::Simulation(SimError::BottomedOut { time_s, .. })) => time_s,
        other => panic!("expected bottoming out, got {other:?}"),
    };
    let continuous_s = stopped(&small_gas);
    small_gas.numerics.coupling = Some(Coupling::Sampled);
    let sampled_s = stopped(&small_gas);
    assert!(
        (continuous_s - sampled_s).abs() < 2e-3,
        "{continuous_s} vs {sampled_s}"
    );
}

#[test]
fn a_cancelled_run_stops_with_what_it_recorded() {
    let cancel = CancelToken::new();
    cancel.cancel(Interruption::by_signal(15));
    let (partial, _) = continuous_half_car(
        &continuous(1e-5),
        Scenario::SineBump,
        DamperKind::Sequential,
        5.0,
        None,
        &cancel,
    )
    .unwrap();
    assert!(matches!(partial.error, Some(SimError::Interrupted { .. })));
}
