//! XCP 1.5 codes: command codes, packet identifiers and error codes (ASAM MCD-1 XCP; the same
//! values as pyxcp's `types.py`), and the packet buffer.

/// Largest packet the engine builds or accepts: an XCP-on-CAN-FD frame.
pub const MAX_PACKET_BYTES: usize = 64;
/// Largest command and response packet on classic CAN (MAX_CTO = MAX_DTO = 8).
pub const CLASSIC_MAX_PACKET_BYTES: usize = 8;

/// A packet: a response, an error or a DAQ data packet.
pub type Packet = heapless::Vec<u8, MAX_PACKET_BYTES>;

/// Packet identifier of a positive response.
pub const PID_RESPONSE: u8 = 0xFF;
/// Packet identifier of an error packet.
pub const PID_ERROR: u8 = 0xFE;

/// Command codes the engine serves.
#[allow(missing_docs)]
pub mod command {
    pub const CONNECT: u8 = 0xFF;
    pub const DISCONNECT: u8 = 0xFE;
    pub const GET_STATUS: u8 = 0xFD;
    pub const SYNCH: u8 = 0xFC;
    pub const GET_COMM_MODE_INFO: u8 = 0xFB;
    pub const GET_ID: u8 = 0xFA;
    pub const SET_MTA: u8 = 0xF6;
    pub const UPLOAD: u8 = 0xF5;
    pub const SHORT_UPLOAD: u8 = 0xF4;
    pub const BUILD_CHECKSUM: u8 = 0xF3;
    pub const DOWNLOAD: u8 = 0xF0;
    pub const SET_DAQ_PTR: u8 = 0xE2;
    pub const WRITE_DAQ: u8 = 0xE1;
    pub const SET_DAQ_LIST_MODE: u8 = 0xE0;
    pub const START_STOP_DAQ_LIST: u8 = 0xDE;
    pub const START_STOP_SYNCH: u8 = 0xDD;
    pub const GET_DAQ_PROCESSOR_INFO: u8 = 0xDA;
    pub const FREE_DAQ: u8 = 0xD6;
    pub const ALLOC_DAQ: u8 = 0xD5;
    pub const ALLOC_ODT: u8 = 0xD4;
    pub const ALLOC_ODT_ENTRY: u8 = 0xD3;

    /// Every command served, for tests and fuzzers.
    pub const SERVED: [u8; 21] = [
        CONNECT,
        DISCONNECT,
        GET_STATUS,
        SYNCH,
        GET_COMM_MODE_INFO,
        GET_ID,
        SET_MTA,
        UPLOAD,
        SHORT_UPLOAD,
        BUILD_CHECKSUM,
        DOWNLOAD,
        SET_DAQ_PTR,
        WRITE_DAQ,
        SET_DAQ_LIST_MODE,
        START_STOP_DAQ_LIST,
        START_STOP_SYNCH,
        GET_DAQ_PROCESSOR_INFO,
        FREE_DAQ,
        ALLOC_DAQ,
        ALLOC_ODT,
        ALLOC_ODT_ENTRY,
    ];
}

/// An XCP error code (the second byte of an error packet).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum XcpError {
    /// SYNCH's answer (0x00).
    CmdSynch,
    /// A DAQ list is running (0x11).
    DaqActive,
    /// Unknown or unsupported command (0x20).
    CmdUnknown,
    /// The packet is too short for its command (0x21).
    CmdSyntax,
    /// A parameter is out of range, or a value the node's gate refuses (0x22).
    OutOfRange,
    /// The memory is read only (0x23).
    WriteProtected,
    /// The memory is not mapped, or not in that size (0x24).
    AccessDenied,
    /// The command comes out of its order (0x29).
    Sequence,
    /// The DAQ configuration is not valid (0x2A).
    DaqConfig,
    /// No room left for the DAQ configuration (0x30).
    MemoryOverflow,
}

impl XcpError {
    /// The code on the wire.
    pub const fn code(self) -> u8 {
        match self {
            Self::CmdSynch => 0x00,
            Self::DaqActive => 0x11,
            Self::CmdUnknown => 0x20,
            Self::CmdSyntax => 0x21,
            Self::OutOfRange => 0x22,
            Self::WriteProtected => 0x23,
            Self::AccessDenied => 0x24,
            Self::Sequence => 0x29,
            Self::DaqConfig => 0x2A,
            Self::MemoryOverflow => 0x30,
        }
    }

    /// The error packet.
    pub fn packet(self) -> Packet {
        packet(&[PID_ERROR, self.code()])
    }
}

/// A packet of `bytes` (cut at [`MAX_PACKET_BYTES`]).
pub fn packet(bytes: &[u8]) -> Packet {
    let mut out = Packet::new();
    let fits = bytes.get(..MAX_PACKET_BYTES).unwrap_or(bytes);
    // Cannot fail: `fits` is at most the capacity.
    let _ = out.extend_from_slice(fits);
    out
}

/// The byte at `index` of a command, or ERR_CMD_SYNTAX.
pub fn byte(command: &[u8], index: usize) -> Result<u8, XcpError> {
    command.get(index).copied().ok_or(XcpError::CmdSyntax)
}

/// The little-endian u16 at `index`, or ERR_CMD_SYNTAX.
pub fn u16_at(command: &[u8], index: usize) -> Result<u16, XcpError> {
    Ok(u16::from_le_bytes([
        byte(command, index)?,
        byte(command, index + 1)?,
    ]))
}

/// The little-endian u32 at `index`, or ERR_CMD_SYNTAX.
pub fn u32_at(command: &[u8], index: usize) -> Result<u32, XcpError> {
    Ok(u32::from_le_bytes([
        byte(command, index)?,
        byte(command, index + 1)?,
        byte(command, index + 2)?,
        byte(command, index + 3)?,
    ]))
}
