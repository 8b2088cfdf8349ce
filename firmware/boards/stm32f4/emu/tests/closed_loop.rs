//! The board ELF in the closed loop, on the in-memory bus: its answers to the host's recorded
//! frames equal the loopback node's, byte for byte.

mod common;

use common::*;
use stm32f4_emu::clock::Cycles;
use stm32f4_emu::machine::Outcome;

const MOTION: u32 = 0x100;
const PARAM_REQUEST: u32 = 0x600;
const FORCE: u32 = 0x180;
const PARAM_ACK: u32 = 0x580;
/// When the first host frame arrives: the board has long finished its start-up by then.
const FIRST_FRAME_MS: u64 = 5;

/// Feeds the loopback run's host frames for `node` to the board ELF `variant`, frame `i` at
/// `arrival(i)`, and checks that its Force frames and parameter acks equal the loopback node's.
fn assert_answers_equal_the_loopback(
    variant: &str,
    node: u32,
    arrival: impl Fn(u64) -> Cycles,
) -> Run {
    let to_ids = [MOTION + node, PARAM_REQUEST + node];
    let from_ids = [FORCE + node, PARAM_ACK + node];
    let traffic = loopback_traffic();
    let to_node: Vec<_> = traffic
        .iter()
        .filter(|f| to_ids.contains(&f.id))
        .copied()
        .collect();
    let expected: Vec<_> = traffic
        .iter()
        .filter(|f| from_ids.contains(&f.id))
        .copied()
        .collect();
    assert_eq!(
        to_node.iter().filter(|f| f.id == MOTION + node).count(),
        1000
    );
    let incoming: Vec<_> = to_node
        .iter()
        .enumerate()
        .map(|(i, f)| (arrival(i as u64), *f))
        .collect();
    let end = incoming.last().map_or(0, |(at, _)| *at) + ms(2);
    let started = std::time::Instant::now();
    let run = run_board(&board_elf(variant), 1_000_000, incoming, end, None);
    let wall_s = started.elapsed().as_secs_f64();
    eprintln!(
        "1,000 exchanges ({} ms emulated) in {wall_s:.3} s of wall time: {:.0} exchanges/s",
        end / ms(1),
        1000.0 / wall_s
    );
    assert_eq!(run.outcome, Outcome::Stopped);
    let answers: Vec<_> = run
        .sent
        .iter()
        .map(|(_, f)| *f)
        .filter(|f| from_ids.contains(&f.id))
        .collect();
    assert_eq!(
        answers.len(),
        expected.len(),
        "answers: {} of {}",
        answers.len(),
        expected.len()
    );
    for (i, (got, want)) in answers.iter().zip(&expected).enumerate() {
        assert_eq!(got, want, "answer {i} differs");
    }
    assert_eq!(run.log.stats()["response_cycles"]["count"], 1000);
    run
}

#[test]
fn force_frames_equal_the_loopback_nodes_byte_for_byte() {
    // One host frame per 1 ms exchange period, as the lockstep host sends them.
    let run = assert_answers_equal_the_loopback("node0-1M", 0, |i| ms(FIRST_FRAME_MS + i));
    eprintln!("closed loop stats: {}", run.log.stats());
    assert_eq!(run.log.foreign_passed(), 0);
}

#[test]
fn frames_arriving_during_the_tick_handler_are_answered_after_it_and_still_equal() {
    // Each frame 17 cycles later in the period than the one before: over 1,000 frames the
    // arrival sweeps the first 100 us of the tick period, where TIM2 fires (about 2 us after
    // the period starts, as the board set its timer going at boot), so some land while TIM2's
    // handler holds the node in its critical section (PRIMASK) and CAN1_RX0 is taken after.
    let run = assert_answers_equal_the_loopback("node0-1M", 0, |i| ms(FIRST_FRAME_MS + i) + i * 17);
    let response = &run.log.stats()["response_cycles"];
    eprintln!("response with the sweep: {response}");
    let (p50, max) = (
        response["p50"].as_u64().unwrap_or(0),
        response["max"].as_u64().unwrap_or(0),
    );
    let p99 = response["p99"].as_u64().unwrap_or(0);
    assert!(
        max > p99,
        "a few answers waited for the tick handler: p50 {p50}, p99 {p99}, max {max}"
    );
}

#[test]
fn the_rear_board_answers_node_1s_frames_like_the_loopback() {
    let run = assert_answers_equal_the_loopback("node1-1M", 1, |i| ms(FIRST_FRAME_MS + i));
    assert_eq!(run.log.node, Some(1));
    assert_eq!(run.log.foreign_passed(), 0);
}

#[test]
fn a_lockstep_host_gets_the_loopbacks_answers_and_every_exchange_is_timed() {
    let traffic = loopback_traffic();
    let to_node: Vec<_> = traffic
        .iter()
        .filter(|f| [MOTION, PARAM_REQUEST].contains(&f.id))
        .copied()
        .collect();
    let expected: Vec<_> = traffic
        .iter()
        .filter(|f| [FORCE, PARAM_ACK].contains(&f.id))
        .copied()
        .collect();
    // The host sends the next frame 2 us after it has received the answer (the answer takes
    // its 111 us on the wire): about 8 exchanges per tick, some of them in the tick handler.
    let run = run_lockstep(
        &board_elf("node0-1M"),
        to_node,
        ms(FIRST_FRAME_MS),
        336,
        ms(FIRST_FRAME_MS + 400),
    );
    let answers: Vec<_> = run
        .sent
        .iter()
        .map(|(_, f)| *f)
        .filter(|f| [FORCE, PARAM_ACK].contains(&f.id))
        .collect();
    assert_eq!(answers, expected);
    let stats = run.log.stats();
    eprintln!("lockstep stats: {stats}");
    assert_eq!(stats["response_cycles"]["count"], 1000);
    assert_eq!(stats["cycles_per_exchange"]["count"], 1000);
}
