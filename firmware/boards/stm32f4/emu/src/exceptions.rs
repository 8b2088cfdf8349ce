//! Cortex-M4 exception entry and return for the NVIC's interrupts (ARMv7-M ARM §B1.5), which
//! Unicorn leaves to its user: the basic or, when CONTROL.FPCA is set, the FP-extended frame
//! pushed on the main stack (8-byte aligned, xPSR bit 9 recording the alignment), EXC_RETURN
//! in LR, IPSR set, tail-chaining into a pending interrupt on return, and the unstacking.
//! FP state is stacked eagerly, not lazily: the program sees the same registers either way.

use unicorn_engine::{RegisterARM, Unicorn};

use crate::machine::{Board, ENTRY_CYCLES};

const FRAME_BASIC: u32 = 8 * 4;
const FRAME_FP: u32 = 26 * 4;
const CONTROL_FPCA: u64 = 1 << 2;
const CONTROL_SPSEL: u64 = 1 << 1;
const XPSR_ALIGNED: u32 = 1 << 9;
const BASIC: [RegisterARM; 6] = [
    RegisterARM::R0,
    RegisterARM::R1,
    RegisterARM::R2,
    RegisterARM::R3,
    RegisterARM::R12,
    RegisterARM::LR,
];

/// A failure of the CPU model: a Unicorn register or memory access refused.
pub type CpuResult<T> = Result<T, String>;

fn reg(uc: &Unicorn<Board>, r: impl Into<i32>) -> CpuResult<u32> {
    uc.reg_read(r)
        .map(|v| v as u32)
        .map_err(|e| format!("register read: {e:?}"))
}

fn set(uc: &mut Unicorn<Board>, r: impl Into<i32>, value: u32) -> CpuResult<()> {
    uc.reg_write(r, u64::from(value))
        .map_err(|e| format!("register write: {e:?}"))
}

fn read_word(uc: &Unicorn<Board>, address: u32) -> CpuResult<u32> {
    let mut bytes = [0; 4];
    uc.mem_read(u64::from(address), &mut bytes)
        .map_err(|e| format!("stack read at {address:#010x}: {e:?}"))?;
    Ok(u32::from_le_bytes(bytes))
}

fn write_words(uc: &mut Unicorn<Board>, address: u32, words: &[u32]) -> CpuResult<()> {
    let bytes: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
    uc.mem_write(u64::from(address), &bytes)
        .map_err(|e| format!("stack write at {address:#010x}: {e:?}"))
}

fn s_register(n: u32) -> i32 {
    RegisterARM::S0 as i32 + n as i32
}

/// Sets IPSR and makes the translator see the new mode (Unicorn caches it in its hflags,
/// which a CPSR write rebuilds).
fn set_ipsr(uc: &mut Unicorn<Board>, exception: u32) -> CpuResult<()> {
    set(uc, RegisterARM::IPSR, exception)?;
    let cpsr = reg(uc, RegisterARM::CPSR)?;
    set(uc, RegisterARM::CPSR, cpsr)
}

/// The execution priority: the most urgent active exception's, lowered by PRIMASK (0) and
/// BASEPRI; 256 in thread mode with nothing masked.
pub fn execution_priority(uc: &Unicorn<Board>) -> CpuResult<u16> {
    if reg(uc, RegisterARM::PRIMASK)? & 1 != 0 {
        return Ok(0);
    }
    let board = uc.get_data();
    let mut priority = board
        .active
        .iter()
        .map(|&irq| u16::from(board.periph.scs.priority(irq)))
        .min()
        .unwrap_or(256);
    let basepri = reg(uc, RegisterARM::BASEPRI)? & 0xf0;
    if basepri != 0 {
        priority = priority.min(basepri as u16);
    }
    Ok(priority)
}

/// Takes interrupt `irq`: stacks the context, enters its handler.
pub fn enter(uc: &mut Unicorn<Board>, irq: u32) -> CpuResult<()> {
    let control = u64::from(reg(uc, RegisterARM::CONTROL)?);
    if control & CONTROL_SPSEL != 0 {
        return Err("unmodelled: thread mode on the process stack (CONTROL.SPSEL)".into());
    }
    let fp = control & CONTROL_FPCA != 0;
    let sp = reg(uc, RegisterARM::SP)?;
    let size = if fp { FRAME_FP } else { FRAME_BASIC };
    let frame = sp.wrapping_sub(size) & !7;
    let mut words = Vec::with_capacity(26);
    for r in BASIC {
        words.push(reg(uc, r)?);
    }
    let aligned = if sp.wrapping_sub(size) & 4 != 0 {
        XPSR_ALIGNED
    } else {
        0
    };
    words.push(reg(uc, RegisterARM::PC)?);
    words.push(reg(uc, RegisterARM::XPSR)? | aligned | 1 << 24);
    if fp {
        for n in 0..16 {
            words.push(reg(uc, s_register(n))?);
        }
        words.push(reg(uc, RegisterARM::FPSCR)?);
        words.push(0);
    }
    write_words(uc, frame, &words)?;
    let to_handler = !uc.get_data().active.is_empty();
    let exc_return = match (to_handler, fp) {
        (true, false) => 0xffff_fff1,
        (false, false) => 0xffff_fff9,
        (true, true) => 0xffff_ffe1,
        (false, true) => 0xffff_ffe9,
    };
    set(uc, RegisterARM::SP, frame)?;
    set(uc, RegisterARM::LR, exc_return)?;
    set(uc, RegisterARM::CONTROL, (control & !CONTROL_FPCA) as u32)?;
    jump_to_handler(uc, irq)
}

fn jump_to_handler(uc: &mut Unicorn<Board>, irq: u32) -> CpuResult<()> {
    let exception = 16 + irq;
    let vector = read_word(uc, uc.get_data().periph.scs.vtor() + 4 * exception)?;
    set_ipsr(uc, exception)?;
    let board = uc.get_data_mut();
    board.periph.scs.activate(irq);
    board.active.push(irq);
    if irq == crate::bxcan::irq::RX0 {
        let now = board.now;
        board.log.rx_handler_entered(now);
    }
    board.now += ENTRY_CYCLES;
    set(uc, RegisterARM::PC, vector | 1)
}

/// Returns from the active exception (the core branched to EXC_RETURN, now in PC): tail-chains
/// into a pending interrupt that may preempt the context returned to, else unstacks it.
pub fn exception_return(uc: &mut Unicorn<Board>) -> CpuResult<()> {
    let exc_return = reg(uc, RegisterARM::PC)? | 1;
    let board = uc.get_data_mut();
    let Some(irq) = board.active.pop() else {
        return Err(format!(
            "exception return {exc_return:#010x} in thread mode"
        ));
    };
    board.periph.scs.deactivate(irq);
    if irq == crate::bxcan::irq::RX0 {
        let now = board.now;
        board.log.rx_handler_returned(now);
    }
    let now = board.now;
    board.periph.update_lines(now);
    let priority = execution_priority(uc)?;
    if let Some(next) = uc.get_data().periph.scs.next_to_take(priority) {
        // Tail-chain: the frame stays; the new handler starts with FPCA clear, as on entry.
        set(uc, RegisterARM::LR, exc_return)?;
        let control = reg(uc, RegisterARM::CONTROL)?;
        set(uc, RegisterARM::CONTROL, control & !(CONTROL_FPCA as u32))?;
        return jump_to_handler(uc, next);
    }
    unstack(uc, exc_return)
}

fn unstack(uc: &mut Unicorn<Board>, exc_return: u32) -> CpuResult<()> {
    if exc_return & 0xf == 0xd {
        return Err("unmodelled: return to the process stack".into());
    }
    let fp = exc_return & 0x10 == 0;
    let frame = reg(uc, RegisterARM::SP)?;
    let size = if fp { FRAME_FP } else { FRAME_BASIC };
    let mut words = [0u32; 26];
    for (i, word) in words.iter_mut().take((size / 4) as usize).enumerate() {
        *word = read_word(uc, frame + 4 * i as u32)?;
    }
    for (r, value) in BASIC.into_iter().zip(words) {
        set(uc, r, value)?;
    }
    if fp {
        for n in 0..16 {
            set(uc, s_register(n), words[8 + n as usize])?;
        }
        set(uc, RegisterARM::FPSCR, words[24])?;
    }
    let xpsr = words[7];
    let padding = if xpsr & XPSR_ALIGNED != 0 { 4 } else { 0 };
    set(uc, RegisterARM::SP, frame + size + padding)?;
    let control = reg(uc, RegisterARM::CONTROL)?;
    let fpca = if fp { CONTROL_FPCA as u32 } else { 0 };
    set(
        uc,
        RegisterARM::CONTROL,
        control & !(CONTROL_FPCA as u32) | fpca,
    )?;
    set(uc, RegisterARM::XPSR, xpsr & !XPSR_ALIGNED)?;
    set_ipsr(uc, xpsr & 0x1ff)?;
    set(uc, RegisterARM::PC, words[6] | 1)
}
