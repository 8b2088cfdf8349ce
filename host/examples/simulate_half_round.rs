//! The half-car over the paper's half-round obstacle, in-process, with each damper: prints
//! the peaks. Run with `cargo run --release -p damper-host --example simulate_half_round`.

use damper_host::config::{Config, DamperKind};
use damper_host::model::road::Scenario;
use damper_host::studies::half_car_run::simulate_half_car;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // The paper's tables; `Config::load` reads the same values from a TOML file.
    let config = Config::default();
    println!(
        "{:<12} {:>14} {:>16} {:>22}",
        "damper", "peak heave [m]", "peak pitch [rad]", "peak accel [m/s^2]"
    );
    for kind in [DamperKind::Constant, DamperKind::Sequential] {
        let run = simulate_half_car(&config, Scenario::HalfRound, kind, 5.0)?;
        let m = &run.metrics;
        println!(
            "{:<12} {:>14.4} {:>16.4} {:>22.3}",
            kind.name(),
            m.peak_heave_m,
            m.peak_pitch_rad,
            m.peak_heave_accel_m_s2
        );
    }
    Ok(())
}
