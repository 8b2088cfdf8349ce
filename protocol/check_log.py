"""python-can reads a candump log of a classic-frame `damper-host run` (can-utils' `candump -L`
on the bus, e.g. the emulated board's closed loop in the VM, tests/tests/vcan/board.rs) and
cantools decodes every Motion and Force frame in it with protocol/damper.dbc; the decoded
frames are reconciled with what the run wrote independently of the log:

- every frame is a classic frame; Motions and Forces are 8 bytes, as their DBC messages say;
- every Motion's and Force's E2E CRC-8 checks, computed here bit by bit (SAE J1850
  polynomial 0x1D, start 0, over the Data ID's low and high byte and payload bytes 1..7), not
  with our codec;
- each node's Motions and Forces number the run's exchanges (metrics.json), their alive
  counters are the exchange numbers modulo 15, in order, each Force echoing its Motion's;
- the i-th Motion's RelativeVelocity counts are the CSV's relative velocity at step i encoded
  as the DBC's scaling says (f32, 1e-5 m/s, rounded), and the CSV's damper force at step i
  is, bit for bit, the i-th Force applied as the host applies it (docs/design.md, the sampled
  coupling): F + slope (dZ - dZ sent) from the signals as f32, or, where the host capped the
  orifice part at the strut's relief limit (the classic Force carries no cap), that part at
  one cap per node and relief state.

Then the same check must refuse three tampered copies of the outputs: one bit of a Force's
payload flipped (its CRC), one Motion line removed (the count), one CSV force divided by 10
(the reconciliation).

usage: python protocol/check_log.py DIR...   (each DIR: candump.log, metrics.json and the CSV
       of a lockstep run with one damper, every step in it)
"""

import csv
import json
import math
import pathlib
import sys

import can
import cantools
import numpy

from tamper import flip_last_hex_digit, require_refusals

MOTION_BASE, FORCE_BASE = 0x100, 0x180
NODES = {0: "front", 1: "rear"}
VELOCITY_SCALE = 1e-5
FORCE_SCALES = {"DamperForce": 0.01, "ForceSlope": 2.0, "GasForce": 1.0}


def crc8(data_id, payload):
    """AUTOSAR E2E Profile 11, Data ID both: CRC-8/SAE-J1850 without final XOR, start 0."""
    crc = 0
    for byte in data_id.to_bytes(2, "little") + payload[1:]:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc


def read_frames(log):
    with can.CanutilsLogReader(log) as reader:
        return list(reader)


def f32(value):
    """`value` rounded to f32, as a Python float (exact)."""
    return float(numpy.float32(value))


def f32_product(raw, scale):
    """`raw as f32 * scale` in f32, as the codec decodes a signal (`Scaling::decode`)."""
    return float(numpy.float32(raw) * numpy.float32(scale))


def encoded_counts(value, scale):
    """The raw counts the codec sends for `value`: `round(value as f32 / scale)` in f32, half
    away from zero (`Scaling::encode`, unsaturated)."""
    quotient = float(numpy.float32(value) / numpy.float32(scale))
    return int(math.copysign(math.floor(abs(quotient) + 0.5), quotient))


def as_received(force):
    """A Force's signals as the host decodes them: f32 from the raw counts."""
    return {name: f32_product(force[name], scale) for name, scale in FORCE_SCALES.items()}


def decode_node(dbc, frames, node, exchanges):
    """Node `node`'s Motions and Forces, decoded, after their CRC and counter checks."""
    decoded = {}
    for base, kind in [(MOTION_BASE, "Motion"), (FORCE_BASE, "Force")]:
        ident = base + node
        message = dbc.get_message_by_frame_id(ident)
        mine = [f for f in frames if f.arbitration_id == ident and not f.is_extended_id]
        assert len(mine) == exchanges, f"node {node}: {len(mine)} {kind} frames, {exchanges} exchanges"
        for f in mine:
            payload = bytes(f.data)
            assert len(payload) == message.length, f"{message.name}: {len(payload)} bytes"
            assert payload[0] == crc8(ident, payload), f"{message.name}: CRC {payload[0]:#04x} does not check"
        decoded[kind] = [message.decode(bytes(f.data), decode_choices=False, scaling=False) for f in mine]
    return decoded


def check_forces(node, decoded, rows):
    """Reconciles node `node`'s decoded exchanges (raw counts) with the CSV rows; returns the
    relief caps seen (one per relief state)."""
    strut = NODES[node]
    caps = {}
    for step, (motion, force) in enumerate(zip(decoded["Motion"], decoded["Force"])):
        where = f"node {node}, exchange {step}"
        assert motion["Counter"] == force["Counter"] == step % 15, f"{where}: counters"
        row = rows[step]
        velocity = float(row[f"{strut}_relative_velocity_m_s"])
        sent = motion["RelativeVelocity"]
        assert sent == encoded_counts(velocity, VELOCITY_SCALE), \
            f"{where}: velocity {sent} counts against CSV {velocity}"
        # The host's force at the CSV's velocity (StrutForce::at, in f64 from the f32s).
        got = as_received(force)
        delta = got["ForceSlope"] * (velocity - f32_product(sent, VELOCITY_SCALE))
        orifice = got["DamperForce"] - got["GasForce"] + delta
        recorded = float(row[f"{strut}_damper_force_n"])
        if got["GasForce"] + orifice == recorded:
            continue
        # Capped at the strut's relief limit: the same sign, smaller, one cap per state.
        capped = recorded - got["GasForce"]
        state = bool(force["ReliefOpen"] or force["Failsafe"])
        assert capped * orifice > 0 and abs(capped) < abs(orifice), \
            f"{where}: force {recorded} from the CSV against {got['GasForce'] + orifice} from the log"
        cap = caps.setdefault(state, abs(capped))
        assert abs(capped) == cap, f"{where}: cap {abs(capped)} against {cap}"
    return caps


def check(out):
    """Checks the outputs in `out`; returns what it read, or raises AssertionError."""
    assert crc8(0x123, bytes(8)) == 0xCC, "the profile's published example (Data ID 0x123, zeros)"
    dbc = cantools.database.load_file(pathlib.Path(__file__).with_name("damper.dbc"))
    frames = read_frames(out / "candump.log")
    assert frames, "no frames in the log"
    for number, frame in enumerate(frames, 1):
        assert not frame.is_fd, f"frame {number}: {frame} is an FD frame"
    run = json.loads((out / "metrics.json").read_text())["runs"][0]
    exchanges = run["bus"]["exchanges"]
    csvs = list(out.glob("*.csv"))
    assert len(csvs) == 1, f"one CSV expected in {out}, found {len(csvs)}"
    with open(csvs[0], newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == exchanges, f"{len(rows)} CSV rows for {exchanges} exchanges (a row per step expected)"
    capped = 0
    for node in NODES:
        capped += len(check_forces(node, decode_node(dbc, frames, node, exchanges), rows))
    return (f"python-can {can.__version__} read {len(frames)} classic frames; cantools "
            f"{cantools.__version__} decoded {2 * len(NODES) * exchanges} Motion and Force frames, "
            f"their CRC-8s checked, each the run's exchange, velocity and force "
            f"({capped} relief caps seen)")


def faults(out):
    """The tampered copies the check must refuse (see `tamper.require_refusals`)."""
    csv_name = next(out.glob("*.csv")).name
    return {
        "a bit of a Force payload flipped": ("candump.log", lambda l: " 180#" in l, flip_last_hex_digit),
        "a Motion line removed": ("candump.log", lambda l: " 101#" in l, lambda l: []),
        "a CSV force divided by 10": (csv_name, lambda l: "e3," in l, lambda l: [l.replace("e3,", "e2,", 1)]),
    }


def main(outs):
    for out in outs:
        print(f"{out}: {check(out)}")
        require_refusals(check, out, faults(out))


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    main([pathlib.Path(arg) for arg in sys.argv[1:]])
