//! The emulator keeps up with real time: natively, an idle second of the board (1,000 ticks,
//! 10 heartbeats) takes a fraction of a second, so on SocketCAN, paced, it never lags.

mod common;

use common::*;

#[test]
fn an_idle_board_runs_faster_than_real_time() {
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
    assert!(wall_s < 2.0, "slower than real time: {wall_s:.3} s for 2 s");
}
