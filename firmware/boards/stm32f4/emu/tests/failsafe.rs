//! The board's two safety nets in emulated time: the node's Motion watchdog (failsafe, valve
//! fully open) and the independent watchdog that resets the MCU when the tick stops.

mod common;

use common::*;
use damper_protocol::frame::heartbeat::NodeState;
use stm32f4_emu::clock::{self, Cycles};
use stm32f4_emu::events::Event;
use stm32f4_emu::machine::Outcome;

const FIRST_MS: u64 = 5;
/// Host frames delivered before they stop (10 parameter requests, then Motion frames).
const FRAMES: usize = 300;
/// The node's watchdog: 10 exchange periods of 1 ms.
const NODE_WATCHDOG_MS: u64 = 10;

fn us(cycles: Cycles) -> f64 {
    clock::to_ns(cycles) as f64 / 1000.0
}

#[test]
fn stopped_motion_frames_open_the_valve_within_the_node_watchdog_and_the_heartbeat_says_failsafe() {
    // Motion frames only (the host's parameter requests lengthen the watchdog for lockstep);
    // after 15 of them the valve is closed (duty 0).
    let schedule = host_frames(FIRST_MS, 15, false);
    let last_motion = schedule.last().expect("frames").0;
    let run = run_board(
        &board_elf("node0-1M"),
        1_000_000,
        schedule,
        last_motion + ms(250),
        None,
    );
    assert_eq!(run.outcome, Outcome::Stopped);
    let opened = run
        .events
        .iter()
        .find_map(|&(at, e)| (at > last_motion && e == Event::PwmDuty(1.0)).then_some(at));
    let opened = opened.expect("duty goes to 100 % after the Motion frames stop");
    let valve_running = run
        .events
        .iter()
        .any(|&(at, e)| at < last_motion && matches!(e, Event::PwmDuty(d) if d < 1.0));
    assert!(
        valve_running,
        "the valve was below 100 % while Motion frames came"
    );
    eprintln!(
        "failsafe: duty 100 % {:.0} us after the last Motion frame",
        us(opened - last_motion)
    );
    assert!(
        opened - last_motion <= ms(NODE_WATCHDOG_MS + 1),
        "{:.0} us",
        us(opened - last_motion)
    );
    let led_off = run
        .events
        .iter()
        .any(|&(at, e)| at.abs_diff(opened) < ms(1) / 100 && e == Event::Led(false));
    assert!(
        led_off,
        "the status LED goes off with the failsafe (within 10 us)"
    );
    let heartbeat = run
        .sent
        .iter()
        .find(|(at, f)| *at > opened && f.id == 0x700)
        .expect("a heartbeat after");
    assert_eq!(heartbeat_state(&heartbeat.1), NodeState::Failsafe);
}

#[test]
fn masked_tick_lets_the_iwdg_reset_after_20_ms_and_the_board_rejoins() {
    let schedule = motion_schedule(FIRST_MS, FRAMES);
    let mask_at = ms(100);
    let run = run_board(
        &board_elf("node0-1M"),
        1_000_000,
        schedule,
        ms(FIRST_MS + FRAMES as u64 + 2),
        Some(mask_at),
    );
    assert_eq!(run.outcome, Outcome::Stopped);
    let reset = run
        .events
        .iter()
        .find_map(|&(at, e)| (e == Event::IwdgReset).then_some(at))
        .expect("IWDG reset");
    let after_mask = reset - mask_at;
    eprintln!("IWDG reset {:.0} us after TIM2 was masked", us(after_mask));
    // The last feed was at most one tick (1 ms) before the mask; the timeout is 20 ms.
    assert!(
        (ms(19)..=ms(21)).contains(&after_mask),
        "{:.0} us",
        us(after_mask)
    );
    assert_eq!(
        run.events.iter().filter(|(_, e)| *e == Event::Boot).count(),
        2
    );
    assert_eq!(run.log.iwdg_resets, 1);
    let answered_after = run
        .sent
        .iter()
        .filter(|(at, f)| *at > reset && f.id == 0x180)
        .count();
    assert!(
        answered_after > 100,
        "answers Motion again after the reset: {answered_after}"
    );
    let silent = run
        .sent
        .iter()
        .filter(|(at, f)| (mask_at + ms(2)..reset).contains(at) && f.id == 0x180)
        .count();
    eprintln!("Force frames between mask and reset: {silent}");
}
