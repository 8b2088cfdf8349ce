//! Reads the node's measured cost of one exchange from `firmware/exchange-cost.json` (the one
//! checked-in source of that figure, written by `firmware/qemu/run --record`) and makes it
//! constants of the crate (`coupling::bus::node_cost`). A malformed file fails the build,
//! naming the file and the key, so the binary never carries a figure it could not read.

use std::path::Path;

const FILE: &str = "../firmware/exchange-cost.json";

/// One measured figure: its count and how it was measured.
struct Measurement {
    count: u32,
    how: String,
    commit: String,
    date: String,
}

fn measurement(value: &serde_json::Value, key: &str) -> Result<Option<Measurement>, String> {
    let figure = &value[key];
    if figure.is_null() {
        return Ok(None);
    }
    let text = |field: &str| {
        figure[field]
            .as_str()
            .map(str::to_owned)
            .ok_or(format!("{FILE}: {key}.{field} must be a string"))
    };
    let count = figure["count"]
        .as_u64()
        .and_then(|c| u32::try_from(c).ok())
        .filter(|c| *c > 0)
        .ok_or(format!(
            "{FILE}: {key}.count must be a whole number in 1..2^32"
        ))?;
    Ok(Some(Measurement {
        count,
        how: text("how")?,
        commit: text("commit")?,
        date: text("date")?,
    }))
}

/// `m` as a `Measured` literal.
fn literal(m: &Measurement) -> String {
    format!(
        "Measured {{ count: {}, how: {:?}, commit: {:?}, date: {:?} }}",
        m.count, m.how, m.commit, m.date
    )
}

fn main() -> Result<(), String> {
    println!("cargo::rerun-if-changed={FILE}");
    let text = std::fs::read_to_string(FILE).map_err(|e| format!("{FILE}: {e}"))?;
    let value: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| format!("{FILE}: {e}"))?;
    let qemu = measurement(&value, "qemu_instructions")?
        .ok_or(format!("{FILE}: qemu_instructions is required"))?;
    let board = measurement(&value, "board_cycles")?;
    let board = match board {
        Some(m) => format!("Some({})", literal(&m)),
        None => "None".into(),
    };
    let code = format!(
        "/// From `{FILE}`.\npub const QEMU_INSTRUCTIONS: Measured = {};\n\
         /// From `{FILE}` (`None`: not measured yet).\npub const BOARD_CYCLES: Option<Measured> = {board};\n",
        literal(&qemu)
    );
    let out = std::env::var("OUT_DIR").map_err(|e| format!("OUT_DIR: {e}"))?;
    std::fs::write(Path::new(&out).join("exchange_cost.rs"), code)
        .map_err(|e| format!("{out}/exchange_cost.rs: {e}"))
}
