//! The node's cost of one exchange (decode Motion, E2E check, integrate, force and slope,
//! encode Force), as measured: one checked-in file, `firmware/exchange-cost.json`, written by
//! `firmware/qemu/run --record` and read into this crate at build time (`host/build.rs`). The
//! emulated board's measured clock cycles, once the file holds them, are preferred to the
//! QEMU instruction count (one instruction taken as one cycle).

/// One measured figure of the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Measured {
    /// The count (instructions or cycles per exchange).
    pub count: u32,
    /// How it was measured.
    pub how: &'static str,
    /// The commit it was measured on.
    pub commit: &'static str,
    /// The day it was measured on (UTC).
    pub date: &'static str,
}

mod file {
    use super::Measured;
    include!(concat!(env!("OUT_DIR"), "/exchange_cost.rs"));
}

/// The QEMU measurement of `firmware/qemu/run`: instructions per exchange.
pub const QEMU_INSTRUCTIONS: Measured = file::QEMU_INSTRUCTIONS;

/// The emulated board's measured clock cycles per exchange, once measured.
pub const BOARD_CYCLES: Option<Measured> = file::BOARD_CYCLES;

/// Where a node cost comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CostSource {
    /// The emulated board's measured cycles.
    BoardCycles,
    /// The QEMU instruction count, one instruction a cycle.
    QemuInstructions,
    /// Given on the command line.
    Given,
}

/// The node's clock cycles per exchange and where the figure comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NodeCost {
    /// Clock cycles of one exchange.
    pub cycles_per_exchange: u32,
    /// Where the figure comes from.
    pub source: CostSource,
}

impl NodeCost {
    /// The measured figure: the board's cycles if measured, else the QEMU instruction count.
    pub const MEASURED: NodeCost = match BOARD_CYCLES {
        Some(board) => NodeCost {
            cycles_per_exchange: board.count,
            source: CostSource::BoardCycles,
        },
        None => NodeCost {
            cycles_per_exchange: QEMU_INSTRUCTIONS.count,
            source: CostSource::QemuInstructions,
        },
    };

    /// A figure given on the command line.
    pub fn given(cycles_per_exchange: u32) -> Self {
        Self {
            cycles_per_exchange,
            source: CostSource::Given,
        }
    }

    /// The figure and its source in a few words, for a report.
    pub fn describe(&self) -> String {
        let n = self.cycles_per_exchange;
        match self.source {
            CostSource::BoardCycles => {
                format!("{n} cycles per exchange, measured on the emulated board")
            }
            CostSource::QemuInstructions => format!(
                "{n} instructions per exchange, measured under QEMU by firmware/qemu/run on {}",
                QEMU_INSTRUCTIONS.commit
            ),
            CostSource::Given => format!("{n} cycles per exchange, as given"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_constants_are_the_files_figures_and_the_board_figure_wins_once_measured() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../firmware/exchange-cost.json"
        );
        let text = std::fs::read_to_string(path).expect("the file");
        let file: serde_json::Value = serde_json::from_str(&text).expect("JSON");
        let qemu = &file["qemu_instructions"];
        assert_eq!(qemu["count"], QEMU_INSTRUCTIONS.count);
        assert_eq!(qemu["commit"], QEMU_INSTRUCTIONS.commit);
        assert_eq!(
            file["board_cycles"]["count"].as_u64(),
            BOARD_CYCLES.map(|b| u64::from(b.count))
        );
        let expected = BOARD_CYCLES.map_or(QEMU_INSTRUCTIONS.count, |board| board.count);
        assert_eq!(NodeCost::MEASURED.cycles_per_exchange, expected);
    }
}
