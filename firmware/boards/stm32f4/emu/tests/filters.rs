//! The board's acceptance filter in the bxCAN model: frames on ids node 0 does not own never
//! reach its FIFO, whatever else the bus carries; and the board's response time.

mod common;

use common::*;
use stm32f4_emu::bxcan::Frame;
use stm32f4_emu::machine::Outcome;

/// Every standard id but node 0's Motion (0x100), parameter request (0x600) and XCP command
/// (0x200; `xcp.rs` has its session).
fn foreign_ids() -> impl Iterator<Item = u16> {
    (0..0x800u16).filter(|id| ![0x100, 0x600, 0x200].contains(id))
}

fn with_foreign_frames(variant: &str) -> Run {
    let mut incoming = motion_schedule(5, 200);
    // Between the exchanges, every foreign id once (node 1's Motion among them), 2 us apart.
    let start = incoming[20].0 + ms(1) / 4;
    for (i, id) in foreign_ids().enumerate() {
        incoming.push((
            start + ms(100) * (i as u64 / 300) + 336 * (i as u64 % 300),
            Frame::standard(id, &[0xa5; 8]),
        ));
    }
    incoming.sort_by_key(|(at, _)| *at);
    let end = incoming.last().map_or(0, |(at, _)| *at) + ms(2);
    run_board(&board_elf(variant), 1_000_000, incoming, end, None)
}

#[test]
fn foreign_ids_never_reach_the_fifo() {
    let run = with_foreign_frames("node0-1M");
    assert_eq!(run.outcome, Outcome::Stopped);
    let stats = run.log.stats();
    eprintln!("filters: {stats}");
    assert_eq!(stats["bus_frames"], 200 + foreign_ids().count());
    assert_eq!(stats["passed_filters"], 200);
    assert_eq!(stats["foreign_passed"], 0);
    let motions = motion_schedule(5, 200)
        .iter()
        .filter(|(_, f)| f.id == 0x100)
        .count();
    assert_eq!(stats["force_frames_sent"], motions);
}

#[test]
fn response_time_and_cycles_per_exchange_are_measured_per_exchange() {
    let run = run_board(
        &board_elf("node0-1M"),
        1_000_000,
        motion_schedule(5, 1010),
        ms(5 + 1012),
        None,
    );
    let stats = run.log.stats();
    eprintln!(
        "response: {} cycles per exchange: {}",
        stats["response_cycles"], stats["cycles_per_exchange"]
    );
    let response = &stats["response_cycles"];
    assert_eq!(response["count"], 1000);
    let (p50, max) = (
        response["p50"].as_u64().unwrap(),
        response["max"].as_u64().unwrap(),
    );
    // The node core's own budget is 1,500 instructions per exchange (firmware/qemu).
    assert!(p50 > 200 && max < 1_500, "p50 {p50} max {max}");
    assert_eq!(stats["cycles_per_exchange"]["count"], 1000);
}
