//! The board ELF in the closed loop, on the in-memory bus: its answers to the host's recorded
//! frames equal the loopback node's, byte for byte; and what an answer costs in cycles.

mod common;

use common::*;
use stm32f4_emu::machine::Outcome;

const MOTION_0: u32 = 0x100;
const PARAM_REQUEST_0: u32 = 0x600;
const FORCE_0: u32 = 0x180;
const PARAM_ACK_0: u32 = 0x580;
/// When the first host frame arrives: the board has long finished its start-up by then.
const FIRST_FRAME_MS: u64 = 5;

#[test]
fn force_frames_equal_the_loopback_nodes_byte_for_byte() {
    let traffic = loopback_traffic();
    let to_node: Vec<_> = traffic
        .iter()
        .filter(|f| [MOTION_0, PARAM_REQUEST_0].contains(&f.id))
        .copied()
        .collect();
    let expected: Vec<_> = traffic
        .iter()
        .filter(|f| [FORCE_0, PARAM_ACK_0].contains(&f.id))
        .copied()
        .collect();
    assert_eq!(to_node.iter().filter(|f| f.id == MOTION_0).count(), 1000);
    // One host frame per 1 ms exchange period, as the lockstep host sends them.
    let incoming = to_node
        .iter()
        .enumerate()
        .map(|(i, f)| (ms(FIRST_FRAME_MS + i as u64), *f))
        .collect();
    let end = ms(FIRST_FRAME_MS + to_node.len() as u64 + 2);
    let run = run_board(&board_elf("node0-1M"), 1_000_000, incoming, end, None);
    assert_eq!(run.outcome, Outcome::Stopped);
    let answers: Vec<_> = run
        .sent
        .iter()
        .map(|(_, f)| *f)
        .filter(|f| [FORCE_0, PARAM_ACK_0].contains(&f.id))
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
    let stats = run.log.stats();
    eprintln!("closed loop stats: {stats}");
    assert_eq!(stats["response_cycles"]["count"], 1000);
    assert_eq!(stats["foreign_passed"], 0);
}
