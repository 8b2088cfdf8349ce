//! An XCP 1.5 slave (ASAM MCD-1 XCP), independent of the transport: a command packet's
//! bytes in, the response packet's bytes out; DAQ data packets out on an event.
//!
//! The node's values are reached through [`XcpMemory`] at the addresses of [`map`]; a
//! calibration write goes through the same gate as a `ParamRequest` set, and a value the gate
//! refuses is refused with ERR_OUT_OF_RANGE (ERR_WRITE_PROTECTED for a read-only parameter).
//!
//! Served: CONNECT, DISCONNECT, GET_STATUS, SYNCH, GET_COMM_MODE_INFO, GET_ID, SET_MTA,
//! UPLOAD, SHORT_UPLOAD, DOWNLOAD, BUILD_CHECKSUM (XCP_ADD_14: the byte sum in a u32),
//! and dynamic DAQ (FREE_DAQ, ALLOC_DAQ, ALLOC_ODT, ALLOC_ODT_ENTRY, SET_DAQ_PTR, WRITE_DAQ,
//! SET_DAQ_LIST_MODE, START_STOP_DAQ_LIST, START_STOP_SYNCH, GET_DAQ_PROCESSOR_INFO) with the
//! events of [`daq::EVENT_CHANNELS`]. Byte order Intel, byte granularity, no block modes, no
//! timestamps, absolute ODT numbers as packet identifiers. Left out: seed and key (every
//! resource is unprotected: the rig's bus is a closed bench network) and page switching
//! (there is one page, the parameters in force: the node has no flash page to copy).
//!
//! Before CONNECT the slave stays silent (no response), as the standard asks.

pub mod daq;
pub mod map;
pub mod memory;
pub mod packet;

use self::daq::{Daq, OdtEntry};
pub use self::memory::XcpMemory;
use self::packet::{byte, command as cmd, packet, u16_at, u32_at, Packet, XcpError};
use self::packet::{CLASSIC_MAX_PACKET_BYTES, MAX_PACKET_BYTES, PID_RESPONSE};

/// Largest BUILD_CHECKSUM block [bytes].
pub const MAX_CHECKSUM_BLOCK: u32 = 0x1_0000;
/// RESOURCE bits of CONNECT: CAL/PAG and DAQ.
const RESOURCE_CAL_DAQ: u8 = 0x01 | 0x04;
/// COMM_MODE_BASIC of CONNECT: Intel, byte granularity, GET_COMM_MODE_INFO available.
const COMM_MODE_BASIC: u8 = 0x80;
/// XCP_ADD_14 checksum type.
const CHECKSUM_ADD_14: u8 = 0x03;
/// SESSION_STATUS bit DAQ_RUNNING.
const DAQ_RUNNING: u8 = 0x40;

/// The slave: session state, memory transfer address and DAQ configuration.
#[derive(Debug, Clone)]
pub struct XcpSlave {
    max_packet_bytes: usize,
    identification: &'static str,
    connected: bool,
    mta: u32,
    daq: Daq,
}

impl XcpSlave {
    /// A disconnected slave whose packets are at most `max_packet_bytes` (8 on classic CAN,
    /// 64 on CAN FD; other values are brought into 8..=64) and that announces
    /// `identification` (the A2L's name) with GET_ID.
    pub fn new(max_packet_bytes: usize, identification: &'static str) -> Self {
        Self {
            max_packet_bytes: max_packet_bytes.clamp(CLASSIC_MAX_PACKET_BYTES, MAX_PACKET_BYTES),
            identification,
            connected: false,
            mta: 0,
            daq: Daq::default(),
        }
    }

    /// Whether a master is connected.
    pub fn connected(&self) -> bool {
        self.connected
    }

    /// Whether a DAQ list is running.
    pub fn daq_running(&self) -> bool {
        self.daq.running()
    }

    /// The response to one command packet, or `None` when the slave stays silent (not
    /// connected, or an empty packet).
    pub fn handle(&mut self, command: &[u8], memory: &mut impl XcpMemory) -> Option<Packet> {
        let code = *command.first()?;
        if !self.connected && code != cmd::CONNECT {
            return None;
        }
        if command.len() > self.max_packet_bytes {
            return Some(XcpError::CmdSyntax.packet());
        }
        Some(
            self.serve(code, command, memory)
                .unwrap_or_else(XcpError::packet),
        )
    }

    /// The DAQ data packets of `event` ([`daq::EVENT_EXCHANGE`] or [`daq::EVENT_TICK`]),
    /// each handed to `send`: the ODT's absolute number, then its entries' bytes.
    pub fn on_event(&mut self, event: u16, memory: &impl XcpMemory, mut send: impl FnMut(&[u8])) {
        if !self.connected {
            return;
        }
        let identification = self.identification.as_bytes();
        self.daq.on_event(event, |pid, entries| {
            if let Some(dto) = data_packet(pid, entries, memory, identification) {
                send(&dto);
            }
        });
    }

    fn serve(
        &mut self,
        code: u8,
        c: &[u8],
        memory: &mut impl XcpMemory,
    ) -> Result<Packet, XcpError> {
        match code {
            cmd::CONNECT => self.connect(c),
            cmd::DISCONNECT => {
                self.connected = false;
                self.daq.free();
                Ok(ok(&[]))
            }
            cmd::GET_STATUS => {
                let session = if self.daq.running() { DAQ_RUNNING } else { 0 };
                Ok(ok(&[session, 0, 0, 0, 0]))
            }
            cmd::SYNCH => Err(XcpError::CmdSynch),
            cmd::GET_COMM_MODE_INFO => Ok(ok(&[0, 0, 0, 0, 0, 0, 0x01])),
            cmd::GET_ID => self.get_id(c),
            cmd::SET_MTA => {
                self.mta = address(c, 3)?;
                Ok(ok(&[]))
            }
            cmd::UPLOAD => self.upload(byte(c, 1)?, memory),
            cmd::SHORT_UPLOAD => {
                let (count, at) = (byte(c, 1)?, address(c, 3)?);
                self.mta = at;
                self.upload(count, memory)
            }
            cmd::DOWNLOAD => self.download(c, memory),
            cmd::BUILD_CHECKSUM => self.checksum(u32_at(c, 4)?, memory),
            _ => self.serve_daq(code, c, memory),
        }
    }

    fn serve_daq(
        &mut self,
        code: u8,
        c: &[u8],
        memory: &impl XcpMemory,
    ) -> Result<Packet, XcpError> {
        match code {
            cmd::FREE_DAQ => self.daq.free(),
            cmd::ALLOC_DAQ => self.daq.alloc_lists(u16_at(c, 2)?)?,
            cmd::ALLOC_ODT => self.daq.alloc_odts(u16_at(c, 2)?, byte(c, 4)?)?,
            cmd::ALLOC_ODT_ENTRY => {
                self.daq
                    .alloc_entries(u16_at(c, 2)?, byte(c, 4)?, byte(c, 5)?)?
            }
            cmd::SET_DAQ_PTR => self
                .daq
                .set_pointer(u16_at(c, 2)?, byte(c, 4)?, byte(c, 5)?)?,
            cmd::WRITE_DAQ => self.write_daq(c, memory)?,
            cmd::SET_DAQ_LIST_MODE => {
                let (mode, list) = (byte(c, 1)?, u16_at(c, 2)?);
                let (event, prescaler) = (u16_at(c, 4)?, byte(c, 6)?);
                if mode != 0 {
                    // Alternating, STIM, timestamps or PID_OFF: not supported.
                    return Err(XcpError::OutOfRange);
                }
                self.daq.set_mode(list, event, prescaler)?;
            }
            cmd::START_STOP_DAQ_LIST => {
                let first_pid = self.daq.start_stop(byte(c, 1)?, u16_at(c, 2)?)?;
                return Ok(ok(&[first_pid]));
            }
            cmd::START_STOP_SYNCH => self.daq.start_stop_synch(byte(c, 1)?)?,
            cmd::GET_DAQ_PROCESSOR_INFO => return Ok(daq_processor_info()),
            _ => return Err(XcpError::CmdUnknown),
        }
        Ok(ok(&[]))
    }

    fn connect(&mut self, c: &[u8]) -> Result<Packet, XcpError> {
        if byte(c, 1)? > 1 {
            return Err(XcpError::OutOfRange);
        }
        self.connected = true;
        let [max_cto] = [u8::try_from(self.max_packet_bytes).unwrap_or(8)];
        let max_dto = u16::from(max_cto).to_le_bytes();
        Ok(ok(&[
            RESOURCE_CAL_DAQ,
            COMM_MODE_BASIC,
            max_cto,
            max_dto[0],
            max_dto[1],
            0x01,
            0x01,
        ]))
    }

    fn get_id(&mut self, c: &[u8]) -> Result<Packet, XcpError> {
        // 0 = ASCII text, 1 = ASAM-MC2 file name without path: both the A2L's name.
        if byte(c, 1)? > 1 {
            return Err(XcpError::OutOfRange);
        }
        self.mta = map::IDENTIFICATION_BASE;
        let length = u32::try_from(self.identification.len())
            .unwrap_or(0)
            .to_le_bytes();
        Ok(ok(&[0, 0, 0, length[0], length[1], length[2], length[3]]))
    }

    fn upload(&mut self, count: u8, memory: &impl XcpMemory) -> Result<Packet, XcpError> {
        let count = usize::from(count);
        if count == 0 || count >= self.max_packet_bytes {
            return Err(XcpError::OutOfRange);
        }
        let mut data = [0u8; MAX_PACKET_BYTES];
        let data = data.get_mut(..count).ok_or(XcpError::OutOfRange)?;
        memory::read(memory, self.identification.as_bytes(), self.mta, data)?;
        self.advance_mta(count)?;
        Ok(ok(data))
    }

    fn download(&mut self, c: &[u8], memory: &mut impl XcpMemory) -> Result<Packet, XcpError> {
        let count = usize::from(byte(c, 1)?);
        if count == 0 || count > self.max_packet_bytes - 2 {
            return Err(XcpError::OutOfRange);
        }
        let data = c.get(2..2 + count).ok_or(XcpError::CmdSyntax)?;
        memory::write(memory, self.mta, data)?;
        self.advance_mta(count)?;
        Ok(ok(&[]))
    }

    fn checksum(&mut self, block: u32, memory: &impl XcpMemory) -> Result<Packet, XcpError> {
        if block == 0 || block > MAX_CHECKSUM_BLOCK {
            return Err(XcpError::OutOfRange);
        }
        let mut sum: u32 = 0;
        let mut at = self.mta;
        let mut left = block;
        while left > 0 {
            let mut chunk = [0u8; 16];
            let n = left.min(16);
            let part = chunk.get_mut(..n as usize).ok_or(XcpError::OutOfRange)?;
            memory::read(memory, self.identification.as_bytes(), at, part)?;
            sum = part.iter().fold(sum, |s, b| s.wrapping_add(u32::from(*b)));
            at = at.checked_add(n).ok_or(XcpError::AccessDenied)?;
            left -= n;
        }
        self.mta = at;
        let sum = sum.to_le_bytes();
        Ok(ok(&[CHECKSUM_ADD_14, 0, 0, sum[0], sum[1], sum[2], sum[3]]))
    }

    fn write_daq(&mut self, c: &[u8], memory: &impl XcpMemory) -> Result<(), XcpError> {
        let (bit_offset, size, at) = (byte(c, 1)?, byte(c, 2)?, address(c, 3)?);
        let room = self.max_packet_bytes - 1;
        if bit_offset != 0xFF || size == 0 || usize::from(size) > room {
            return Err(XcpError::OutOfRange);
        }
        // The entry must be readable now, so that sampling it cannot fail later.
        let mut probe = [0u8; MAX_PACKET_BYTES];
        let probe = probe
            .get_mut(..usize::from(size))
            .ok_or(XcpError::OutOfRange)?;
        memory::read(memory, self.identification.as_bytes(), at, probe)?;
        self.daq.write_entry(OdtEntry { address: at, size }, room)
    }

    fn advance_mta(&mut self, count: usize) -> Result<(), XcpError> {
        let count = u32::try_from(count).map_err(|_| XcpError::OutOfRange)?;
        self.mta = self.mta.wrapping_add(count);
        Ok(())
    }
}

/// The address of a command (address extension at `at`, address after it); only extension
/// 0 exists.
fn address(c: &[u8], at: usize) -> Result<u32, XcpError> {
    if byte(c, at)? != 0 {
        return Err(XcpError::OutOfRange);
    }
    u32_at(c, at + 1)
}

/// A positive response carrying `data`.
fn ok(data: &[u8]) -> Packet {
    let mut out = packet(&[PID_RESPONSE]);
    let room = MAX_PACKET_BYTES - 1;
    let _ = out.extend_from_slice(data.get(..room).unwrap_or(data));
    out
}

fn daq_processor_info() -> Packet {
    // Dynamic configuration, prescaler supported; absolute ODT numbers.
    let max_daq = u16::try_from(daq::MAX_DAQ_LISTS).unwrap_or(0).to_le_bytes();
    let events = u16::try_from(daq::EVENT_CHANNELS.len())
        .unwrap_or(0)
        .to_le_bytes();
    ok(&[0x03, max_daq[0], max_daq[1], events[0], events[1], 0, 0])
}

fn data_packet(
    pid: u8,
    entries: &[OdtEntry],
    memory: &impl XcpMemory,
    identification: &[u8],
) -> Option<Packet> {
    let mut dto = packet(&[pid]);
    for entry in entries {
        let mut bytes = [0u8; MAX_PACKET_BYTES];
        let bytes = bytes.get_mut(..usize::from(entry.size))?;
        memory::read(memory, identification, entry.address, bytes).ok()?;
        dto.extend_from_slice(bytes).ok()?;
    }
    Some(dto)
}

#[cfg(test)]
mod tests;
