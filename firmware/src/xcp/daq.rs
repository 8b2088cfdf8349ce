//! Dynamic DAQ: lists of ODTs of entries, allocated in the standard's order (FREE_DAQ,
//! ALLOC_DAQ, ALLOC_ODT, ALLOC_ODT_ENTRY), each list sampled on an event channel.
//!
//! The pools are flat and fixed ([`MAX_DAQ_LISTS`], [`MAX_ODTS`], [`MAX_ODT_ENTRIES`]):
//! ALLOC_ODT must name the lists in increasing order and ALLOC_ODT_ENTRY the ODTs in
//! increasing absolute order (ERR_SEQUENCE otherwise), so that an ODT's index in the pool is
//! its absolute ODT number, the packet identifier of its data packets.

use core::ops::Range;

use heapless::Vec;

use super::packet::XcpError;

/// DAQ lists a master can allocate.
pub const MAX_DAQ_LISTS: usize = 4;
/// ODTs over all lists.
pub const MAX_ODTS: usize = 16;
/// ODT entries over all ODTs.
pub const MAX_ODT_ENTRIES: usize = 64;
/// The event channels: 0 = "exchange" (once per answered Motion), 1 = "tick".
pub const EVENT_CHANNELS: [&str; 2] = ["exchange", "tick"];
/// Event channel of the exchange.
pub const EVENT_EXCHANGE: u16 = 0;
/// Event channel of the tick.
pub const EVENT_TICK: u16 = 1;

/// One ODT entry: `size` bytes at `address` (packed: 5 bytes in the pool, not 8).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(C, packed)]
pub struct OdtEntry {
    /// Address of the first byte.
    pub address: u32,
    /// Bytes (0 = not written yet).
    pub size: u8,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
struct Odt {
    first_entry: u8,
    entries: u8,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
struct DaqList {
    first_odt: u8,
    odts: u8,
    event: Option<u16>,
    prescaler: u8,
    countdown: u8,
    selected: bool,
    running: bool,
}

/// Absolute entry indices: the entry pointed at and its ODT's `start..end`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Pointer {
    at: usize,
    start: usize,
    end: usize,
}

impl Odt {
    /// Its entries' indices in the entry pool.
    fn range(&self) -> Range<usize> {
        wide(self.first_entry)..wide(self.first_entry) + wide(self.entries)
    }
}

impl DaqList {
    /// Its ODTs' indices in the ODT pool (their absolute numbers).
    fn range(&self) -> Range<usize> {
        wide(self.first_odt)..wide(self.first_odt) + wide(self.odts)
    }
}

/// A pool index as stored (every pool holds fewer than 256).
fn narrow(index: usize) -> u8 {
    u8::try_from(index).unwrap_or(u8::MAX)
}

fn wide(index: u8) -> usize {
    usize::from(index)
}

const _: () = assert!(MAX_ODTS < 256 && MAX_ODT_ENTRIES < 256);

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Freed,
    Lists,
    Odts,
    Entries,
}

/// The DAQ configuration and its run state.
#[derive(Debug, Clone)]
pub struct Daq {
    phase: Phase,
    lists: Vec<DaqList, MAX_DAQ_LISTS>,
    odts: Vec<Odt, MAX_ODTS>,
    entries: Vec<OdtEntry, MAX_ODT_ENTRIES>,
    /// The entry SET_DAQ_PTR points at, with its ODT's entries.
    pointer: Option<Pointer>,
}

impl Default for Daq {
    fn default() -> Self {
        Self {
            phase: Phase::Freed,
            lists: Vec::new(),
            odts: Vec::new(),
            entries: Vec::new(),
            pointer: None,
        }
    }
}

impl Daq {
    /// FREE_DAQ: everything stopped and freed.
    pub fn free(&mut self) {
        *self = Self::default();
    }

    /// Whether any list is running.
    pub fn running(&self) -> bool {
        self.lists.iter().any(|l| l.running)
    }

    /// ALLOC_DAQ.
    pub fn alloc_lists(&mut self, count: u16) -> Result<(), XcpError> {
        if self.phase != Phase::Freed || !self.lists.is_empty() {
            return Err(XcpError::Sequence);
        }
        if usize::from(count) > MAX_DAQ_LISTS {
            return Err(XcpError::MemoryOverflow);
        }
        for _ in 0..count {
            self.lists
                .push(DaqList::default())
                .map_err(|_| XcpError::MemoryOverflow)?;
        }
        self.phase = Phase::Lists;
        Ok(())
    }

    /// ALLOC_ODT.
    pub fn alloc_odts(&mut self, list: u16, count: u8) -> Result<(), XcpError> {
        if !matches!(self.phase, Phase::Lists | Phase::Odts) {
            return Err(XcpError::Sequence);
        }
        let index = usize::from(list);
        if index >= self.lists.len() {
            return Err(XcpError::OutOfRange);
        }
        // Lists in increasing order, each once.
        if self.lists.iter().skip(index).any(|l| l.odts > 0) {
            return Err(XcpError::Sequence);
        }
        let first_odt = self.odts.len();
        if first_odt + usize::from(count) > MAX_ODTS {
            return Err(XcpError::MemoryOverflow);
        }
        for _ in 0..count {
            self.odts
                .push(Odt::default())
                .map_err(|_| XcpError::MemoryOverflow)?;
        }
        if let Some(l) = self.lists.get_mut(index) {
            l.first_odt = narrow(first_odt);
            l.odts = count;
        }
        self.phase = Phase::Odts;
        Ok(())
    }

    /// ALLOC_ODT_ENTRY.
    pub fn alloc_entries(&mut self, list: u16, odt: u8, count: u8) -> Result<(), XcpError> {
        if !matches!(self.phase, Phase::Odts | Phase::Entries) {
            return Err(XcpError::Sequence);
        }
        let absolute = self.absolute_odt(list, odt)?;
        if self.odts.iter().skip(absolute).any(|o| o.entries > 0) {
            return Err(XcpError::Sequence);
        }
        let first_entry = self.entries.len();
        if first_entry + usize::from(count) > MAX_ODT_ENTRIES {
            return Err(XcpError::MemoryOverflow);
        }
        for _ in 0..count {
            self.entries
                .push(OdtEntry::default())
                .map_err(|_| XcpError::MemoryOverflow)?;
        }
        if let Some(o) = self.odts.get_mut(absolute) {
            o.first_entry = narrow(first_entry);
            o.entries = count;
        }
        self.phase = Phase::Entries;
        Ok(())
    }

    fn absolute_odt(&self, list: u16, odt: u8) -> Result<usize, XcpError> {
        let l = self
            .lists
            .get(usize::from(list))
            .ok_or(XcpError::OutOfRange)?;
        if odt >= l.odts {
            return Err(XcpError::OutOfRange);
        }
        Ok(wide(l.first_odt) + usize::from(odt))
    }

    fn list(&self, list: u16) -> Result<&DaqList, XcpError> {
        self.lists
            .get(usize::from(list))
            .ok_or(XcpError::OutOfRange)
    }

    /// SET_DAQ_PTR.
    pub fn set_pointer(&mut self, list: u16, odt: u8, entry: u8) -> Result<(), XcpError> {
        if self.list(list)?.running {
            return Err(XcpError::DaqActive);
        }
        let o = self
            .odts
            .get(self.absolute_odt(list, odt)?)
            .copied()
            .ok_or(XcpError::OutOfRange)?;
        if entry >= o.entries {
            return Err(XcpError::OutOfRange);
        }
        let range = o.range();
        self.pointer = Some(Pointer {
            at: range.start + usize::from(entry),
            start: range.start,
            end: range.end,
        });
        Ok(())
    }

    /// WRITE_DAQ: the entry the pointer is at, then the pointer moves to the next one.
    /// `odt_room` is the data bytes one ODT may carry (MAX_DTO - 1).
    pub fn write_entry(&mut self, entry: OdtEntry, odt_room: usize) -> Result<(), XcpError> {
        let Pointer { at, start, end } = self.pointer.ok_or(XcpError::Sequence)?;
        if at >= end {
            return Err(XcpError::OutOfRange);
        }
        let others: usize = self
            .entries
            .get(start..end)
            .unwrap_or(&[])
            .iter()
            .enumerate()
            .filter(|(i, _)| start + i != at)
            .map(|(_, e)| usize::from(e.size))
            .sum();
        if others + usize::from(entry.size) > odt_room {
            return Err(XcpError::DaqConfig);
        }
        let slot = self.entries.get_mut(at).ok_or(XcpError::OutOfRange)?;
        *slot = entry;
        self.pointer = Some(Pointer {
            at: at + 1,
            start,
            end,
        });
        Ok(())
    }

    /// SET_DAQ_LIST_MODE (the only mode supported: DAQ direction, PIDs on, no timestamp).
    pub fn set_mode(&mut self, list: u16, event: u16, prescaler: u8) -> Result<(), XcpError> {
        if self.list(list)?.running {
            return Err(XcpError::DaqActive);
        }
        if usize::from(event) >= EVENT_CHANNELS.len() || prescaler == 0 {
            return Err(XcpError::OutOfRange);
        }
        if let Some(l) = self.lists.get_mut(usize::from(list)) {
            l.event = Some(event);
            l.prescaler = prescaler;
        }
        Ok(())
    }

    /// START_STOP_DAQ_LIST: 0 stop, 1 start, 2 select. Returns the list's first PID.
    pub fn start_stop(&mut self, mode: u8, list: u16) -> Result<u8, XcpError> {
        let l = *self.list(list)?;
        if mode > 2 {
            return Err(XcpError::OutOfRange);
        }
        if mode != 0 && (l.event.is_none() || !self.configured(&l)) {
            return Err(XcpError::DaqConfig);
        }
        // The ODTs of the lists before it (also for a list without ODTs).
        let before: usize = self
            .lists
            .iter()
            .take(usize::from(list))
            .map(|l| wide(l.odts))
            .sum();
        let first_pid = u8::try_from(before).map_err(|_| XcpError::OutOfRange)?;
        if let Some(l) = self.lists.get_mut(usize::from(list)) {
            match mode {
                0 => l.running = false,
                1 => {
                    l.running = true;
                    l.countdown = 0;
                }
                _ => l.selected = true,
            }
        }
        Ok(first_pid)
    }

    /// Whether every entry of a list's ODTs has been written.
    fn configured(&self, list: &DaqList) -> bool {
        let odts = self.odts.get(list.range()).unwrap_or(&[]);
        list.odts > 0
            && odts.iter().all(|o| {
                o.entries > 0
                    && self
                        .entries
                        .get(o.range())
                        .is_some_and(|es| es.iter().all(|e| e.size > 0))
            })
    }

    /// START_STOP_SYNCH: 0 stop all, 1 start the selected, 2 stop the selected.
    pub fn start_stop_synch(&mut self, mode: u8) -> Result<(), XcpError> {
        if mode > 2 {
            return Err(XcpError::OutOfRange);
        }
        for l in self.lists.iter_mut() {
            match mode {
                0 => l.running = false,
                1 if l.selected => {
                    l.running = true;
                    l.countdown = 0;
                }
                2 if l.selected => l.running = false,
                _ => {}
            }
            if mode != 0 {
                l.selected = false;
            }
        }
        Ok(())
    }

    /// Counts `event` down on every running list bound to it and calls `odt` with each
    /// due ODT's absolute number and entries.
    pub fn on_event(&mut self, event: u16, mut odt: impl FnMut(u8, &[OdtEntry])) {
        for l in self.lists.iter_mut() {
            if !l.running || l.event != Some(event) {
                continue;
            }
            if l.countdown > 0 {
                l.countdown -= 1;
                continue;
            }
            l.countdown = l.prescaler.saturating_sub(1);
            for absolute in l.range() {
                let Some(o) = self.odts.get(absolute) else {
                    continue;
                };
                let entries = self.entries.get(o.range()).unwrap_or(&[]);
                if let Ok(pid) = u8::try_from(absolute) {
                    odt(pid, entries);
                }
            }
        }
    }
}
