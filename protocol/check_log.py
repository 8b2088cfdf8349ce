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

import math
import pathlib
import sys

import can
import cantools
import numpy

# What the classic and the FD log checks share: protocol/can_log_checks.py.
from can_log_checks import NODES, crc8, decode_node, exchanges_with_rows, faults, read_frames, read_run
from tamper import require_refusals

VELOCITY_SCALE = 1e-5
FORCE_SCALES = {"DamperForce": 0.01, "ForceSlope": 2.0, "GasForce": 1.0}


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


def check_crc(name, ident, payload):
    """A Motion's or Force's CRC-8 (its first byte) checks."""
    assert payload[0] == crc8(ident, payload), f"{name}: CRC {payload[0]:#04x} does not check"


def check_forces(node, decoded, rows):
    """Reconciles node `node`'s decoded exchanges (raw counts) with the CSV rows; returns the
    relief caps seen (one per relief state)."""
    caps = {}
    for where, motion, force, velocity, recorded in exchanges_with_rows(node, decoded, rows, 15):
        sent = motion["RelativeVelocity"]
        assert sent == encoded_counts(velocity, VELOCITY_SCALE), \
            f"{where}: velocity {sent} counts against CSV {velocity}"
        # The host's force at the CSV's velocity (StrutForce::at, in f64 from the f32s).
        got = as_received(force)
        delta = got["ForceSlope"] * (velocity - f32_product(sent, VELOCITY_SCALE))
        orifice = got["DamperForce"] - got["GasForce"] + delta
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
    for number, frame in enumerate(frames, 1):
        assert not frame.is_fd, f"frame {number}: {frame} is an FD frame"
    exchanges, rows = read_run(out)
    capped = 0
    for node in NODES:
        decoded = decode_node(dbc, frames, node, exchanges, check_crc, scaling=False)
        capped += len(check_forces(node, decoded, rows))
    return (f"python-can {can.__version__} read {len(frames)} classic frames; cantools "
            f"{cantools.__version__} decoded {2 * len(NODES) * exchanges} Motion and Force frames, "
            f"their CRC-8s checked, each the run's exchange, velocity and force "
            f"({capped} relief caps seen)")


def main(outs):
    for out in outs:
        print(f"{out}: {check(out)}")
        require_refusals(check, out, faults(out, "candump.log", "#"))


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    main([pathlib.Path(arg) for arg in sys.argv[1:]])
