//! What the emulator found in the board code, pinned as tests so that a fix shows up here.
//!
//! bxcan's `transmit` accepts a frame only if it outranks every pending mailbox (it keeps
//! same-id frames in order that way), and the node's `transmit` drops a refused frame (counted
//! in `transmit_dropped`) instead of retrying it. A Force spends its 111 bit times on the wire
//! after its request, so a heartbeat (0x700), a parameter ack (0x580) or a second Force that
//! the board requests within that time is lost. In the closed loop below the tick falls 12.5 us
//! after each whole millisecond (TIM2 started that long after reset), the Motions arrive on the
//! millisecond and their Force is on the wire from 6 to 117 us: every heartbeat is lost.

mod common;

use common::*;

fn heartbeats(run: &Run) -> usize {
    run.sent.iter().filter(|(_, f)| f.id == 0x700).count()
}

#[test]
fn known_board_bug_heartbeats_requested_while_a_force_is_on_the_wire_are_lost() {
    let idle = run_board(&board_elf("node0-1M"), 1_000_000, vec![], ms(1017), None);
    assert_eq!(
        heartbeats(&idle),
        10,
        "an idle board sends one every 100 ms"
    );
    let closed_loop = run_board(
        &board_elf("node0-1M"),
        1_000_000,
        motion_schedule(5, 1010),
        ms(1017),
        None,
    );
    assert_eq!(closed_loop.log.force_frames_sent, 1000);
    // Once fixed (e.g. a software transmit queue flushed from CAN1_TX), this becomes about 10.
    assert_eq!(
        heartbeats(&closed_loop),
        0,
        "every heartbeat of the closed loop is lost"
    );
}
