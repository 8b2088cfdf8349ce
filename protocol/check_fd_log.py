"""python-can reads the candump log of a `damper-host run --fd` and cantools decodes every
frame in it with the one DBC protocol/damper_fd.dbc (Motion and Force, and the parameter and
heartbeat frames; the count of each message is printed); the decoded frames are reconciled
with what the run wrote independently of the log:

- every frame is an FD frame with bit-rate switching, of the length its DBC message says, and
  decodes with the DBC;
- every parameter and heartbeat frame's CRC-8 checks (AUTOSAR Profile 11, computed here);
- every Motion's and Force's CRC-16 checks, computed here with the standard library's
  `binascii.crc_hqx` (CRC-CCITT, start 0xFFFF: CRC-16/CCITT-FALSE), not with our codec;
- each node's Motions and Forces number the run's exchanges (metrics.json), their counters
  are the exchange numbers modulo 256, in order;
- the i-th Motion's RelativeVelocity is the CSV's relative velocity at step i rounded to f32,
  and the i-th Force gives the CSV's damper force at step i bit for bit, as the host applies a
  Force (docs/design.md, the sampled coupling): F + slope (dZ - dZ sent), its orifice part
  (F - gas force) clamped to the ForceCap.

Then the same check must refuse three tampered copies of the outputs: one bit of a Force's
payload flipped (its CRC), one Motion line removed (the count), one CSV force divided by 10 (the
reconciliation).

usage: python protocol/check_fd_log.py OUT_DIR   (the --out of a lockstep `run --fd` with one
       damper, its CSV holding every step)
"""

import binascii
import pathlib
import struct
import sys

import can
import cantools

# What the classic and the FD log checks share: protocol/can_log_checks.py.
from can_log_checks import NODES, crc8, decode_node, exchanges_with_rows, faults, read_frames, read_run
from tamper import flip_last_hex_digit, require_refusals


def crc16(data_id, payload):
    """The Profile 5 CRC: over the payload after the CRC's two bytes, then the Data ID."""
    return binascii.crc_hqx(payload[2:] + data_id.to_bytes(2, "little"), 0xFFFF)


def check_crc(name, ident, payload):
    """A MotionFd's or ForceFd's CRC-16 (its first two bytes, little-endian) checks."""
    crc = int.from_bytes(payload[:2], "little")
    assert crc == crc16(ident, payload), f"{name}: CRC {crc:#06x} does not check"


def decode_every_frame(dbc, frames):
    """Every frame decoded with the DBC, the CRC-8 of the classic payloads checked; the
    count of each message."""
    counts = {}
    for number, frame in enumerate(frames, 1):
        not_in_dbc = f"frame {number}: id {frame.arbitration_id:#05x} is not in the DBC"
        assert not frame.is_extended_id, not_in_dbc  # the DBC's ids are all 11-bit
        try:
            message = dbc.get_message_by_frame_id(frame.arbitration_id)
        except KeyError:
            raise AssertionError(not_in_dbc)
        payload = bytes(frame.data)
        assert len(payload) == message.length, f"frame {number}, {message.name}: {len(payload)} bytes"
        message.decode(payload, decode_choices=False)
        if frame.arbitration_id >= 0x580:  # parameter frames and heartbeats: the classic payload
            assert payload[0] == crc8(frame.arbitration_id, payload), f"frame {number}, {message.name}: CRC-8"
        counts[message.name] = counts.get(message.name, 0) + 1
    return counts


def as_f32(value):
    return struct.unpack("<f", struct.pack("<f", value))[0]


def applied_force(force, velocity, sent_velocity):
    """The force the host applies at `velocity` from a Force answering a Motion that carried
    `sent_velocity` (`StrutForce::at`, in f64 as there)."""
    delta = force["ForceSlope"] * (velocity - sent_velocity)
    cap = force["ForceCap"]
    orifice = min(max(force["DamperForce"] - force["GasForce"] + delta, -cap), cap)
    return force["GasForce"] + orifice


def check(out):
    """Checks the outputs in `out`; returns what it read, or raises AssertionError."""
    assert binascii.crc_hqx(b"123456789", 0xFFFF) == 0x29B1, "CRC-16/CCITT-FALSE check value"
    dbc = cantools.database.load_file(pathlib.Path(__file__).with_name("damper_fd.dbc"))
    frames = read_frames(out / "traffic.log")
    for number, frame in enumerate(frames, 1):
        assert frame.is_fd and frame.bitrate_switch, f"frame {number}: {frame} is not FD with BRS"
    counts = decode_every_frame(dbc, frames)
    exchanges, rows = read_run(out)
    for node in NODES:
        decoded = decode_node(dbc, frames, node, exchanges, check_crc)
        for where, motion, force, velocity, recorded in exchanges_with_rows(node, decoded, rows, 256):
            sent = motion["RelativeVelocity"]
            assert sent == as_f32(velocity), f"{where}: velocity {sent} against CSV {velocity}"
            applied = applied_force(force, velocity, sent)
            assert applied == recorded, f"{where}: force {applied} from the log against CSV {recorded}"
    per_message = ", ".join(f"{name} {n}" for name, n in counts.items())
    return (f"python-can {can.__version__} read {len(frames)} FD frames (all with bit-rate switching); "
            f"cantools {cantools.__version__} decoded every one with damper_fd.dbc ({per_message}); "
            f"the {2 * len(NODES) * exchanges} Motion and Force frames' CRCs checked, each the run's "
            f"exchange, velocity and force")


def main(out):
    print(check(out))
    heartbeat = {"a heartbeat's bit flipped": ("traffic.log", lambda l: " 701##" in l, flip_last_hex_digit)}
    require_refusals(check, out, faults(out, "traffic.log", "##", heartbeat))


if __name__ == "__main__":
    main(pathlib.Path(sys.argv[1]))
