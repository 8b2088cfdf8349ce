//! Sweeps the sequential damper's tuning factor tf over the half-round obstacle and prints a
//! small table: the relief pressure it gives and the ride it makes. Run with
//! `cargo run --release -p damper-host --example sweep_tf`.

use damper_host::config::{Config, DamperKind, ReliefSetting};
use damper_host::model::road::Scenario;
use damper_host::studies::half_car_run::simulate_half_car;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let file = Config::default();
    println!(
        "{:>5} {:>16} {:>14} {:>22}",
        "tf", "P12_0 front [Pa]", "peak heave [m]", "W_k RMS accel [m/s^2]"
    );
    for tf in [0.5, 0.75, 1.0, 1.5, 2.0] {
        // The same rule as `--tf` on the command line: the tuning factor decides (P12)_0.
        let config = file.with_relief(ReliefSetting::TuningFactor(tf));
        let pressure_pa = config.relief_pressure_pa(config.half_car.front_spring_n_per_m);
        let run = simulate_half_car(&config, Scenario::HalfRound, DamperKind::Sequential, 5.0)?;
        println!(
            "{tf:>5} {pressure_pa:>16.4e} {:>14.4} {:>22.4}",
            run.metrics.peak_heave_m, run.metrics.wk_rms_heave_accel_m_s2
        );
    }
    Ok(())
}
