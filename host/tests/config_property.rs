//! Random parameter files, valid and invalid, through validation and the first 0.2 s of a
//! run: never a panic; either a clear error or a result whose every number is finite.

use damper_host::config::{Config, DamperKind};
use damper_host::model::road::Scenario;
use damper_host::studies::half_car_run::simulate_half_car;
use proptest::prelude::*;
use std::sync::atomic::{AtomicUsize, Ordering};
use toml::Value;

/// Cases refused by validation and cases run, across the property's cases.
static REFUSED: AtomicUsize = AtomicUsize::new(0);
static RAN: AtomicUsize = AtomicUsize::new(0);

/// Values a hostile or careless file might hold.
const EXTREMES: [f64; 10] = [
    0.0,
    -1.0,
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    1e-300,
    1e300,
    1e40,
    -1e-9,
    4e9,
];

/// How one numeric value of the defaults is replaced.
#[derive(Debug, Clone)]
enum Edit {
    Keep,
    Scale(f64),
    Extreme(usize),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        6 => Just(Edit::Keep),
        3 => (0.2f64..5.0).prop_map(Edit::Scale),
        1 => (0..EXTREMES.len()).prop_map(Edit::Extreme),
    ]
}

/// Applies `edits`, one per numeric value in document order, to `value`.
fn apply(value: &mut Value, edits: &mut std::slice::Iter<'_, Edit>) {
    match value {
        Value::Table(table) => table.iter_mut().for_each(|(_, v)| apply(v, edits)),
        Value::Float(_) | Value::Integer(_) => {
            let old = match value {
                Value::Float(f) => *f,
                Value::Integer(i) => *i as f64,
                _ => return,
            };
            let new = match edits.next() {
                None | Some(Edit::Keep) => return,
                Some(Edit::Scale(k)) => old * k,
                Some(Edit::Extreme(i)) => EXTREMES[*i],
            };
            *value = match value {
                Value::Integer(_) if new.is_finite() && new.abs() < 9e18 => {
                    Value::Integer(new as i64)
                }
                _ => Value::Float(new),
            };
        }
        _ => {}
    }
}

/// The defaults with the edits applied, as TOML text.
fn edited_defaults(edits: &[Edit]) -> String {
    let mut doc: Value = toml::from_str(&Config::defaults_toml()).expect("defaults are TOML");
    apply(&mut doc, &mut edits.iter());
    toml::to_string(&doc).expect("TOML out")
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    #[test]
    fn any_file_is_an_error_or_a_finite_run(
        scaled_only in any::<bool>(),
        edits in prop::collection::vec(edit(), 64),
    ) {
        // Half the cases only scale values (mostly valid files, so that runs are exercised),
        // half also put extremes in (mostly refused).
        let edits: Vec<Edit> = edits
            .into_iter()
            .map(|e| match e {
                Edit::Extreme(_) if scaled_only => Edit::Keep,
                e => e,
            })
            .collect();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("random.toml");
        std::fs::write(&path, edited_defaults(&edits)).unwrap();
        let config = match Config::load(&path) {
            Ok(config) => config,
            Err(e) => {
                // Refused: with one line naming the file.
                let text = e.to_string();
                prop_assert!(text.starts_with("config ") && !text.contains('\n'), "{text}");
                REFUSED.fetch_add(1, Ordering::Relaxed);
                return Ok(());
            }
        };
        RAN.fetch_add(1, Ordering::Relaxed);
        for kind in [DamperKind::Constant, DamperKind::Sequential] {
            let Ok(run) = simulate_half_car(&config, Scenario::HalfRound, kind, 0.2) else {
                continue; // stopped with an error (unstable, bottomed out): fine
            };
            let m = &run.metrics;
            for (name, value) in [
                ("peak_heave_m", m.peak_heave_m),
                ("peak_pitch_rad", m.peak_pitch_rad),
                ("peak_heave_accel_m_s2", m.peak_heave_accel_m_s2),
                ("rms_heave_accel_m_s2", m.rms_heave_accel_m_s2),
            ] {
                prop_assert!(value.is_finite(), "{name} = {value} for {kind:?}");
            }
            for row in run.trace.rows() {
                let values = [row.time_s, row.body.heave_m, row.body.pitch_rad, row.body.heave_accel_m_s2]
                    .into_iter()
                    .chain(row.damper_forces_n)
                    .chain(row.motions.iter().flat_map(|m| [m.relative_displacement_m, m.relative_velocity_m_s]));
                for v in values {
                    prop_assert!(v.is_finite(), "non-finite {v} in a row at t = {} s", row.time_s);
                }
            }
        }
    }
}

/// Both outcomes are exercised: runs the property once more and checks the counts (of this
/// run, and of the property test's own if it ran alongside).
#[test]
fn the_property_exercises_both_refusals_and_runs() {
    any_file_is_an_error_or_a_finite_run();
    let (refused, ran) = (REFUSED.load(Ordering::Relaxed), RAN.load(Ordering::Relaxed));
    println!("{refused} files refused, {ran} run");
    assert!(refused >= 10 && ran >= 10, "{refused} refused, {ran} run");
}
