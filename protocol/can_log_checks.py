"""What the two log checks share: protocol/check_log.py (the classic frames of a candump log)
and protocol/check_fd_log.py (the FD frames of an FD run's traffic.log). Both read a log with
python-can, decode each node's Motion and Force frames with cantools after checking their
number, lengths and CRCs, pair the i-th exchange with the i-th row of the run's CSV and must
refuse the same tampered copies of the run's outputs. Each check keeps what differs: its DBC,
its CRC, its counter period and how a frame's values give the CSV's.

Every check here fails with an AssertionError (what `tamper.require_refusals` counts as a
refusal).
"""

import csv
import json

import can

from tamper import flip_last_hex_digit

MOTION_BASE, FORCE_BASE = 0x100, 0x180
NODES = {0: "front", 1: "rear"}


def crc8(data_id, payload):
    """AUTOSAR E2E Profile 11, Data ID both: CRC-8/SAE-J1850 without final XOR, start 0."""
    crc = 0
    for byte in data_id.to_bytes(2, "little") + payload[1:]:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc


def read_frames(log):
    """Every frame of the log, as python-can reads it; there must be one at least."""
    with can.CanutilsLogReader(log) as reader:
        frames = list(reader)
    assert frames, "no frames in the log"
    return frames


def read_run(out):
    """The exchange count of the first run of `out`'s metrics.json and the rows of `out`'s one
    CSV (dicts by column name), which must hold a row per exchange."""
    run = json.loads((out / "metrics.json").read_text())["runs"][0]
    exchanges = run["bus"]["exchanges"]
    csvs = list(out.glob("*.csv"))
    assert len(csvs) == 1, f"one CSV expected in {out}, found {len(csvs)}"
    with open(csvs[0], newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == exchanges, f"{len(rows)} CSV rows for {exchanges} exchanges (a row per step expected)"
    return exchanges, rows


def decode_node(dbc, frames, node, exchanges, check_crc, scaling=True):
    """Node `node`'s Motions and Forces (11-bit ids), each as cantools decodes it with `dbc`
    (raw counts unless `scaling`; choices as numbers), by kind: {"Motion": [...], "Force":
    [...]}. First checks that there are `exchanges` of each, each of its DBC message's length
    and passing `check_crc(message_name, ident, payload)` (which asserts its CRC)."""
    decoded = {}
    for base, kind in [(MOTION_BASE, "Motion"), (FORCE_BASE, "Force")]:
        ident = base + node
        message = dbc.get_message_by_frame_id(ident)
        mine = [f for f in frames if f.arbitration_id == ident and not f.is_extended_id]
        assert len(mine) == exchanges, f"node {node}: {len(mine)} {kind} frames, {exchanges} exchanges"
        for f in mine:
            payload = bytes(f.data)
            assert len(payload) == message.length, f"{message.name}: {len(payload)} bytes"
            check_crc(message.name, ident, payload)
        decoded[kind] = [message.decode(bytes(f.data), decode_choices=False, scaling=scaling) for f in mine]
    return decoded


def exchanges_with_rows(node, decoded, rows, counter_period):
    """Node `node`'s exchanges (`decoded` as `decode_node` returns it) paired with the CSV's
    rows, after checking that the Motion's and the Force's counters are the exchange's number
    modulo `counter_period`. Yields, exchange by exchange: where (for messages), the Motion and
    the Force, and the CSV's relative velocity and damper force of the node's strut."""
    strut = NODES[node]
    for step, (motion, force) in enumerate(zip(decoded["Motion"], decoded["Force"])):
        where = f"node {node}, exchange {step}"
        assert motion["Counter"] == force["Counter"] == step % counter_period, f"{where}: counters"
        row = rows[step]
        velocity = float(row[f"{strut}_relative_velocity_m_s"])
        recorded = float(row[f"{strut}_damper_force_n"])
        yield where, motion, force, velocity, recorded


def faults(out, log, id_end, more=None):
    """The tampered copies of `out` a log check must refuse (see `tamper.require_refusals`): in
    `log`, where a frame's line has its id (hexadecimal) after a space and `id_end` after it
    (candump's `#` or, for FD frames, `##`), one bit of node 0's first Force flipped and node
    1's first Motion removed; then the faults of `more` (name: (file, pick, change)); then one
    CSV force divided by 10."""
    csv_name = next(out.glob("*.csv")).name
    return {
        "a bit of a Force payload flipped": (log, lambda l: f" 180{id_end}" in l, flip_last_hex_digit),
        "a Motion line removed": (log, lambda l: f" 101{id_end}" in l, lambda l: []),
        **(more or {}),
        "a CSV force divided by 10": (csv_name, lambda l: "e3," in l, lambda l: [l.replace("e3,", "e2,", 1)]),
    }
