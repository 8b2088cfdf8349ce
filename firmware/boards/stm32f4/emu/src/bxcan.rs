//! The bxCAN controller (CAN1 of the STM32F405) as a pure register model after RM0090 §32,
//! independent of the CPU emulator: operating modes (init, sleep, normal) with their INAK/SLAK
//! handshakes, synchronisation to a bus of a given bit rate (BTR decoded with the APB1 clock),
//! the 28 filter banks (list and mask mode, 16- and 32-bit scale, FIFO assignment, filter match
//! index), three transmit mailboxes sent in priority order (TXFP), the two receive FIFOs of three
//! messages with their overrun rule (FOVR, RFLM), and the interrupt lines to the NVIC.
//!
//! Not modelled (the board never uses them; a write that enables them is refused as unmodelled):
//! the loop-back and silent test modes, time-triggered mode, error counters and bus-off.
//! Transmission takes the frame's time on the wire: its unstuffed length plus the 3-bit
//! intermission at the bus's bit rate ([`frame_bits`]); one frame at a time, the pending
//! mailbox of highest priority next. There is no arbitration with other nodes (vcan has none).

/// A classic CAN data or remote frame as it is on the bus.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Frame {
    /// 11-bit standard or 29-bit extended identifier.
    pub id: u32,
    /// Extended (29-bit) identifier.
    pub extended: bool,
    /// Remote transmission request.
    pub remote: bool,
    /// Data length code, 0..=8.
    pub dlc: u8,
    /// Payload; bytes past `dlc` are zero.
    pub data: [u8; 8],
}

impl Frame {
    /// A standard-id data frame (`data` at most 8 bytes).
    pub fn standard(id: u16, data: &[u8]) -> Self {
        let mut bytes = [0; 8];
        let len = data.len().min(8);
        bytes[..len].copy_from_slice(&data[..len]);
        Self {
            id: u32::from(id & 0x7ff),
            extended: false,
            remote: false,
            dlc: len as u8,
            data: bytes,
        }
    }

    /// The payload bytes (`dlc` of them).
    pub fn payload(&self) -> &[u8] {
        &self.data[..usize::from(self.dlc.min(8))]
    }

    /// The identifier in the 32-bit layout of CAN_RIxR / CAN_TIxR and 32-bit filters:
    /// STID bits 31:21, EXID bits 20:3, IDE bit 2, RTR bit 1.
    fn id_register(&self) -> u32 {
        let id = if self.extended {
            self.id << 3
        } else {
            self.id << 21
        };
        id | u32::from(self.extended) << 2 | u32::from(self.remote) << 1
    }

    /// The identifier in the 16-bit filter layout: STID bits 15:5, RTR 4, IDE 3, EXID[17:15] 2:0.
    fn id_halfword(&self) -> u32 {
        let (stid, exid_high) = if self.extended {
            (self.id >> 18, (self.id >> 15) & 0x7)
        } else {
            (self.id, 0)
        };
        (stid & 0x7ff) << 5
            | u32::from(self.remote) << 4
            | u32::from(self.extended) << 3
            | exid_high
    }

    fn from_mailbox(id_reg: u32, dlc_reg: u32, low: u32, high: u32) -> Self {
        let extended = id_reg & IDE != 0;
        let id = if extended { id_reg >> 3 } else { id_reg >> 21 };
        let mut data = [0; 8];
        data[..4].copy_from_slice(&low.to_le_bytes());
        data[4..].copy_from_slice(&high.to_le_bytes());
        let dlc = (dlc_reg & 0xf).min(8) as u8;
        data[usize::from(dlc)..].fill(0);
        Self {
            id,
            extended,
            remote: id_reg & RTR != 0,
            dlc,
            data,
        }
    }
}

// CAN_MCR bits.
const MCR_INRQ: u32 = 1 << 0;
const MCR_SLEEP: u32 = 1 << 1;
const MCR_TXFP: u32 = 1 << 2;
const MCR_RFLM: u32 = 1 << 3;
const MCR_TTCM: u32 = 1 << 7;
const MCR_RESET: u32 = 1 << 15;
const MCR_RESET_VALUE: u32 = 0x0001_0002;
// CAN_MSR bits.
const MSR_INAK: u32 = 1 << 0;
const MSR_SLAK: u32 = 1 << 1;
const MSR_SAMP_RX: u32 = 3 << 10;
// CAN_TIxR / CAN_RIxR bits.
const TXRQ: u32 = 1 << 0;
const RTR: u32 = 1 << 1;
const IDE: u32 = 1 << 2;
// CAN_RFxR bits.
const RF_FULL: u32 = 1 << 3;
const RF_FOVR: u32 = 1 << 4;
const RF_RFOM: u32 = 1 << 5;
// CAN_IER bits.
const IER_TMEIE: u32 = 1 << 0;
const BTR_RESET_VALUE: u32 = 0x0123_0000;
const BTR_TEST_MODES: u32 = 3 << 30;
const FMR_FINIT: u32 = 1 << 0;
const FMR_RESET_VALUE: u32 = 0x2A1C_0E01;
/// Filter banks shared by CAN1 and CAN2.
pub const FILTER_BANKS: usize = 28;
/// Messages an RX FIFO holds.
pub const FIFO_DEPTH: usize = 3;

/// The bxCAN's interrupt lines (RM0090 Table 61) as NVIC IRQ numbers.
pub mod irq {
    /// CAN1_TX: RQCPx with TMEIE.
    pub const TX: u32 = 19;
    /// CAN1_RX0: FMP0, FULL0 or FOVR0 with its enable.
    pub const RX0: u32 = 20;
    /// CAN1_RX1.
    pub const RX1: u32 = 21;
}

#[derive(Clone, Copy, Debug, Default)]
struct TxMailbox {
    id: u32,
    dlc: u32,
    low: u32,
    high: u32,
    /// Order of the transmit request, for TXFP (FIFO priority).
    request_seq: u64,
}

#[derive(Clone, Copy, Debug)]
struct RxMessage {
    frame: Frame,
    filter_index: u8,
}

#[derive(Clone, Debug, Default)]
struct RxFifo {
    messages: Vec<RxMessage>,
    full: bool,
    overrun: bool,
}

/// What happened to a frame offered to the controller.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[allow(missing_docs)] // the fields are described by each variant
pub enum Reception {
    /// The controller is not synchronised to the bus or is in init/sleep: frame not seen.
    NotListening,
    /// No filter accepted it.
    Rejected,
    /// Stored in FIFO `fifo` (0 or 1) with filter match index `filter_index`.
    Stored { fifo: u8, filter_index: u8 },
    /// Accepted by a filter into a full FIFO: an overrun (FOVR set); the frame was stored in
    /// place of the newest message (RFLM = 0) or discarded (RFLM = 1).
    Overrun { fifo: u8 },
}

/// Why the controller did not synchronise (reported once, when leaving init).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BitRateMismatch {
    /// Value of CAN_BTR.
    pub btr: u32,
    /// The bit rate it gives with the APB1 clock [bit/s].
    pub configured_bps: u32,
    /// The bus's bit rate [bit/s].
    pub bus_bps: u32,
}

/// An event of the controller's mode machine, for the events log.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModeChange {
    /// Left init mode and synchronised to the bus at this bit rate [bit/s].
    Synchronised(u32),
    /// Left init mode but the bit rate differs from the bus's: stays out of the bus.
    NotSynchronising(BitRateMismatch),
}

/// Bits a frame occupies the bus for, without stuffing: a standard data frame 44 + 8 x DLC, an
/// extended one 64 + 8 x DLC (remote frames carry no data), plus the 3-bit intermission.
pub fn frame_bits(frame: &Frame) -> u64 {
    let header = if frame.extended { 64 } else { 44 };
    let data = if frame.remote {
        0
    } else {
        8 * u64::from(frame.dlc.min(8))
    };
    header + data + 3
}

/// A register access the model does not implement (the address offset within CAN1).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Unmodelled(pub u32);

/// The bxCAN of CAN1 with its filter banks.
#[derive(Clone, Debug)]
pub struct BxCan {
    apb1_hz: u32,
    bus_bps: u32,
    mcr: u32,
    synchronised: bool,
    mismatch_reported: bool,
    rqcp: [bool; 3],
    txok: [bool; 3],
    pending: [Option<TxMailbox>; 3],
    staged: [TxMailbox; 3],
    request_seq: u64,
    /// The mailbox whose frame is on the wire, and the cycle its last bit is sent.
    on_wire: Option<(usize, u64)>,
    fifos: [RxFifo; 2],
    ier: u32,
    btr: u32,
    fmr: u32,
    fm1r: u32,
    fs1r: u32,
    ffa1r: u32,
    fa1r: u32,
    banks: [[u32; 2]; FILTER_BANKS],
}

impl BxCan {
    /// A controller after reset, clocked by APB1 at `apb1_hz`, on a bus of `bus_bps`.
    pub fn new(apb1_hz: u32, bus_bps: u32) -> Self {
        Self {
            apb1_hz,
            bus_bps,
            mcr: MCR_RESET_VALUE,
            synchronised: false,
            mismatch_reported: false,
            rqcp: [false; 3],
            txok: [false; 3],
            pending: [None; 3],
            staged: [TxMailbox::default(); 3],
            request_seq: 0,
            on_wire: None,
            fifos: Default::default(),
            ier: 0,
            btr: BTR_RESET_VALUE,
            fmr: FMR_RESET_VALUE,
            fm1r: 0,
            fs1r: 0,
            ffa1r: 0,
            fa1r: 0,
            banks: [[0; 2]; FILTER_BANKS],
        }
    }

    /// Sets the APB1 clock the bit timing is decoded with (from the RCC model).
    pub fn set_apb1_hz(&mut self, apb1_hz: u32) {
        self.apb1_hz = apb1_hz;
    }

    /// The bit rate CAN_BTR gives with the APB1 clock [bit/s]: APB1 / ((BRP+1) x (1 + TS1+1 + TS2+1)).
    pub fn configured_bps(&self) -> u32 {
        let brp = (self.btr & 0x3ff) + 1;
        let ts1 = ((self.btr >> 16) & 0xf) + 1;
        let ts2 = ((self.btr >> 20) & 0x7) + 1;
        self.apb1_hz / (brp * (1 + ts1 + ts2))
    }

    /// Synchronised to the bus: in normal mode, frames flow in and out.
    pub fn on_bus(&self) -> bool {
        self.synchronised
    }

    fn in_init(&self) -> bool {
        self.mcr & MCR_INRQ != 0
    }

    fn msr(&self) -> u32 {
        let inak = self.in_init() || !self.synchronised && self.mcr & MCR_SLEEP == 0;
        let slak = self.mcr & MCR_SLEEP != 0 && !self.in_init();
        (u32::from(inak) * MSR_INAK) | (u32::from(slak) * MSR_SLAK) | MSR_SAMP_RX
    }

    fn tsr(&self) -> u32 {
        let mut value = 0;
        for (mailbox, pending) in self.pending.iter().enumerate() {
            let shift = 8 * mailbox as u32;
            value |= u32::from(self.rqcp[mailbox]) << shift;
            value |= u32::from(self.txok[mailbox]) << (shift + 1);
            if pending.is_none() {
                value |= 1 << (26 + mailbox);
            }
        }
        value | self.tsr_code() << 24 | self.tsr_low() << 29
    }

    /// CAN_TSR CODE: the next free mailbox, or the pending one of lowest priority if none is free.
    fn tsr_code(&self) -> u32 {
        match self.pending.iter().position(Option::is_none) {
            Some(free) => free as u32,
            None => self.lowest_priority_pending().map_or(0, |m| m as u32),
        }
    }

    /// CAN_TSR LOW: the pending mailbox of lowest priority, when more than one is pending.
    fn tsr_low(&self) -> u32 {
        if self.pending.iter().flatten().count() < 2 {
            return 0;
        }
        self.lowest_priority_pending().map_or(0, |m| 1 << m)
    }

    /// Transmit priority key of a pending mailbox: lower goes first. TXFP = 0: by identifier,
    /// then mailbox number; TXFP = 1: by order of request (RM0090 §32.7.1).
    fn priority_key(&self, mailbox: usize) -> Option<(u64, usize)> {
        let pending = self.pending[mailbox]?;
        let primary = if self.mcr & MCR_TXFP != 0 {
            pending.request_seq
        } else {
            // Identifier bits in arbitration order: STID, then (for extended frames) IDE/EXID.
            u64::from(arbitration_value(pending.id))
        };
        Some((primary, mailbox))
    }

    fn lowest_priority_pending(&self) -> Option<usize> {
        (0..3)
            .filter_map(|m| self.priority_key(m).map(|k| (k, m)))
            .max()
            .map(|(_, m)| m)
    }

    fn highest_priority_pending(&self) -> Option<usize> {
        (0..3)
            .filter_map(|m| self.priority_key(m).map(|k| (k, m)))
            .min()
            .map(|(_, m)| m)
    }

    /// Advances the transmitter to cycle `now` (`cycles_per_bit` at the bus's rate): when the
    /// frame on the wire has been sent, its mailbox completes (RQCP, TXOK, TME) and the frame
    /// is returned; then the pending mailbox of highest priority goes on the wire, right after
    /// the previous frame if one just ended. Off the bus nothing is sent.
    pub fn transmit(&mut self, now: u64, cycles_per_bit: u64) -> Option<Frame> {
        if !self.synchronised {
            self.on_wire = None;
            return None;
        }
        let mut sent = None;
        let mut start = now;
        if let Some((mailbox, done)) = self.on_wire {
            if now < done {
                return None;
            }
            self.on_wire = None;
            start = done;
            if let Some(mailbox_content) = self.pending[mailbox].take() {
                self.rqcp[mailbox] = true;
                self.txok[mailbox] = true;
                let m = mailbox_content;
                sent = Some(Frame::from_mailbox(m.id, m.dlc, m.low, m.high));
            }
        }
        if let Some(mailbox) = self.highest_priority_pending() {
            if let Some(m) = self.pending[mailbox] {
                let frame = Frame::from_mailbox(m.id, m.dlc, m.low, m.high);
                self.on_wire = Some((mailbox, start + frame_bits(&frame) * cycles_per_bit));
            }
        }
        sent
    }

    /// The cycle the frame on the wire will have been sent, if one is.
    pub fn transmit_done_at(&self) -> Option<u64> {
        self.on_wire.map(|(_, done)| done)
    }

    /// Offers a frame seen on the bus: the filters decide which FIFO, if any, stores it.
    pub fn receive(&mut self, frame: &Frame) -> Reception {
        if !self.synchronised || self.fmr & FMR_FINIT != 0 {
            return Reception::NotListening;
        }
        let Some((fifo, filter_index)) = self.match_filters(frame) else {
            return Reception::Rejected;
        };
        let rflm = self.mcr & MCR_RFLM != 0;
        let queue = &mut self.fifos[usize::from(fifo)];
        let message = RxMessage {
            frame: *frame,
            filter_index,
        };
        if queue.messages.len() < FIFO_DEPTH {
            queue.messages.push(message);
            queue.full = queue.messages.len() == FIFO_DEPTH;
            return Reception::Stored { fifo, filter_index };
        }
        queue.overrun = true;
        if !rflm {
            if let Some(newest) = queue.messages.last_mut() {
                *newest = message;
            }
        }
        Reception::Overrun { fifo }
    }

    /// The filter that accepts `frame`: (FIFO, filter match index), after RM0090 §32.7.4's
    /// priority: 32-bit before 16-bit, list before mask, then the lower filter number.
    fn match_filters(&self, frame: &Frame) -> Option<(u8, u8)> {
        let mut numbers = [0u32; 2];
        let mut best: Option<((u8, u8, u32), u8, u8)> = None;
        for bank in 0..self.can1_banks() {
            let bit = 1 << bank;
            let fifo = u8::from(self.ffa1r & bit != 0);
            let list = self.fm1r & bit != 0;
            let wide = self.fs1r & bit != 0;
            let first_number = numbers[usize::from(fifo)];
            let count = match (wide, list) {
                (true, false) => 1,
                (true, true) | (false, false) => 2,
                (false, true) => 4,
            };
            numbers[usize::from(fifo)] += count;
            if self.fa1r & bit == 0 {
                continue;
            }
            let Some(offset) = self.bank_match(bank, frame, wide, list) else {
                continue;
            };
            let number = first_number + offset;
            let key = (u8::from(!wide), u8::from(!list), number);
            if best.is_none_or(|(best_key, ..)| key < best_key) {
                best = Some((key, fifo, number as u8));
            }
        }
        best.map(|(_, fifo, number)| (fifo, number))
    }

    /// Banks CAN1 owns: those below CAN2SB (FMR bits 13:8).
    fn can1_banks(&self) -> usize {
        (((self.fmr >> 8) & 0x3f) as usize).min(FILTER_BANKS)
    }

    /// Which filter of `bank` (0-based within the bank) accepts `frame`, if any.
    fn bank_match(&self, bank: usize, frame: &Frame, wide: bool, list: bool) -> Option<u32> {
        let [r1, r2] = self.banks[bank];
        if wide {
            let id = frame.id_register();
            return match list {
                false => ((id ^ r1) & r2 & !1 == 0).then_some(0),
                true => [r1, r2]
                    .iter()
                    .position(|&r| r & !1 == id)
                    .map(|i| i as u32),
            };
        }
        let id = frame.id_halfword();
        let halves = [r1 & 0xffff, r1 >> 16, r2 & 0xffff, r2 >> 16];
        match list {
            false => {
                // Two filters: (id, mask) = (R1 low, R1 high) and (R2 low, R2 high).
                let pairs = [(halves[0], halves[1]), (halves[2], halves[3])];
                pairs
                    .iter()
                    .position(|&(want, mask)| (id ^ want) & mask == 0)
                    .map(|i| i as u32)
            }
            true => halves.iter().position(|&want| want == id).map(|i| i as u32),
        }
    }

    /// Level of the controller's NVIC lines: (IRQ number, asserted).
    pub fn irq_lines(&self) -> [(u32, bool); 3] {
        let tx = self.ier & IER_TMEIE != 0 && self.rqcp.iter().any(|&r| r);
        let rx = |fifo: usize| {
            let queue = &self.fifos[fifo];
            let shift = 1 + 3 * fifo as u32;
            let enabled = |bit: u32| self.ier & (1 << (shift + bit)) != 0;
            enabled(0) && !queue.messages.is_empty()
                || enabled(1) && queue.full
                || enabled(2) && queue.overrun
        };
        [(irq::TX, tx), (irq::RX0, rx(0)), (irq::RX1, rx(1))]
    }

    /// Messages waiting in FIFO `fifo`.
    pub fn fifo_level(&self, fifo: usize) -> usize {
        self.fifos[fifo].messages.len()
    }

    /// Reads the 32-bit register at `offset` (RM0090 §32.9).
    pub fn read(&self, offset: u32) -> Result<u32, Unmodelled> {
        Ok(match offset {
            0x000 => self.mcr,
            0x004 => self.msr(),
            0x008 => self.tsr(),
            0x00c | 0x010 => self.rfr(((offset - 0x00c) / 4) as usize),
            0x014 => self.ier,
            0x018 => 0, // ESR: no errors are modelled
            0x01c => self.btr,
            0x180..=0x1af => {
                self.read_tx_mailbox(((offset - 0x180) / 0x10) as usize, offset % 0x10)
            }
            0x1b0..=0x1cf => {
                self.read_rx_mailbox(((offset - 0x1b0) / 0x10) as usize, offset % 0x10)
            }
            0x200 => self.fmr,
            0x204 => self.fm1r,
            0x20c => self.fs1r,
            0x214 => self.ffa1r,
            0x21c => self.fa1r,
            0x240..=0x31f => {
                self.banks[((offset - 0x240) / 8) as usize][((offset % 8) / 4) as usize]
            }
            _ => return Err(Unmodelled(offset)),
        })
    }

    fn rfr(&self, fifo: usize) -> u32 {
        let queue = &self.fifos[fifo];
        queue.messages.len() as u32
            | (u32::from(queue.full) * RF_FULL)
            | (u32::from(queue.overrun) * RF_FOVR)
    }

    fn read_tx_mailbox(&self, mailbox: usize, register: u32) -> u32 {
        let data = self.pending[mailbox].unwrap_or(self.staged[mailbox]);
        let txrq = u32::from(self.pending[mailbox].is_some());
        match register {
            0x0 => data.id & !TXRQ | txrq,
            0x4 => data.dlc,
            0x8 => data.low,
            _ => data.high,
        }
    }

    fn read_rx_mailbox(&self, fifo: usize, register: u32) -> u32 {
        let Some(message) = self.fifos[fifo].messages.first() else {
            return 0;
        };
        let frame = &message.frame;
        let word = |range: core::ops::Range<usize>| {
            u32::from_le_bytes(frame.data[range].try_into().unwrap_or([0; 4]))
        };
        match register {
            0x0 => frame.id_register(),
            0x4 => u32::from(frame.dlc) | u32::from(message.filter_index) << 8,
            0x8 => word(0..4),
            _ => word(4..8),
        }
    }

    /// Writes the 32-bit register at `offset`; a mode change is returned for the events log.
    pub fn write(&mut self, offset: u32, value: u32) -> Result<Option<ModeChange>, Unmodelled> {
        match offset {
            0x000 => return self.write_mcr(value),
            0x004 => {} // MSR: ERRI/WKUI/SLAKI are never set, writing 1 clears nothing
            0x008 => self.write_tsr(value),
            0x00c | 0x010 => self.write_rfr(((offset - 0x00c) / 4) as usize, value),
            0x014 => self.ier = value & 0x0003_8f7f,
            0x01c if value & BTR_TEST_MODES != 0 => return Err(Unmodelled(offset)),
            0x01c if self.in_init() => self.btr = value & 0x037f_03ff,
            0x01c => {} // BTR is write-protected outside init mode
            0x180..=0x1af => {
                self.write_tx_mailbox(((offset - 0x180) / 0x10) as usize, offset % 0x10, value)
            }
            0x200 => self.fmr = value & 0x3f01,
            0x204 => self.fm1r = value & 0x0fff_ffff,
            0x20c => self.fs1r = value & 0x0fff_ffff,
            0x214 => self.ffa1r = value & 0x0fff_ffff,
            0x21c => self.fa1r = value & 0x0fff_ffff,
            // Filter registers: writable when the bank is inactive or in filter init mode.
            0x240..=0x31f => {
                let bank = ((offset - 0x240) / 8) as usize;
                if self.fa1r & (1 << bank) == 0 || self.fmr & FMR_FINIT != 0 {
                    self.banks[bank][((offset % 8) / 4) as usize] = value;
                }
            }
            _ => return Err(Unmodelled(offset)),
        }
        Ok(None)
    }

    fn write_mcr(&mut self, value: u32) -> Result<Option<ModeChange>, Unmodelled> {
        if value & MCR_TTCM != 0 {
            return Err(Unmodelled(0));
        }
        if value & MCR_RESET != 0 {
            *self = Self::new(self.apb1_hz, self.bus_bps);
            return Ok(None);
        }
        let was_init_or_sleep = self.mcr & (MCR_INRQ | MCR_SLEEP) != 0;
        self.mcr = value & 0x0001_00ff;
        if self.mcr & (MCR_INRQ | MCR_SLEEP) != 0 {
            self.synchronised = false;
            self.on_wire = None;
            return Ok(None);
        }
        if !was_init_or_sleep || self.synchronised {
            return Ok(None);
        }
        // Leaving init/sleep: 11 recessive bits at the configured rate synchronise it, which
        // happens only if that rate is the bus's.
        let configured_bps = self.configured_bps();
        if configured_bps == self.bus_bps {
            self.synchronised = true;
            return Ok(Some(ModeChange::Synchronised(configured_bps)));
        }
        if self.mismatch_reported {
            return Ok(None);
        }
        self.mismatch_reported = true;
        let mismatch = BitRateMismatch {
            btr: self.btr,
            configured_bps,
            bus_bps: self.bus_bps,
        };
        Ok(Some(ModeChange::NotSynchronising(mismatch)))
    }

    fn write_tsr(&mut self, value: u32) {
        for mailbox in 0..3 {
            let shift = 8 * mailbox as u32;
            if value & (1 << shift) != 0 {
                self.rqcp[mailbox] = false;
                self.txok[mailbox] = false;
            }
            // ABRQx: abort a pending request.
            let on_wire = self.on_wire.is_some_and(|(m, _)| m == mailbox);
            if value & (1 << (shift + 7)) != 0 && !on_wire && self.pending[mailbox].take().is_some()
            {
                self.rqcp[mailbox] = true;
                self.txok[mailbox] = false;
            }
        }
    }

    fn write_rfr(&mut self, fifo: usize, value: u32) {
        let queue = &mut self.fifos[fifo];
        if value & RF_FULL != 0 {
            queue.full = false;
        }
        if value & RF_FOVR != 0 {
            queue.overrun = false;
        }
        if value & RF_RFOM != 0 && !queue.messages.is_empty() {
            queue.messages.remove(0);
            queue.full = false;
        }
    }

    fn write_tx_mailbox(&mut self, mailbox: usize, register: u32, value: u32) {
        // A pending mailbox is write-protected until it completes or is aborted.
        if self.pending[mailbox].is_some() {
            return;
        }
        let staged = &mut self.staged[mailbox];
        match register {
            0x0 => staged.id = value & !TXRQ,
            0x4 => staged.dlc = value & 0xffff_010f,
            0x8 => staged.low = value,
            _ => staged.high = value,
        }
        if register == 0 && value & TXRQ != 0 {
            self.request_seq += 1;
            staged.request_seq = self.request_seq;
            self.pending[mailbox] = Some(*staged);
            self.rqcp[mailbox] = false;
            self.txok[mailbox] = false;
        }
    }
}

/// The identifier bits in the order they are arbitrated on the bus (lower wins): the 11 base
/// bits, then SRR/IDE (1 for extended), then the 18 extension bits.
fn arbitration_value(id_register: u32) -> u32 {
    if id_register & IDE != 0 {
        let id = id_register >> 3;
        (id >> 18) << 19 | 1 << 18 | (id & 0x3_ffff)
    } else {
        (id_register >> 21) << 19
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const APB1_HZ: u32 = 42_000_000;
    const BTR_1M: u32 = 0x001a_0002;

    /// A controller in normal mode on a 1 Mbit/s bus, filters as `setup` leaves them.
    fn running(setup: impl FnOnce(&mut BxCan)) -> BxCan {
        let mut can = BxCan::new(APB1_HZ, 1_000_000);
        can.write(0x000, MCR_INRQ).unwrap();
        can.write(0x01c, BTR_1M).unwrap();
        can.write(0x200, FMR_RESET_VALUE).unwrap();
        setup(&mut can);
        can.write(0x200, FMR_RESET_VALUE & !FMR_FINIT).unwrap();
        assert_eq!(
            can.write(0x000, 0).unwrap(),
            Some(ModeChange::Synchronised(1_000_000))
        );
        can
    }

    fn std16(id: u16) -> u32 {
        u32::from(id) << 5
    }

    fn frame(id: u16) -> Frame {
        Frame::standard(id, &[1, 2, 3])
    }

    #[test]
    fn reset_values_are_rm0090s() {
        let can = BxCan::new(APB1_HZ, 1_000_000);
        assert_eq!(can.read(0x000), Ok(MCR_RESET_VALUE));
        assert_eq!(can.read(0x004).unwrap() & 3, MSR_SLAK);
        assert_eq!(can.read(0x008).unwrap() & 0x1c00_0000, 0x1c00_0000);
        assert_eq!(can.read(0x01c), Ok(BTR_RESET_VALUE));
        assert_eq!(can.read(0x200), Ok(FMR_RESET_VALUE));
    }

    #[test]
    fn init_request_is_acknowledged_and_sleep_left() {
        let mut can = BxCan::new(APB1_HZ, 1_000_000);
        can.write(0x000, MCR_INRQ).unwrap();
        assert_eq!(can.read(0x004).unwrap() & 3, MSR_INAK);
    }

    #[test]
    fn btr_decodes_to_the_bit_rate_and_a_mismatch_never_syncs() {
        let mut can = BxCan::new(APB1_HZ, 1_000_000);
        can.write(0x000, MCR_INRQ).unwrap();
        can.write(0x01c, 0x001a_0005).unwrap();
        assert_eq!(can.configured_bps(), 500_000);
        let change = can.write(0x000, 0).unwrap();
        assert_eq!(
            change,
            Some(ModeChange::NotSynchronising(BitRateMismatch {
                btr: 0x001a_0005,
                configured_bps: 500_000,
                bus_bps: 1_000_000
            }))
        );
        assert_eq!(
            can.read(0x004).unwrap() & MSR_INAK,
            MSR_INAK,
            "stays in sync search"
        );
        assert_eq!(can.receive(&frame(0x100)), Reception::NotListening);
    }

    #[test]
    fn btr_is_write_protected_outside_init() {
        let mut can = running(|_| {});
        can.write(0x01c, 0x001a_0005).unwrap();
        assert_eq!(can.read(0x01c), Ok(BTR_1M));
    }

    #[test]
    fn list16_passes_only_listed_ids_with_their_filter_index() {
        let mut can = running(|can| {
            can.write(0x204, 1).unwrap(); // bank 0 list mode, 16-bit, FIFO 0
            can.write(0x240, std16(0x100) | std16(0x600) << 16).unwrap();
            can.write(0x244, std16(0x100) | std16(0x600) << 16).unwrap();
            can.write(0x21c, 1).unwrap();
        });
        assert_eq!(
            can.receive(&frame(0x100)),
            Reception::Stored {
                fifo: 0,
                filter_index: 0
            }
        );
        assert_eq!(
            can.receive(&frame(0x600)),
            Reception::Stored {
                fifo: 0,
                filter_index: 1
            }
        );
        for foreign in [0x101, 0x180, 0x601, 0x700, 0x000, 0x7ff] {
            assert_eq!(
                can.receive(&frame(foreign)),
                Reception::Rejected,
                "{foreign:#x}"
            );
        }
        let remote = Frame {
            remote: true,
            ..frame(0x100)
        };
        assert_eq!(
            can.receive(&remote),
            Reception::Rejected,
            "list entries are data frames"
        );
        assert_eq!(can.read(0x1b4).unwrap() >> 8 & 0xff, 0, "FMI of the oldest");
    }

    #[test]
    fn mask16_passes_ids_equal_under_the_mask() {
        let mut can = running(|can| {
            // Filter 0: 0x100 under mask 0x7f0 (ids 0x100..0x10f); filter 1: 0x700 exactly.
            can.write(0x240, std16(0x100) | (std16(0x7f0) << 16))
                .unwrap();
            can.write(0x244, std16(0x700) | (0xfff8 << 16)).unwrap();
            can.write(0x214, 1).unwrap(); // FIFO 1
            can.write(0x21c, 1).unwrap();
        });
        assert_eq!(
            can.receive(&frame(0x10f)),
            Reception::Stored {
                fifo: 1,
                filter_index: 0
            }
        );
        assert_eq!(
            can.receive(&frame(0x700)),
            Reception::Stored {
                fifo: 1,
                filter_index: 1
            }
        );
        assert_eq!(can.receive(&frame(0x110)), Reception::Rejected);
        assert_eq!(can.receive(&frame(0x701)), Reception::Rejected);
    }

    #[test]
    fn mask32_matches_extended_ids() {
        let ext = |id: u32| id << 3 | IDE;
        let mut can = running(|can| {
            can.write(0x20c, 1).unwrap(); // 32-bit scale, mask mode
            can.write(0x240, ext(0x1234_5600)).unwrap();
            can.write(0x244, ext(0x1fff_ff00) | IDE | RTR).unwrap();
            can.write(0x21c, 1).unwrap();
        });
        let extended = |id| Frame {
            id,
            extended: true,
            ..frame(0)
        };
        assert_eq!(
            can.receive(&extended(0x1234_56ab)),
            Reception::Stored {
                fifo: 0,
                filter_index: 0
            }
        );
        assert_eq!(can.receive(&extended(0x1234_57ab)), Reception::Rejected);
        assert_eq!(
            can.receive(&frame(0x091)),
            Reception::Rejected,
            "IDE is under the mask"
        );
    }

    #[test]
    fn list32_numbers_filters_per_fifo_and_prefers_32_bit() {
        let mut can = running(|can| {
            // Bank 0: 16-bit list, FIFO 0 (numbers 0..3); bank 1: 32-bit list, FIFO 0 (4, 5).
            can.write(0x204, 0b11).unwrap();
            can.write(0x20c, 0b10).unwrap();
            can.write(0x240, std16(0x123) | std16(0x123) << 16).unwrap();
            can.write(0x244, std16(0x123) | std16(0x123) << 16).unwrap();
            can.write(0x248, 0x7ff << 21).unwrap();
            can.write(0x24c, 0x123 << 21).unwrap();
            can.write(0x21c, 0b11).unwrap();
        });
        assert_eq!(
            can.receive(&frame(0x123)),
            Reception::Stored {
                fifo: 0,
                filter_index: 5
            }
        );
        assert_eq!(
            can.receive(&frame(0x7ff)),
            Reception::Stored {
                fifo: 0,
                filter_index: 4
            }
        );
    }

    #[test]
    fn inactive_banks_and_filter_init_pass_nothing() {
        let mut can = running(|can| {
            can.write(0x240, 0).unwrap(); // mask 0: would pass everything
            can.write(0x244, 0).unwrap();
        });
        assert_eq!(can.receive(&frame(0x100)), Reception::Rejected);
        can.write(0x21c, 1).unwrap();
        assert!(matches!(
            can.receive(&frame(0x100)),
            Reception::Stored { .. }
        ));
        can.write(0x200, FMR_RESET_VALUE).unwrap();
        assert_eq!(can.receive(&frame(0x100)), Reception::NotListening);
    }

    fn pass_all() -> BxCan {
        running(|can| {
            can.write(0x21c, 1).unwrap();
        })
    }

    #[test]
    fn fifo_holds_three_then_overruns_overwriting_the_newest() {
        let mut can = pass_all();
        can.write(0x014, 0b1110).unwrap(); // FMPIE0, FFIE0, FOVIE0
        for id in 1..=3 {
            assert!(matches!(can.receive(&frame(id)), Reception::Stored { .. }));
        }
        assert_eq!(can.read(0x00c), Ok(3 | RF_FULL));
        assert_eq!(can.receive(&frame(4)), Reception::Overrun { fifo: 0 });
        assert_eq!(can.read(0x00c), Ok(3 | RF_FULL | RF_FOVR));
        let mut ids = vec![];
        while can.fifo_level(0) > 0 {
            ids.push(can.read(0x1b0).unwrap() >> 21);
            can.write(0x00c, RF_RFOM).unwrap();
        }
        assert_eq!(ids, [1, 2, 4]);
        assert!(
            can.irq_lines()[1].1,
            "FOVR0 still asserts RX0 until cleared"
        );
        can.write(0x00c, RF_FOVR).unwrap();
        assert!(!can.irq_lines()[1].1);
    }

    #[test]
    fn rflm_discards_the_frame_that_overruns() {
        let mut can = pass_all();
        can.write(0x000, MCR_RFLM).unwrap();
        for id in 1..=4 {
            can.receive(&frame(id));
        }
        can.write(0x00c, RF_RFOM).unwrap();
        can.write(0x00c, RF_RFOM).unwrap();
        assert_eq!(can.read(0x1b0).unwrap() >> 21, 3);
    }

    #[test]
    fn fmpie0_raises_rx0_while_the_fifo_holds_a_message() {
        let mut can = pass_all();
        can.write(0x014, 0b10).unwrap();
        assert!(!can.irq_lines()[1].1);
        can.receive(&frame(0x100));
        assert_eq!(can.irq_lines()[1], (irq::RX0, true));
        assert_eq!(can.read(0x1b8), Ok(u32::from_le_bytes([1, 2, 3, 0])));
        can.write(0x00c, RF_RFOM).unwrap();
        assert!(!can.irq_lines()[1].1);
    }

    /// Everything the controller sends, with the cycle each frame's last bit went out.
    fn drain(can: &mut BxCan) -> Vec<(u64, Frame)> {
        let mut sent = vec![];
        for now in 0..2_000 {
            if let Some(frame) = can.transmit(now * 10, 1) {
                sent.push((now * 10, frame));
            }
        }
        sent
    }

    fn request(can: &mut BxCan, mailbox: u32, id: u16) {
        let base = 0x180 + 0x10 * mailbox;
        can.write(base + 4, 2).unwrap();
        can.write(base + 8, 0xaabb).unwrap();
        can.write(base, u32::from(id) << 21 | TXRQ).unwrap();
    }

    #[test]
    fn mailboxes_go_out_lowest_id_first_and_complete() {
        let mut can = pass_all();
        request(&mut can, 0, 0x300);
        request(&mut can, 1, 0x100);
        request(&mut can, 2, 0x200);
        let tsr = can.read(0x008).unwrap();
        assert_eq!(tsr & 0x1c00_0000, 0, "no mailbox empty");
        assert_eq!(
            tsr >> 24 & 3,
            0,
            "CODE: the lowest-priority pending mailbox"
        );
        assert_eq!(tsr >> 29, 0b001, "LOW: mailbox 0");
        // 2 data bytes: 47 + 16 = 63 bits each, back to back from cycle 0, 1 cycle per bit.
        let sent = drain(&mut can);
        let ids: Vec<(u64, u32)> = sent.iter().map(|(at, f)| (*at, f.id)).collect();
        assert_eq!(ids, [(70, 0x100), (130, 0x200), (190, 0x300)]);
        let tsr = can.read(0x008).unwrap();
        assert_eq!(
            tsr & 0x1c03_0303,
            0x1c03_0303,
            "all empty, RQCP and TXOK set"
        );
        assert_eq!(can.transmit(10_000, 1), None);
    }

    #[test]
    fn txfp_sends_in_request_order() {
        let mut can = pass_all();
        can.write(0x000, MCR_TXFP).unwrap();
        request(&mut can, 2, 0x300);
        request(&mut can, 0, 0x100);
        let ids: Vec<u32> = drain(&mut can).iter().map(|(_, f)| f.id).collect();
        assert_eq!(ids, [0x300, 0x100]);
    }

    #[test]
    fn transmitted_frame_is_the_mailbox_content() {
        let mut can = pass_all();
        request(&mut can, 1, 0x181);
        assert_eq!(can.transmit(0, 1), None, "goes on the wire");
        assert_eq!(
            can.read(0x008).unwrap() & (1 << 27),
            0,
            "TME1 clear while sending"
        );
        assert_eq!(can.transmit_done_at(), Some(63));
        assert_eq!(can.transmit(62, 1), None);
        assert_eq!(
            can.transmit(63, 1),
            Some(Frame::standard(0x181, &[0xbb, 0xaa]))
        );
        assert_eq!(frame_bits(&Frame::standard(0x181, &[0; 8])), 111);
    }

    #[test]
    fn nothing_goes_out_before_synchronisation_and_abort_completes() {
        let mut can = BxCan::new(APB1_HZ, 1_000_000);
        can.write(0x000, MCR_INRQ).unwrap();
        request(&mut can, 0, 0x100);
        assert_eq!(drain(&mut can), []);
        can.write(0x008, 1 << 7).unwrap();
        assert_eq!(
            can.read(0x008).unwrap() & 0x0400_0003,
            0x0400_0001,
            "TME0, RQCP0, no TXOK0"
        );
    }

    #[test]
    fn unknown_offsets_are_refused() {
        let mut can = BxCan::new(APB1_HZ, 1_000_000);
        assert_eq!(can.read(0x020), Err(Unmodelled(0x020)));
        assert_eq!(can.write(0x400, 0), Err(Unmodelled(0x400)));
        can.write(0x000, MCR_INRQ).unwrap();
        assert_eq!(can.write(0x01c, BTR_1M | 1 << 30), Err(Unmodelled(0x01c)));
    }
}
