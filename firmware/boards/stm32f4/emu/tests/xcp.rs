//! An XCP session with the board ELF on the in-memory bus, as a calibration tool runs it
//! while the loop runs: the modelled acceptance filter passes the node's XCP command id
//! (0x200), the board answers on 0x280. CONNECT, GET_ID and the A2L's name, an UPLOAD of the
//! relief pressure, a DOWNLOAD of half of it (the next Force is capped at the new value), a
//! DAQ list of force and valve opening on the "exchange" event whose samples equal the Force
//! frames one for one, then DISCONNECT (no more DAQ).

mod common;

use common::*;
use damper_protocol::frame::force::Force;
use damper_protocol::frame::motion::Motion;
use damper_protocol::{AliveCounter, NodeId};
use stm32f4_emu::bxcan::Frame;
use stm32f4_emu::clock::Cycles;
use stm32f4_emu::machine::Outcome;

const FORCE: u32 = 0x180;
const XCP_COMMAND: u16 = 0x200;
const XCP_RESPONSE: u32 = 0x280;
/// Parameter words from 0x10000 in the protocol's parameter order, measurements from 0x20000
/// (firmware/src/xcp/map.rs, the A2L's addresses).
const RELIEF_PRESSURE: u32 = 0x0001_0004;
const FORCE_CAP: u32 = 0x0001_001C;
const FORCE_MEASUREMENT: u32 = 0x0002_0008;
const VALVE_OPENING: u32 = 0x0002_0014;
/// Exchanges (one Motion per 1 ms from 5 ms).
const EXCHANGES: u64 = 300;
/// The exchange before which the relief pressure is halved, DAQ started and stopped.
const DOWNLOAD_AT: u64 = 10;
const DAQ_FROM: u64 = 30;
const DISCONNECT_AT: u64 = 250;

fn motion_at(k: u64) -> Cycles {
    ms(5 + k)
}

/// dZ of exchange `k`: through the relief valve's cap until DAQ starts, then a sine.
fn dz(k: u64) -> f32 {
    if k < DAQ_FROM {
        3.0
    } else {
        3.0 * (k as f32 * std::f32::consts::TAU / 50.0).sin()
    }
}

fn with_address(code: u8, count: u8, address: u32) -> Vec<u8> {
    let a = address.to_le_bytes();
    vec![code, count, 0, 0, a[0], a[1], a[2], a[3]]
}

/// The session's commands, each with the exchange it comes half a period after.
fn commands(lower_pressure: f32) -> Vec<(u64, Vec<u8>)> {
    let entry = |a: u32| {
        let b = a.to_le_bytes();
        vec![0xE1, 0xFF, 4, 0, b[0], b[1], b[2], b[3]]
    };
    let v = lower_pressure.to_le_bytes();
    let session = [
        vec![0xFF, 0],                           // CONNECT
        vec![0xFA, 1],                           // GET_ID: the A2L's name
        vec![0xF5, 7],                           // UPLOAD
        vec![0xF5, 7],
        vec![0xF5, 1],
        with_address(0xF4, 4, RELIEF_PRESSURE), // SHORT_UPLOAD
        with_address(0xF4, 4, FORCE_CAP),
        with_address(0xF6, 0, RELIEF_PRESSURE), // SET_MTA
        vec![0xF0, 4, v[0], v[1], v[2], v[3]],  // DOWNLOAD
    ];
    let daq = [
        vec![0xD6],                // FREE_DAQ
        vec![0xD5, 0, 1, 0],       // ALLOC_DAQ 1
        vec![0xD4, 0, 0, 0, 2],    // ALLOC_ODT list 0: 2
        vec![0xD3, 0, 0, 0, 0, 1], // ALLOC_ODT_ENTRY
        vec![0xD3, 0, 0, 0, 1, 1],
        vec![0xE2, 0, 0, 0, 0, 0], // SET_DAQ_PTR
        entry(FORCE_MEASUREMENT),  // WRITE_DAQ
        vec![0xE2, 0, 0, 0, 1, 0],
        entry(VALVE_OPENING),
        vec![0xE0, 0, 0, 0, 0, 0, 1, 0], // SET_DAQ_LIST_MODE: event 0, prescaler 1
        vec![0xDE, 1, 0, 0],             // START_STOP_DAQ_LIST: start
    ];
    let first = DOWNLOAD_AT - (session.len() as u64 - 1);
    let mut all: Vec<(u64, Vec<u8>)> = session
        .into_iter()
        .enumerate()
        .map(|(i, c)| (first + i as u64, c))
        .collect();
    let daq_first = DAQ_FROM - daq.len() as u64;
    all.extend(daq.into_iter().enumerate().map(|(i, c)| (daq_first + i as u64, c)));
    all.push((DISCONNECT_AT, vec![0xFE]));
    all
}

/// The paper's front relief pressure at tf = 1 (docs/design.md §3.1), the board's default.
const PAPER_FRONT_RELIEF_PA: f32 = 6.04524e5;

fn run_session() -> (Run, Vec<(u64, Vec<u8>)>) {
    let commands = commands(0.5 * PAPER_FRONT_RELIEF_PA);
    let mut incoming: Vec<(Cycles, Frame)> = (0..EXCHANGES)
        .map(|k| {
            let (bytes, _) =
                Motion::new(AliveCounter::for_step(k), dz(k), 0.01).emit(NodeId::FRONT);
            (motion_at(k), Frame::standard(0x100, &bytes))
        })
        .collect();
    incoming.extend(
        commands
            .iter()
            .map(|(k, c)| (motion_at(*k) + ms(1) / 2, Frame::standard(XCP_COMMAND, c))),
    );
    incoming.sort_by_key(|(at, _)| *at);
    let run = run_board(
        &board_elf("node0-1M"),
        1_000_000,
        incoming,
        motion_at(EXCHANGES) + ms(1),
        None,
    );
    assert_eq!(run.outcome, Outcome::Stopped);
    (run, commands)
}

fn f32_at(bytes: &[u8], at: usize) -> f32 {
    f32::from_le_bytes(bytes[at..at + 4].try_into().unwrap())
}

#[test]
fn a_calibration_tool_connects_calibrates_and_records_daq_equal_to_the_force_frames() {
    let (run, commands) = run_session();
    let stats = run.log.stats();
    eprintln!("xcp session stats: {stats}");
    assert_eq!(stats["passed_filters"], EXCHANGES as usize + commands.len());
    assert_eq!(run.log.foreign_passed(), 0);

    let frames: Vec<(Cycles, Frame)> = run
        .sent
        .iter()
        .filter(|(_, f)| [FORCE, XCP_RESPONSE].contains(&f.id))
        .copied()
        .collect();
    // Responses start with 0xFF (positive) or 0xFE (error); DAQ packets with their ODT's number.
    let responses: Vec<Vec<u8>> = frames
        .iter()
        .filter(|(_, f)| f.id == XCP_RESPONSE && f.payload()[0] >= 0xFE)
        .map(|(_, f)| f.payload().to_vec())
        .collect();
    assert_eq!(responses.len(), commands.len(), "one response per command");
    assert!(responses.iter().all(|r| r[0] == 0xFF), "{responses:02x?}");
    assert_eq!(responses[0], [0xFF, 0x05, 0x80, 8, 8, 0, 1, 1], "CONNECT");
    assert_eq!(responses[1][4], 15, "GET_ID: the name's length");
    let name: Vec<u8> = responses[2..5].iter().flat_map(|r| r[1..].to_vec()).collect();
    assert_eq!(name, b"DamperNodeFront");
    let pressure = f32_at(&responses[5], 1);
    assert!((pressure / PAPER_FRONT_RELIEF_PA - 1.0).abs() < 1e-5, "{pressure}");
    let old_cap = f32_at(&responses[6], 1);
    assert_eq!(responses.last().unwrap(), &[0xFF], "DISCONNECT");

    let forces: Vec<(Cycles, Force)> = frames
        .iter()
        .filter(|(_, f)| f.id == FORCE)
        .map(|(at, f)| (*at, Force::parse(NodeId::FRONT, f.payload()).unwrap()))
        .collect();
    assert_eq!(forces.len(), EXCHANGES as usize);
    let capped = |f: &Force| f.force_n - f.gas_force_n;
    let (before, after) = (&forces[DOWNLOAD_AT as usize].1, &forces[DOWNLOAD_AT as usize + 1].1);
    assert!((capped(before) - old_cap).abs() < 1.0, "{before:?} {old_cap}");
    assert!(
        (capped(after) - 0.5 * old_cap).abs() < 1.0,
        "the next Force is capped at the new value: {after:?}, cap {}",
        0.5 * old_cap
    );

    // From the START to the DISCONNECT every Force frame is followed by its two DAQ packets.
    let mut daq_samples = 0;
    for (i, window) in frames.windows(3).enumerate() {
        let [(_, force), (_, odt0), (_, odt1)] = window else {
            unreachable!()
        };
        if force.id != FORCE {
            continue;
        }
        let k = forces.iter().position(|(at, _)| *at == frames[i].0).unwrap() as u64;
        let in_daq = (DAQ_FROM..=DISCONNECT_AT).contains(&k);
        let daq_follows = odt0.id == XCP_RESPONSE && odt0.payload()[0] == 0;
        assert_eq!(daq_follows, in_daq, "exchange {k}");
        if !in_daq {
            continue;
        }
        assert_eq!((odt0.payload().len(), odt1.payload()[..1].to_vec()), (5, vec![1]));
        let sent = Force::parse(NodeId::FRONT, force.payload()).unwrap();
        let (again, _) = Force {
            force_n: f32_at(odt0.payload(), 1),
            ..sent
        }
        .emit(NodeId::FRONT);
        assert_eq!(again[2..5], force.payload()[2..5], "exchange {k}: the sampled force");
        let opening = f32_at(odt1.payload(), 1);
        assert!((0.0..=1.0).contains(&opening), "exchange {k}: {opening}");
        daq_samples += 1;
    }
    assert_eq!(daq_samples, DISCONNECT_AT - DAQ_FROM + 1, "none missing");
}
