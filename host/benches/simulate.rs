//! In-process performance: the 5 s half-round run (default steps, sequential damper) and one
//! damper evaluation. Targets (issue 2): under 10 ms per run (500x real time), under 50 ns per
//! evaluation.

use std::hint::black_box;

use criterion::{criterion_main, Criterion};
use damper_firmware::{DamperCore, MotionSample, Strut};
use damper_host::config::{Config, DamperKind};
use damper_host::model::road::Scenario;
use damper_host::studies::half_car_run::simulate_half_car;

fn half_round_run(c: &mut Criterion) {
    let config = Config::default();
    c.bench_function("half-round 5 s, sequential, in-process", |b| {
        b.iter(|| {
            simulate_half_car(&config, Scenario::HalfRound, DamperKind::Sequential, 5.0)
                .map(|run| run.metrics.peak_heave_m)
        })
    });
}

fn damper_evaluation(c: &mut Criterion) {
    let config = Config::default().strut_config(DamperKind::Sequential, 19960.0);
    let strut = Strut::new(&config).expect("paper config is valid");
    c.bench_function("strut force, ideal valve", |b| {
        let mut dz = 0.0_f32;
        b.iter(|| {
            dz = if dz > 2.0 { -2.0 } else { dz + 0.001 };
            black_box(strut.evaluate_ideal(black_box(0.01), black_box(dz)))
        })
    });
    let mut core = DamperCore::new(&config, 1e-3).expect("paper config is valid");
    c.bench_function("damper core step", |b| {
        let mut dz = 0.0_f32;
        b.iter(|| {
            dz = if dz > 2.0 { -2.0 } else { dz + 0.001 };
            black_box(core.step(Some(MotionSample {
                relative_velocity_m_s: black_box(dz),
                relative_displacement_m: Some(0.01),
            })))
        })
    });
}

mod group {
    #![allow(missing_docs)]
    use super::{damper_evaluation, half_round_run};
    criterion::criterion_group!(benches, half_round_run, damper_evaluation);
}

criterion_main!(group::benches);
