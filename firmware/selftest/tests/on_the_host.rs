//! The shared behaviour checks of `damper_selftest` on the host. Prints one
//! `selftest <name> <digest>` line per check, which `firmware/qemu/run` compares with the
//! same checks on the emulated Cortex-M4.

use damper_selftest::CHECKS;

#[test]
fn every_check_passes_on_the_host() {
    let mut failed = Vec::new();
    for (name, check) in CHECKS {
        let outcome = check();
        println!("selftest {name} {:08x}", outcome.digest);
        if !outcome.passed {
            failed.push(name);
        }
    }
    assert!(failed.is_empty(), "failed: {failed:?}");
}
