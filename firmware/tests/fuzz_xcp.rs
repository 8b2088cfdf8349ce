//! The XCP engine against a model: command sequences biased to the served command codes and
//! to the addresses and DAQ numbers that exist (out-of-range MTAs, DAQ over-allocation,
//! DOWNLOADs beyond a characteristic, DISCONNECT mid-DAQ). Every response and every DAQ
//! packet is the model's; nothing panics.
//!
//! The model keeps the DAQ configuration as nested lists (lists of ODTs of entry sizes)
//! rather than the engine's flat pools, and its memory as a byte-addressed view.
//!
//! The same traffic then goes THROUGH a node, as frames on its XCP command id interleaved
//! with Motions and ticks: no Force frame differs from those of a node that got no XCP
//! frame (each DOWNLOAD carries a NaN, which the gate refuses: a calibration that the gate
//! accepts is meant to change the force, and `node_xcp.rs` checks that it does).

#![allow(clippy::unwrap_used, clippy::indexing_slicing, clippy::panic)]

use damper_firmware::xcp::map::{Measurement, MEASUREMENT_BASE, PARAMETER_BASE};
use damper_firmware::xcp::packet::command::SERVED;
use damper_firmware::xcp::{XcpMemory, XcpSlave};
use damper_protocol::frame::motion::Motion;
use damper_protocol::frame::param::{ParamId, RejectReason};
use damper_protocol::{AliveCounter, CanFrame, FrameId, NodeId};
use proptest::prelude::*;

mod support;

use support::{front_node, RecordingBus};

const NAME: &str = "DamperNodeFront";
const ID_BASE: u32 = 0x0003_0000;
const MAX: usize = 8;

#[derive(Debug, Clone, Default, PartialEq)]
struct Memory {
    params: [u32; 11],
}

fn gate_accepts(param: ParamId, raw: u32) -> Result<(), RejectReason> {
    if param.is_read_only() {
        Err(RejectReason::ReadOnly)
    } else if !param.is_count() && !(0.0..=100.0).contains(&f32::from_bits(raw)) {
        Err(RejectReason::OutOfRange)
    } else {
        Ok(())
    }
}

impl XcpMemory for Memory {
    fn read_parameter(&self, param: ParamId) -> u32 {
        self.params[ParamId::ALL.iter().position(|p| *p == param).unwrap()]
    }
    fn read_measurement(&self, measurement: Measurement) -> u32 {
        0xA000_0000 | measurement.address()
    }
    fn write_parameter(&mut self, param: ParamId, raw: u32) -> Result<(), RejectReason> {
        gate_accepts(param, raw)?;
        self.params[ParamId::ALL.iter().position(|p| *p == param).unwrap()] = raw;
        Ok(())
    }
}

/// The model's byte view of memory.
fn model_byte(memory: &Memory, address: u32) -> Option<u8> {
    let word_byte = |base: u32, words: u32, value: &dyn Fn(usize) -> u32| {
        let offset = address.checked_sub(base)?;
        (offset < 4 * words)
            .then(|| value((offset / 4) as usize).to_le_bytes()[(offset % 4) as usize])
    };
    word_byte(PARAMETER_BASE, 11, &|i| memory.params[i])
        .or_else(|| {
            word_byte(MEASUREMENT_BASE, 16, &|i| {
                0xA000_0000 | (MEASUREMENT_BASE + 4 * i as u32)
            })
        })
        .or_else(|| {
            let offset = address.checked_sub(ID_BASE)?;
            NAME.as_bytes().get(offset as usize).copied()
        })
}

fn model_read(memory: &Memory, address: u32, count: usize) -> Option<Vec<u8>> {
    (0..count as u32)
        .map(|i| model_byte(memory, address.checked_add(i)?))
        .collect()
}

#[derive(Debug, Clone, Default)]
struct List {
    odts: Vec<Vec<Option<(u32, u8)>>>,
    event: Option<u16>,
    prescaler: u8,
    countdown: u8,
    selected: bool,
    running: bool,
    allocated: bool,
}

#[derive(Debug, Clone, Default)]
struct Model {
    connected: bool,
    mta: u32,
    memory: Memory,
    /// 0 freed, 1 lists, 2 ODTs, 3 entries.
    phase: u8,
    lists: Vec<List>,
    entries_allocated: Vec<(usize, usize)>,
    pointer: Option<(usize, usize, usize)>,
}

const ERR_SYNTAX: u8 = 0x21;
const ERR_RANGE: u8 = 0x22;
const ERR_PROTECTED: u8 = 0x23;
const ERR_DENIED: u8 = 0x24;
const ERR_SEQUENCE: u8 = 0x29;
const ERR_DAQ_CONFIG: u8 = 0x2A;
const ERR_OVERFLOW: u8 = 0x30;
const ERR_ACTIVE: u8 = 0x11;

type Reply = Result<Vec<u8>, u8>;

fn at(c: &[u8], i: usize) -> Result<u8, u8> {
    c.get(i).copied().ok_or(ERR_SYNTAX)
}
fn word16(c: &[u8], i: usize) -> Result<u16, u8> {
    Ok(u16::from_le_bytes([at(c, i)?, at(c, i + 1)?]))
}
fn word32(c: &[u8], i: usize) -> Result<u32, u8> {
    Ok(u32::from_le_bytes([
        at(c, i)?,
        at(c, i + 1)?,
        at(c, i + 2)?,
        at(c, i + 3)?,
    ]))
}
fn addr(c: &[u8], i: usize) -> Result<u32, u8> {
    if at(c, i)? != 0 {
        return Err(ERR_RANGE);
    }
    word32(c, i + 1)
}

impl Model {
    fn odt_count(&self) -> usize {
        self.lists.iter().map(|l| l.odts.len()).sum()
    }
    fn entry_count(&self) -> usize {
        self.lists.iter().flat_map(|l| &l.odts).map(Vec::len).sum()
    }
    fn first_pid(&self, list: usize) -> usize {
        self.lists[..list].iter().map(|l| l.odts.len()).sum()
    }

    fn handle(&mut self, c: &[u8]) -> Option<Vec<u8>> {
        let code = *c.first()?;
        if !self.connected && code != 0xFF {
            return None;
        }
        if c.len() > MAX {
            return Some(vec![0xFE, ERR_SYNTAX]);
        }
        Some(match self.serve(code, c) {
            Ok(data) => [vec![0xFF], data].concat(),
            Err(e) => vec![0xFE, e],
        })
    }

    fn serve(&mut self, code: u8, c: &[u8]) -> Reply {
        match code {
            0xFF => {
                if at(c, 1)? > 1 {
                    return Err(ERR_RANGE);
                }
                self.connected = true;
                Ok(vec![0x05, 0x80, 8, 8, 0, 1, 1])
            }
            0xFE => {
                *self = Model {
                    memory: self.memory.clone(),
                    mta: self.mta,
                    ..Model::default()
                };
                Ok(vec![])
            }
            0xFD => Ok(vec![
                if self.lists.iter().any(|l| l.running) {
                    0x40
                } else {
                    0
                },
                0,
                0,
                0,
                0,
            ]),
            0xFC => Err(0x00),
            0xFB => Ok(vec![0, 0, 0, 0, 0, 0, 1]),
            0xFA => {
                if at(c, 1)? > 1 {
                    return Err(ERR_RANGE);
                }
                self.mta = ID_BASE;
                Ok(vec![0, 0, 0, NAME.len() as u8, 0, 0, 0])
            }
            0xF6 => {
                self.mta = addr(c, 3)?;
                Ok(vec![])
            }
            0xF5 => self.upload(at(c, 1)?),
            0xF4 => {
                let (n, a) = (at(c, 1)?, addr(c, 3)?);
                self.mta = a;
                self.upload(n)
            }
            0xF0 => self.download(c),
            0xF3 => {
                let size = word32(c, 4)?;
                if size == 0 || size > 0x1_0000 {
                    return Err(ERR_RANGE);
                }
                let bytes = model_read(&self.memory, self.mta, size as usize).ok_or(ERR_DENIED)?;
                self.mta = self.mta.wrapping_add(size);
                let sum = bytes
                    .iter()
                    .map(|b| u32::from(*b))
                    .sum::<u32>()
                    .to_le_bytes();
                Ok(vec![0x03, 0, 0, sum[0], sum[1], sum[2], sum[3]])
            }
            _ => self.serve_daq(code, c),
        }
    }

    fn upload(&mut self, n: u8) -> Reply {
        if n == 0 || usize::from(n) >= MAX {
            return Err(ERR_RANGE);
        }
        let data = model_read(&self.memory, self.mta, n.into()).ok_or(ERR_DENIED)?;
        self.mta = self.mta.wrapping_add(n.into());
        Ok(data)
    }

    fn download(&mut self, c: &[u8]) -> Reply {
        let n = usize::from(at(c, 1)?);
        if n == 0 || n > MAX - 2 {
            return Err(ERR_RANGE);
        }
        let data = c.get(2..2 + n).ok_or(ERR_SYNTAX)?;
        // Classic: at most one whole word fits (n <= 6).
        let offset = self.mta.wrapping_sub(PARAMETER_BASE);
        let in_params = self.mta >= PARAMETER_BASE && offset < 44;
        if n != 4 || !in_params || offset % 4 != 0 {
            let read_only_block = (MEASUREMENT_BASE..MEASUREMENT_BASE + 64).contains(&self.mta)
                || (ID_BASE..ID_BASE + 0x100).contains(&self.mta);
            return Err(if read_only_block {
                ERR_PROTECTED
            } else {
                ERR_DENIED
            });
        }
        let param = ParamId::ALL[(offset / 4) as usize];
        let raw = u32::from_le_bytes(data.try_into().unwrap());
        match gate_accepts(param, raw) {
            Ok(()) => self.memory.params[(offset / 4) as usize] = raw,
            Err(RejectReason::ReadOnly) => return Err(ERR_PROTECTED),
            Err(_) => return Err(ERR_RANGE),
        }
        self.mta = self.mta.wrapping_add(4);
        Ok(vec![])
    }

    fn list(&self, l: u16) -> Result<&List, u8> {
        self.lists.get(usize::from(l)).ok_or(ERR_RANGE)
    }

    fn serve_daq(&mut self, code: u8, c: &[u8]) -> Reply {
        match code {
            0xD6 => {
                let (connected, mta, memory) = (self.connected, self.mta, self.memory.clone());
                *self = Model {
                    connected,
                    mta,
                    memory,
                    ..Model::default()
                };
            }
            0xD5 => {
                let n = word16(c, 2)?;
                if self.phase != 0 || !self.lists.is_empty() {
                    return Err(ERR_SEQUENCE);
                }
                if n > 4 {
                    return Err(ERR_OVERFLOW);
                }
                self.lists = vec![List::default(); n.into()];
                self.phase = 1;
            }
            0xD4 => {
                let (l, n) = (word16(c, 2)?, at(c, 4)?);
                if !(1..=2).contains(&self.phase) {
                    return Err(ERR_SEQUENCE);
                }
                self.list(l)?;
                if self.lists[usize::from(l)..]
                    .iter()
                    .any(|x| x.allocated && !x.odts.is_empty())
                {
                    return Err(ERR_SEQUENCE);
                }
                if self.odt_count() + usize::from(n) > 16 {
                    return Err(ERR_OVERFLOW);
                }
                let list = &mut self.lists[usize::from(l)];
                list.odts = vec![Vec::new(); n.into()];
                list.allocated = true;
                self.phase = 2;
            }
            0xD3 => {
                let (l, o, n) = (word16(c, 2)?, at(c, 4)?, at(c, 5)?);
                if !(2..=3).contains(&self.phase) {
                    return Err(ERR_SEQUENCE);
                }
                let (l, o) = (usize::from(l), usize::from(o));
                if o >= self.list(l as u16)?.odts.len() {
                    return Err(ERR_RANGE);
                }
                if self.entries_allocated.iter().any(|e| *e >= (l, o)) {
                    return Err(ERR_SEQUENCE);
                }
                if self.entry_count() + usize::from(n) > 64 {
                    return Err(ERR_OVERFLOW);
                }
                self.lists[l].odts[o] = vec![None; n.into()];
                if n > 0 {
                    self.entries_allocated.push((l, o));
                }
                self.phase = 3;
            }
            0xE2 => {
                let (l, o, e) = (word16(c, 2)?, at(c, 4)?, at(c, 5)?);
                let list = self.list(l)?;
                if list.running {
                    return Err(ERR_ACTIVE);
                }
                let odt = list.odts.get(usize::from(o)).ok_or(ERR_RANGE)?;
                if usize::from(e) >= odt.len() {
                    return Err(ERR_RANGE);
                }
                self.pointer = Some((l.into(), o.into(), e.into()));
            }
            0xE1 => self.write_daq(c)?,
            0xE0 => {
                let (mode, l, event, prescaler) =
                    (at(c, 1)?, word16(c, 2)?, word16(c, 4)?, at(c, 6)?);
                if mode != 0 {
                    return Err(ERR_RANGE);
                }
                if self.list(l)?.running {
                    return Err(ERR_ACTIVE);
                }
                if event > 1 || prescaler == 0 {
                    return Err(ERR_RANGE);
                }
                let list = &mut self.lists[usize::from(l)];
                list.event = Some(event);
                list.prescaler = prescaler;
            }
            0xDE => {
                let (mode, l) = (at(c, 1)?, word16(c, 2)?);
                let list = self.list(l)?;
                if mode > 2 {
                    return Err(ERR_RANGE);
                }
                let complete = !list.odts.is_empty()
                    && list
                        .odts
                        .iter()
                        .all(|o| !o.is_empty() && o.iter().all(Option::is_some));
                if mode != 0 && (list.event.is_none() || !complete) {
                    return Err(ERR_DAQ_CONFIG);
                }
                let pid = self.first_pid(l.into()) as u8;
                let list = &mut self.lists[usize::from(l)];
                match mode {
                    0 => list.running = false,
                    1 => (list.running, list.countdown) = (true, 0),
                    _ => list.selected = true,
                }
                return Ok(vec![pid]);
            }
            0xDD => {
                let mode = at(c, 1)?;
                if mode > 2 {
                    return Err(ERR_RANGE);
                }
                for list in &mut self.lists {
                    match mode {
                        0 => list.running = false,
                        1 if list.selected => (list.running, list.countdown) = (true, 0),
                        2 if list.selected => list.running = false,
                        _ => {}
                    }
                    if mode != 0 {
                        list.selected = false;
                    }
                }
            }
            0xDA => return Ok(vec![0x03, 4, 0, 2, 0, 0, 0]),
            _ => return Err(0x20),
        }
        Ok(vec![])
    }

    fn write_daq(&mut self, c: &[u8]) -> Result<(), u8> {
        let (bit, size, a) = (at(c, 1)?, at(c, 2)?, addr(c, 3)?);
        if bit != 0xFF || size == 0 || usize::from(size) > MAX - 1 {
            return Err(ERR_RANGE);
        }
        model_read(&self.memory, a, size.into()).ok_or(ERR_DENIED)?;
        let (l, o, e) = self.pointer.ok_or(ERR_SEQUENCE)?;
        let odt = &mut self.lists[l].odts[o];
        if e >= odt.len() {
            return Err(ERR_RANGE);
        }
        let others: usize = odt
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != e)
            .map(|(_, x)| x.map_or(0, |(_, s)| usize::from(s)))
            .sum();
        if others + usize::from(size) > MAX - 1 {
            return Err(ERR_DAQ_CONFIG);
        }
        odt[e] = Some((a, size));
        self.pointer = Some((l, o, e + 1));
        Ok(())
    }

    fn on_event(&mut self, event: u16) -> Vec<Vec<u8>> {
        let mut packets = Vec::new();
        if !self.connected {
            return packets;
        }
        for l in 0..self.lists.len() {
            let pid = self.first_pid(l);
            let list = &mut self.lists[l];
            if !list.running || list.event != Some(event) {
                continue;
            }
            if list.countdown > 0 {
                list.countdown -= 1;
                continue;
            }
            list.countdown = list.prescaler - 1;
            for (i, odt) in list.odts.iter().enumerate() {
                let mut dto = vec![(pid + i) as u8];
                for (a, s) in odt.iter().flatten() {
                    dto.extend(model_read(&self.memory, *a, (*s).into()).unwrap());
                }
                packets.push(dto);
            }
        }
        packets
    }
}

#[derive(Debug, Clone)]
enum Step {
    Command(Vec<u8>),
    Event(u16),
}

fn small_byte() -> impl Strategy<Value = u8> {
    prop_oneof![4 => 0u8..6, 1 => any::<u8>(), 1 => Just(0xFF)]
}

fn address() -> impl Strategy<Value = u32> {
    prop_oneof![
        (0u32..48).prop_map(|o| PARAMETER_BASE + o),
        (0u32..68).prop_map(|o| MEASUREMENT_BASE + o),
        (0u32..20).prop_map(|o| ID_BASE + o),
        Just(u32::MAX - 1),
        any::<u32>(),
    ]
}

fn command() -> impl Strategy<Value = Vec<u8>> {
    let code = prop_oneof![6 => prop::sample::select(SERVED.to_vec()), 1 => any::<u8>()];
    (
        code,
        prop::collection::vec(small_byte(), 7),
        address(),
        0usize..=9,
        any::<f32>(),
        prop::bool::weighted(0.8),
    )
        .prop_map(|(code, mut rest, address, len, value, exact)| {
            match code {
                0xF6 | 0xF4 | 0xE1 => rest[3..7].copy_from_slice(&address.to_le_bytes()),
                0xF0 => {
                    rest[0] = 4;
                    rest[1..5].copy_from_slice(&value.to_bits().to_le_bytes());
                }
                0xE0 if exact => rest[0] = 0,
                _ => {}
            }
            if matches!(code, 0xF6 | 0xF4 | 0xE1) && exact {
                rest[2] = 0;
            }
            let mut c = vec![code];
            c.extend(rest);
            if !exact {
                c.truncate(len);
            }
            c
        })
}

fn step() -> impl Strategy<Value = Step> {
    prop_oneof![5 => command().prop_map(Step::Command), 1 => (0u16..3).prop_map(Step::Event)]
}

/// A sequence that connects and sets up a list first, then goes wild.
fn session() -> impl Strategy<Value = Vec<Step>> {
    prop::collection::vec(step(), 0..120).prop_map(|wild| {
        let force = Measurement::ForceN.address().to_le_bytes();
        let setup = [
            vec![0xFF, 0],
            vec![0xD6],
            vec![0xD5, 0, 2, 0],
            vec![0xD4, 0, 0, 0, 1],
            vec![0xD3, 0, 0, 0, 0, 1],
            vec![0xE2, 0, 0, 0, 0, 0],
            vec![0xE1, 0xFF, 4, 0, force[0], force[1], force[2], force[3]],
            vec![0xE0, 0, 0, 0, 0, 0, 1, 0],
            vec![0xDE, 1, 0, 0],
        ];
        setup.into_iter().map(Step::Command).chain(wild).collect()
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn every_response_is_the_models(steps in session()) {
        let mut slave = XcpSlave::new(MAX, NAME);
        let mut memory = Memory::default();
        let mut model = Model::default();
        for step in &steps {
            match step {
                Step::Command(c) => {
                    let got = slave.handle(c, &mut memory).map(|p| p.to_vec());
                    let want = model.handle(c);
                    prop_assert_eq!(got, want, "command {:02x?}", c);
                    prop_assert_eq!(&memory, &model.memory);
                }
                Step::Event(e) => {
                    let mut got = Vec::new();
                    slave.on_event(*e, &memory, |p| got.push(p.to_vec()));
                    prop_assert_eq!(got, model.on_event(*e), "event {}", e);
                }
            }
        }
    }
}

/// `command` with its DOWNLOAD data (if it is one) replaced by NaN words, which no
/// parameter accepts.
fn refused_download(command: &[u8]) -> Vec<u8> {
    let mut c = command.to_vec();
    if c.first() == Some(&0xF0) {
        let nan = f32::NAN.to_bits().to_le_bytes();
        for (i, byte) in c.iter_mut().enumerate().skip(2) {
            *byte = nan[(i - 2) % 4];
        }
    }
    c
}

fn forces(bus: &RecordingBus) -> Vec<CanFrame> {
    let force = FrameId::Force(NodeId::FRONT).raw();
    bus.tx
        .iter()
        .filter(|f| f.raw_id() == force)
        .copied()
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(500))]

    #[test]
    fn random_xcp_traffic_through_a_node_never_changes_a_force_frame(steps in session()) {
        let mut quiet = front_node();
        let mut busy = front_node();
        let mut exchanges = 0u64;
        for step in &steps {
            let (exchange, tick) = match step {
                Step::Command(c) => {
                    let c = refused_download(c);
                    if let Some(frame) = CanFrame::new_standard(FrameId::XcpCommand(NodeId::FRONT).raw(), &c) {
                        busy.handle_frame(&frame).unwrap();
                    }
                    // Every third command is followed by an exchange.
                    (c.len() % 3 == 0, false)
                }
                Step::Event(e) => (*e != 1, *e != 0),
            };
            if exchange {
                let dz = 2.0 * (exchanges as f32 * 0.37).sin();
                let (bytes, _) = Motion::new(AliveCounter::for_step(exchanges), dz, 0.01)
                    .emit(NodeId::FRONT);
                let motion = CanFrame::of(FrameId::Motion(NodeId::FRONT), &bytes);
                prop_assert_eq!(quiet.handle_frame(&motion), busy.handle_frame(&motion));
                exchanges += 1;
            }
            if tick {
                quiet.tick().unwrap();
                busy.tick().unwrap();
            }
        }
        let xcp = FrameId::XcpResponse(NodeId::FRONT).raw();
        let answered = busy.bus().tx.iter().filter(|f| f.raw_id() == xcp).count();
        prop_assert!(answered >= 9, "the setup's nine commands are answered");
        prop_assert_eq!(forces(quiet.bus()), forces(busy.bus()));
        prop_assert_eq!(quiet.state(), busy.state());
        prop_assert_eq!(quiet.config(), busy.config());
    }
}
