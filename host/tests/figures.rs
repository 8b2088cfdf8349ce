//! One source for each measured figure: the node's instructions per exchange is the one
//! `firmware/exchange-cost.json` records (`firmware/qemu/run --record`), and every page that
//! quotes it quotes that figure.

use std::path::{Path, PathBuf};

use damper_host::coupling::bus::node_cost::{NodeCost, QEMU_INSTRUCTIONS};

/// The pages that quote the node's instructions per exchange.
const QUOTING_PAGES: [&str; 6] = [
    "README.md",
    "docs/performance.md",
    "docs/testing.md",
    "docs/protocol.md",
    "docs/design.md",
    "firmware/boards/stm32f4/README.md",
];

/// Every page checked for a stale figure.
const ALL_PAGES: [&str; 10] = [
    "README.md",
    "docs/performance.md",
    "docs/testing.md",
    "docs/protocol.md",
    "docs/design.md",
    "docs/cli.md",
    "docs/campaigns.md",
    "docs/physics-and-results.md",
    "firmware/boards/stm32f4/README.md",
    "firmware/qemu/run",
];

fn repository() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The counts written as "N instructions per exchange" in `text` (N may hold commas).
fn quoted_counts(text: &str) -> Vec<u32> {
    let joined = text.split_whitespace().collect::<Vec<_>>().join(" ");
    let phrase = " instructions per exchange";
    let mut counts = Vec::new();
    let mut rest = joined.as_str();
    while let Some(at) = rest.find(phrase) {
        let number: String = rest[..at]
            .chars()
            .rev()
            .take_while(|c| c.is_ascii_digit() || *c == ',')
            .collect::<Vec<_>>()
            .into_iter()
            .rev()
            .filter(char::is_ascii_digit)
            .collect();
        if let Ok(count) = number.parse() {
            counts.push(count);
        }
        rest = &rest[at + phrase.len()..];
    }
    counts
}

#[test]
fn every_page_quotes_the_recorded_instructions_per_exchange() {
    let recorded = QEMU_INSTRUCTIONS.count;
    for page in ALL_PAGES {
        let text = std::fs::read_to_string(repository().join(page)).expect(page);
        let counts = quoted_counts(&text);
        assert!(
            counts.iter().all(|&c| c == recorded),
            "{page} quotes {counts:?} instructions per exchange; firmware/exchange-cost.json \
             records {recorded}"
        );
        if QUOTING_PAGES.contains(&page) {
            assert!(!counts.is_empty(), "{page} does not quote the figure");
        }
    }
}

#[test]
fn timing_uses_the_recorded_figure() {
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_damper-host"))
        .arg("timing")
        .output()
        .expect("damper-host runs");
    let text = String::from_utf8_lossy(&output.stdout);
    assert!(
        text.contains(&format!("node {}", NodeCost::MEASURED.describe())),
        "{text}"
    );
}

#[test]
fn the_phrase_is_found_across_lines_and_with_commas() {
    assert_eq!(
        quoted_counts("takes 1,234\ninstructions per exchange, and 7 instructions per exchange"),
        [1234, 7]
    );
}
