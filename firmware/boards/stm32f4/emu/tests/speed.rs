//! An idle board over emulated time: its heartbeats every 100 ms. The wall time it took is
//! printed, not asserted (speed is a benchmark's matter; the README gives the measured
//! figures): natively an idle second takes a fraction of a second.

mod common;

use common::*;

#[test]
fn an_idle_board_sends_a_heartbeat_every_100_ms() {
    let elf = board_elf("node0-1M");
    let started = std::time::Instant::now();
    let run = run_board(&elf, 1_000_000, vec![], ms(2000), None);
    let wall_s = started.elapsed().as_secs_f64();
    eprintln!("2 s of emulated time (idle board) in {wall_s:.3} s of wall time");
    assert_eq!(
        run.sent.iter().filter(|(_, f)| f.id == 0x700).count(),
        19,
        "heartbeats every 100 ms"
    );
}
