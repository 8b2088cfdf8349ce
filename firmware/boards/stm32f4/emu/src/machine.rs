//! The emulated STM32F405: a Unicorn Cortex-M4 with the board's memory map (flash and its
//! alias at 0, SRAM, the peripherals and their bit-band alias, the System Control Space) and
//! the run loop that advances emulated time, moves frames between the bxCAN and a [`Bus`],
//! takes interrupts and sleeps in `wfi` until the next event.
//!
//! Time: the block hook adds each translated block's instruction count (decoded once per
//! block) to the cycle count, one cycle per instruction at 168 MHz, plus [`ENTRY_CYCLES`] per
//! exception entry; a slice of execution stops at the next timer event.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};

use unicorn_engine::{Arch, ControlType, HookType, MemType, Mode, Prot, RegisterARM, Unicorn};

use crate::bus::{Bus, BusError};
use crate::clock::Cycles;
use crate::elf::Image;
use crate::events::{Event, Recorder};
use crate::exceptions;
use crate::periph::rcc::Rcc;
use crate::peripherals::{Peripherals, SCS_BASE, TIM2_IRQ};

/// Cycles of an exception entry (the Cortex-M4's 12-cycle latency, zero wait states).
pub const ENTRY_CYCLES: Cycles = 12;
/// Longest slice of execution between two looks at the bus [cycles] (50 us).
const MAX_SLICE: Cycles = 8_400;
/// Slice while an interrupt is pending but masked, to take it soon after it is unmasked.
const MASKED_SLICE: Cycles = 16;
const FLASH_BASE: u64 = 0x0800_0000;
const FLASH_SIZE: u64 = 1 << 20;
const SRAM_BASE: u64 = 0x2000_0000;
const SRAM_SIZE: u64 = 128 << 10;
const PERIPH_BASE: u64 = 0x4000_0000;
const PERIPH_SIZE: u64 = 0x8_0000;
const BITBAND_BASE: u64 = 0x4200_0000;
const WFI: u16 = 0xbf30;
/// Unicorn's translated-code buffer [bytes]. Its default, 1 GiB, is reserved up front and
/// fails in a small VM without overcommit; the board's code is 12 KiB.
const TRANSLATION_BUFFER_BYTES: u32 = 32 << 20;

/// Why a slice of execution ended early.
#[derive(Debug)]
enum Stop {
    Wfi,
    Fault(String),
}

/// The emulator's state that the CPU's hooks and memory callbacks see.
pub struct Board {
    /// Emulated time [cycles since power-on].
    pub now: Cycles,
    slice_end: Cycles,
    /// The peripherals.
    pub periph: Peripherals,
    /// Active interrupts, outermost first.
    pub active: Vec<u32>,
    /// Events and statistics.
    pub log: Recorder,
    stop: Option<Stop>,
    block_instructions: HashMap<(u64, u32), u32>,
    /// PC of the current peripheral access (memory-mapped callbacks see only the block's).
    access_pc: u64,
}

impl Board {
    fn fault(&mut self, line: String) {
        self.stop.get_or_insert(Stop::Fault(line));
    }
}

/// Settings of a run.
#[derive(Clone, Debug)]
pub struct Options {
    /// The bus's bit rate [bit/s].
    pub bus_bps: u32,
    /// Test hook: mask TIM2 in the NVIC from this cycle until the next reset.
    pub mask_tim2_at: Option<Cycles>,
    /// Stop after this much emulated time.
    pub stop_after: Option<Cycles>,
}

/// How a run ended.
#[derive(Debug, PartialEq, Eq)]
pub enum Outcome {
    /// Time limit reached or stop requested (a signal).
    Stopped,
    /// An access to something not modelled: the one-line report.
    Unmodelled(String),
}

/// A run that could not go on: the bus failed or Unicorn refused an operation.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The bus failed.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// The CPU emulator failed.
    #[error("cpu: {0}")]
    Cpu(String),
}

/// The board: CPU, memory and peripherals.
pub struct Machine<'a> {
    uc: Unicorn<'a, Board>,
    vectors: (u32, u32),
    options: Options,
    sleeping: bool,
    /// The `mask_tim2_at` hook has fired (once per run; the reset after it unmasks TIM2).
    tim2_hook_fired: bool,
}

#[track_caller]
fn cpu<T>(result: Result<T, unicorn_engine::uc_error>) -> Result<T, RunError> {
    let at = std::panic::Location::caller().line();
    result.map_err(|e| RunError::Cpu(format!("{e:?} (machine.rs:{at})")))
}

/// Instructions in the Thumb-2 block at `address` of `size` bytes.
fn count_instructions(uc: &Unicorn<Board>, address: u64, size: u32) -> u32 {
    let mut bytes = vec![0u8; size as usize];
    if uc.mem_read(address, &mut bytes).is_err() {
        return 1;
    }
    let (mut at, mut count) = (0usize, 0u32);
    while at + 1 < bytes.len() {
        let halfword = u16::from_le_bytes([bytes[at], bytes[at + 1]]);
        // 0b11101, 0b11110, 0b11111 in the top five bits: a 32-bit instruction.
        at += if halfword >> 11 >= 0b11101 { 4 } else { 2 };
        count += 1;
    }
    count.max(1)
}

fn access_line(pc: u64, write: bool, size: usize, address: u64) -> String {
    let kind = if write { "write" } else { "read" };
    format!("unmodelled: {kind} {size} at {address:#010x} pc {pc:#010x}")
}

fn size_mask(size: usize) -> u32 {
    if size >= 4 {
        u32::MAX
    } else {
        (1 << (8 * size)) - 1
    }
}

fn mmio_read(uc: &mut Unicorn<Board>, address: u32, size: usize) -> u64 {
    let board = uc.get_data_mut();
    let now = board.now;
    match board.periph.read(address & !3, now) {
        Ok(word) => u64::from((word >> (8 * (address & 3))) & size_mask(size)),
        Err(_) => {
            let line = access_line(uc.get_data().access_pc, false, size, u64::from(address));
            uc.get_data_mut().fault(line);
            let _ = uc.emu_stop();
            0
        }
    }
}

fn mmio_write(uc: &mut Unicorn<Board>, address: u32, size: usize, value: u64) {
    let board = uc.get_data_mut();
    let now = board.now;
    let aligned = address & !3;
    let shift = 8 * (address & 3);
    let word = if size >= 4 {
        Ok(value as u32)
    } else {
        let mask = size_mask(size) << shift;
        // A write-only register (IWDG_KR) has no old value to merge: 0.
        let old = board.periph.read(aligned, now).unwrap_or(0);
        Ok(old & !mask | ((value as u32) << shift) & mask)
    };
    let result = word.and_then(|word| board.periph.write(aligned, word, now, &mut board.log));
    // A write that makes an interrupt pending (ISPR, a flag with its enable) ends the slice
    // after this block, so that the interrupt preempts within a few instructions.
    board.periph.update_lines(now);
    if board.periph.scs.any_pending() {
        board.slice_end = board.slice_end.min(now);
    }
    if result.is_err() {
        let line = access_line(uc.get_data().access_pc, true, size, u64::from(address));
        uc.get_data_mut().fault(line);
        let _ = uc.emu_stop();
    }
}

/// The register address and bit a bit-band alias address stands for.
fn bitband_target(alias_offset: u64) -> (u32, u32) {
    let byte = PERIPH_BASE as u32 + (alias_offset / 32) as u32;
    let bit = ((alias_offset % 32) / 4) as u32 + 8 * (byte & 3);
    (byte & !3, bit)
}

impl<'a> Machine<'a> {
    /// A board with `image` in flash, after power-on, recording into `log`.
    pub fn new(image: &Image, options: Options, log: Recorder) -> Result<Self, RunError> {
        let board = Board {
            now: 0,
            slice_end: 0,
            periph: Peripherals::new(Rcc::default(), options.bus_bps),
            active: Vec::new(),
            log,
            stop: None,
            block_instructions: HashMap::new(),
            access_pc: 0,
        };
        let mut uc = cpu(Unicorn::new_with_data(
            Arch::ARM,
            Mode::THUMB | Mode::MCLASS,
            board,
        ))?;
        set_translation_buffer(&mut uc, TRANSLATION_BUFFER_BYTES)?;
        cpu(uc.ctl_set_cpu_model(unicorn_engine::ArmCpuModel::CORTEX_M4 as i32))?;
        let mut flash = vec![0xffu8; FLASH_SIZE as usize];
        for (address, bytes) in &image.segments {
            let start = u64::from(*address)
                .checked_sub(FLASH_BASE)
                .filter(|s| s + bytes.len() as u64 <= FLASH_SIZE);
            let start = start.ok_or_else(|| {
                RunError::Cpu(format!("segment at {address:#010x} is not in flash"))
            })?;
            flash[start as usize..start as usize + bytes.len()].copy_from_slice(bytes);
        }
        for base in [0, FLASH_BASE] {
            cpu(uc.mem_map(base, FLASH_SIZE, Prot::READ | Prot::EXEC))?;
            cpu(uc.mem_write(base, &flash))?;
        }
        cpu(uc.mem_map(SRAM_BASE, SRAM_SIZE, Prot::ALL))?;
        map_peripherals(&mut uc)?;
        add_hooks(&mut uc, &flash)?;
        let word = |at: usize| {
            u32::from_le_bytes([flash[at], flash[at + 1], flash[at + 2], flash[at + 3]])
        };
        let vectors = (word(0), word(4));
        let mut machine = Self {
            uc,
            vectors,
            options,
            sleeping: false,
            tim2_hook_fired: false,
        };
        machine.reset_cpu()?;
        Ok(machine)
    }

    /// The board's state.
    pub fn board(&self) -> &Board {
        self.uc.get_data()
    }

    /// The board's state, mutable (its recorder).
    pub fn board_mut(&mut self) -> &mut Board {
        self.uc.get_data_mut()
    }

    /// `len` bytes of the board's memory at `address` (None where nothing is mapped).
    pub fn memory(&self, address: u32, len: usize) -> Option<Vec<u8>> {
        self.uc.mem_read_as_vec(u64::from(address), len).ok()
    }

    fn reset_cpu(&mut self) -> Result<(), RunError> {
        let (sp, pc) = self.vectors;
        for r in 0..13 {
            cpu(self.uc.reg_write(RegisterARM::R0 as i32 + r, 0))?;
        }
        cpu(self.uc.reg_write(RegisterARM::PRIMASK, 0))?;
        cpu(self.uc.reg_write(RegisterARM::BASEPRI, 0))?;
        cpu(self.uc.reg_write(RegisterARM::CONTROL, 0))?;
        cpu(self.uc.reg_write(RegisterARM::IPSR, 0))?;
        cpu(self.uc.reg_write(RegisterARM::XPSR, 0x0100_0000))?;
        let cpsr = cpu(self.uc.reg_read(RegisterARM::CPSR))?;
        cpu(self.uc.reg_write(RegisterARM::CPSR, cpsr))?;
        cpu(self.uc.reg_write(RegisterARM::SP, u64::from(sp)))?;
        cpu(self.uc.reg_write(RegisterARM::LR, 0xffff_ffff))?;
        cpu(self.uc.reg_write(RegisterARM::PC, u64::from(pc | 1)))?;
        self.sleeping = false;
        let board = self.uc.get_data_mut();
        board.active.clear();
        let now = board.now;
        board.log.event(now, Event::Boot);
        Ok(())
    }

    fn watchdog_reset(&mut self) -> Result<(), RunError> {
        let board = self.uc.get_data_mut();
        let now = board.now;
        board.log.iwdg_resets += 1;
        board.log.event(now, Event::IwdgReset);
        board.log.reset();
        let rcc = board.periph.rcc.after_watchdog_reset();
        board.periph = Peripherals::new(rcc, self.options.bus_bps);
        self.reset_cpu()
    }

    /// The next cycle the loop must look at: a peripheral event, the hook, the time limit.
    fn next_event(&self) -> Cycles {
        let board = self.board();
        let hook = self
            .options
            .mask_tim2_at
            .filter(|&at| at > board.now && !self.tim2_hook_fired);
        let on_wire = board.periph.can.transmit_done_at();
        [
            board.periph.next_event(),
            on_wire,
            hook,
            self.options.stop_after,
        ]
        .into_iter()
        .flatten()
        .min()
        .unwrap_or(Cycles::MAX)
        .min(board.now + crate::clock::from_ms(10))
    }

    /// Runs until the time limit, `stop` is set, or an unmodelled access.
    pub fn run(&mut self, bus: &mut dyn Bus, stop: &AtomicBool) -> Result<Outcome, RunError> {
        loop {
            let now = self.board().now;
            if stop.load(Ordering::Relaxed) || self.options.stop_after.is_some_and(|end| now >= end)
            {
                return Ok(Outcome::Stopped);
            }
            if let Some(line) = self.step(bus)? {
                self.board_mut().log.unmodelled_access = Some(line.clone());
                return Ok(Outcome::Unmodelled(line));
            }
        }
    }

    /// One turn of the loop: peripherals, bus, interrupts, then sleep or a slice of execution.
    fn step(&mut self, bus: &mut dyn Bus) -> Result<Option<String>, RunError> {
        let now = self.board().now;
        let periph = &self.board().periph;
        if periph.iwdg.expiry().is_some_and(|at| now >= at) {
            self.watchdog_reset()?;
        } else if periph.scs.reset_requested {
            self.board_mut().periph = Peripherals::new(Rcc::default(), self.options.bus_bps);
            self.reset_cpu()?;
        }
        if self.options.mask_tim2_at.is_some_and(|at| now >= at) && !self.tim2_hook_fired {
            self.tim2_hook_fired = true;
            self.board_mut().periph.scs.hook_mask(TIM2_IRQ);
        }
        self.exchange_frames(bus)?;
        self.board_mut().periph.update_lines(now);
        let priority = exceptions::execution_priority(&self.uc).map_err(RunError::Cpu)?;
        if let Some(irq) = self.board().periph.scs.next_to_take(priority) {
            if self.sleeping {
                // wfi returns: the interrupt is taken with the instruction after it as return address.
                self.sleeping = false;
            }
            if let Err(line) = exceptions::enter(&mut self.uc, irq) {
                return Ok(Some(line));
            }
        }
        if self.sleeping {
            let until = self.next_event();
            let resume = bus.idle(now, until)?;
            self.board_mut().now = resume.max(now);
            return Ok(None);
        }
        let slice_end = if self.board().periph.scs.any_pending() {
            now + MASKED_SLICE
        } else {
            let arrival = bus
                .next_arrival()
                .filter(|&at| at > now)
                .unwrap_or(Cycles::MAX);
            self.next_event().min(now + MAX_SLICE).min(arrival)
        };
        self.run_slice(slice_end)
    }

    fn exchange_frames(&mut self, bus: &mut dyn Bus) -> Result<(), RunError> {
        let board = self.uc.get_data_mut();
        let now = board.now;
        let cycles_per_bit = (crate::clock::CPU_HZ / u64::from(self.options.bus_bps.max(1))).max(1);
        while let Some(frame) = board.periph.can.transmit(now, cycles_per_bit) {
            board.log.frame_sent(&frame);
            bus.send(&frame, now)?;
        }
        while let Some(frame) = bus.poll(now)? {
            let reception = board.periph.can.receive(&frame);
            board.log.frame_received(&frame, reception, now);
        }
        Ok(())
    }

    fn run_slice(&mut self, slice_end: Cycles) -> Result<Option<String>, RunError> {
        let pc = cpu(self.uc.reg_read(RegisterARM::PC))?;
        let board = self.uc.get_data_mut();
        board.slice_end = slice_end;
        board.stop = None;
        let result = self.uc.emu_start(pc | 1, 0, 0, 0);
        match self.uc.get_data_mut().stop.take() {
            Some(Stop::Fault(line)) => return Ok(Some(line)),
            Some(Stop::Wfi) => {
                let pc = cpu(self.uc.reg_read(RegisterARM::PC))?;
                let mut bytes = [0; 2];
                cpu(self.uc.mem_read(pc, &mut bytes))?;
                if u16::from_le_bytes(bytes) == WFI {
                    cpu(self.uc.reg_write(RegisterARM::PC, (pc + 2) | 1))?;
                }
                self.sleeping = true;
            }
            None => {}
        }
        match result {
            Ok(()) => Ok(None),
            Err(e) => {
                let pc = self.uc.reg_read(RegisterARM::PC).unwrap_or(0);
                Ok(Some(format!(
                    "unmodelled: cpu stopped ({e:?}) pc {pc:#010x}"
                )))
            }
        }
    }
}

/// Sets the size of Unicorn's translation buffer; only before the engine's first use.
fn set_translation_buffer(uc: &mut Unicorn<Board>, bytes: u32) -> Result<(), RunError> {
    let control = ControlType(ControlType::TCG_BUFFER_SIZE.0 | ControlType::IO_WRITE.0);
    // SAFETY: the handle is the live engine `uc` owns; UC_CTL_TCG_BUFFER_SIZE with IO_WRITE
    // takes one uint32_t argument, passed here (uc.c, uc_ctl).
    #[allow(unsafe_code)]
    let result = unsafe { unicorn_engine::uc_ctl(uc.get_handle(), control, bytes) };
    cpu(result.into())
}

fn map_peripherals(uc: &mut Unicorn<Board>) -> Result<(), RunError> {
    let periph_read = |uc: &mut Unicorn<Board>, offset: u64, size: usize| {
        mmio_read(uc, PERIPH_BASE as u32 + offset as u32, size)
    };
    let periph_write = |uc: &mut Unicorn<Board>, offset: u64, size: usize, value: u64| {
        mmio_write(uc, PERIPH_BASE as u32 + offset as u32, size, value)
    };
    cpu(uc.mmio_map(
        PERIPH_BASE,
        PERIPH_SIZE,
        Some(periph_read),
        Some(periph_write),
    ))?;
    let scs_read = |uc: &mut Unicorn<Board>, offset: u64, size: usize| {
        mmio_read(uc, SCS_BASE + offset as u32, size)
    };
    let scs_write = |uc: &mut Unicorn<Board>, offset: u64, size: usize, value: u64| {
        mmio_write(uc, SCS_BASE + offset as u32, size, value)
    };
    cpu(uc.mmio_map(u64::from(SCS_BASE), 0x1000, Some(scs_read), Some(scs_write)))?;
    let band_read = |uc: &mut Unicorn<Board>, offset: u64, _size: usize| {
        let (address, bit) = bitband_target(offset);
        (mmio_read(uc, address, 4) >> bit) & 1
    };
    let band_write = |uc: &mut Unicorn<Board>, offset: u64, _size: usize, value: u64| {
        let (address, bit) = bitband_target(offset);
        let word = mmio_read(uc, address, 4) as u32;
        let word = if value & 1 != 0 {
            word | 1 << bit
        } else {
            word & !(1 << bit)
        };
        mmio_write(uc, address, 4, u64::from(word));
    };
    cpu(uc.mmio_map(
        BITBAND_BASE,
        PERIPH_SIZE * 32,
        Some(band_read),
        Some(band_write),
    ))
}

fn add_hooks(uc: &mut Unicorn<Board>, flash: &[u8]) -> Result<(), RunError> {
    // A block that starts at or after the slice's end is not executed (Unicorn leaves the
    // block when a stop is requested in its hook) and not counted; every other block runs
    // whole. The first block of a slice always runs, so each slice makes progress.
    cpu(uc.add_block_hook(1, 0, |uc, address, size| {
        if uc.get_data().now >= uc.get_data().slice_end {
            let _ = uc.emu_stop();
            return;
        }
        let key = (address, size);
        let cached = uc.get_data().block_instructions.get(&key).copied();
        let count = cached.unwrap_or_else(|| count_instructions(uc, address, size));
        let board = uc.get_data_mut();
        board.block_instructions.insert(key, count);
        board.now += u64::from(count);
    }))?;
    // A code hook on every halfword that encodes wfi: only real instructions ever trigger it.
    for at in (0..flash.len() - 1).step_by(2) {
        if u16::from_le_bytes([flash[at], flash[at + 1]]) == WFI {
            let address = FLASH_BASE + at as u64;
            cpu(uc.add_code_hook(address, address, |uc, _, _| {
                uc.get_data_mut().stop = Some(Stop::Wfi);
                let _ = uc.emu_stop();
            }))?;
        }
    }
    cpu(uc.add_intr_hook(|uc, intno| {
        // 8: QEMU's EXCP_EXCEPTION_EXIT, a branch to EXC_RETURN in handler mode.
        let result = if intno == 8 {
            exceptions::exception_return(uc)
        } else {
            let pc = uc.reg_read(RegisterARM::PC).unwrap_or(0);
            Err(format!("unmodelled: cpu exception {intno} pc {pc:#010x}"))
        };
        if let Err(line) = result {
            uc.get_data_mut().fault(line);
        }
        let _ = uc.emu_stop();
    }))?;
    // Memory hooks see the exact PC: note it for the peripherals' unmodelled-access line.
    for (begin, end) in [
        (PERIPH_BASE, BITBAND_BASE + PERIPH_SIZE * 32 - 1),
        (u64::from(SCS_BASE), u64::from(SCS_BASE) + 0xfff),
    ] {
        cpu(uc.add_mem_hook(
            HookType::MEM_READ | HookType::MEM_WRITE,
            begin,
            end,
            |uc, _, _, _, _| {
                uc.get_data_mut().access_pc = uc.reg_read(RegisterARM::PC).unwrap_or(0);
                true
            },
        ))?;
    }
    let invalid = HookType::MEM_READ_UNMAPPED
        | HookType::MEM_WRITE_UNMAPPED
        | HookType::MEM_FETCH_UNMAPPED
        | HookType::MEM_WRITE_PROT
        | HookType::MEM_FETCH_PROT;
    cpu(
        uc.add_mem_hook(invalid, 1, 0, |uc, kind, address, size, _| {
            let write = matches!(kind, MemType::WRITE_UNMAPPED | MemType::WRITE_PROT);
            let pc = uc.reg_read(RegisterARM::PC).unwrap_or(0);
            let line = access_line(pc, write, size, address);
            uc.get_data_mut().fault(line);
            false
        }),
    )?;
    Ok(())
}
