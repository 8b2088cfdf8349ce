"""Reads a node's A2L with an independent parser (pya2l) and checks it against the firmware's
memory map (the JSON of `cargo run -p damper-firmware --example xcp_map`, on stdin): every
characteristic's address, data type, limits (as f32, exactly) and unit, every measurement's
address, data type and unit, nothing extra, the DAQ events and the XCP-on-CAN block.

usage: cargo run -q -p damper-firmware --example xcp_map | python bench/check_a2l.py FILE.a2l
"""

import json
import re
import struct
import sys

from google.protobuf.json_format import MessageToDict
from pya2l.parser import A2lParser


def as_f32(value):
    return struct.unpack("<f", struct.pack("<f", value))[0]


def fail(message):
    print(f"check_a2l: {message}", file=sys.stderr)
    sys.exit(1)


def if_data_lines(text):
    """The line numbers (1-based) inside IF_DATA blocks."""
    lines, inside = set(), False
    for number, line in enumerate(text.splitlines(), start=1):
        if "/begin IF_DATA" in line:
            inside = True
        if inside:
            lines.add(number)
        if "/end IF_DATA" in line:
            inside = False
    return lines


def generic_blocks(node, name, found):
    """Every IF_DATA generic block called `name`, depth first."""
    if isinstance(node, dict):
        if node.get("Name", {}).get("Value") == name and "Element" in node:
            found.append(node["Element"])
        for value in node.values():
            generic_blocks(value, name, found)
    elif isinstance(node, list):
        for value in node:
            generic_blocks(value, name, found)
    return found


def flat_elements(elements):
    """The tokens of a generic block: identifiers, strings and numbers."""
    tokens = []
    for element in elements:
        for kind in ("Identifier", "String", "Long", "Int", "Float"):
            if kind in element:
                default = "" if kind in ("Identifier", "String") else 0
                tokens.append(element[kind].get("Value", default))
    return tokens


def check_xcp(module_dict, expected_events):
    on_can = generic_blocks(module_dict.get("IF_DATA", []), "XCP_ON_CAN", [])
    if len(on_can) != 1:
        fail(f"expected one XCP_ON_CAN block, found {len(on_can)}")
    tokens = flat_elements(on_can[0])
    ids = {}
    for key in ("CAN_ID_MASTER", "CAN_ID_SLAVE", "BAUDRATE"):
        if key not in tokens:
            fail(f"XCP_ON_CAN has no {key}")
        ids[key] = int(tokens[tokens.index(key) + 1])
    if ids["CAN_ID_MASTER"] == ids["CAN_ID_SLAVE"] or not all(0 < i < 0x800 for i in (ids["CAN_ID_MASTER"], ids["CAN_ID_SLAVE"])):
        fail(f"XCP CAN ids are not two distinct standard ids: {ids}")
    events = [flat_elements(e)[0] for e in generic_blocks(module_dict.get("IF_DATA", []), "EVENT", [])]
    if events != expected_events:
        fail(f"DAQ events {events}, expected {expected_events}")
    return ids


def main():
    path = sys.argv[1]
    expected = json.load(sys.stdin)
    text = open(path, encoding="ascii").read()
    with A2lParser() as parser:
        tree = parser.tree_from_a2l(text.encode("ascii"))
        warnings = list(parser.warnings)
    # Without the XCP A2ML, pya2l reads IF_DATA generically and warns about its nesting;
    # anywhere else a warning is a fault.
    inside = if_data_lines(text)
    for warning in warnings:
        line = int(re.match(r"(\d+):", warning).group(1)) if re.match(r"(\d+):", warning) else 0
        if line not in inside:
            fail(f"parser warning outside IF_DATA: {warning}")
    (module,) = tree.PROJECT.MODULE
    units = {c.Name.Value: c.Unit.Value for c in module.COMPU_METHOD}
    layouts = {r.Name.Value: r.FNC_VALUES.DataType.Value for r in module.RECORD_LAYOUT}

    characteristics = {c.Name.Value: c for c in module.CHARACTERISTIC}
    if sorted(characteristics) != sorted(e["name"] for e in expected["characteristics"]):
        fail(f"characteristics {sorted(characteristics)} differ from the map")
    for e in expected["characteristics"]:
        c = characteristics[e["name"]]
        datatype = "ULONG" if e["count"] else "FLOAT32_IEEE"
        got = {
            "address": c.Address.Value,
            "datatype": layouts.get(c.Deposit.Value),
            "unit": units.get(c.Conversion.Value),
            "limits": [as_f32(float(c.LowerLimit.Source)), as_f32(float(c.UpperLimit.Source))],
        }
        want = {
            "address": e["address"],
            "datatype": datatype,
            "unit": e["unit"],
            "limits": [as_f32(x) for x in e["limits"]],
        }
        if got != want:
            fail(f"characteristic {e['name']}: {got}, expected {want}")

    measurements = {m.Name.Value: m for m in module.MEASUREMENT}
    if sorted(measurements) != sorted(e["name"] for e in expected["measurements"]):
        fail(f"measurements {sorted(measurements)} differ from the map")
    for e in expected["measurements"]:
        m = measurements[e["name"]]
        got = (m.ECU_ADDRESS.Address.Value, m.DataType.Value, units.get(m.Conversion.Value))
        want = (e["address"], "ULONG" if e["count"] else "FLOAT32_IEEE", e["unit"])
        if got != want:
            fail(f"measurement {e['name']}: {got}, expected {want}")

    ids = check_xcp(MessageToDict(module), expected["events"])
    print(
        f"check_a2l: {path}: {len(characteristics)} characteristics and {len(measurements)} "
        f"measurements agree with the memory map; XCP on CAN {ids['CAN_ID_MASTER']:#x}/"
        f"{ids['CAN_ID_SLAVE']:#x} at {ids['BAUDRATE']} bit/s"
    )


if __name__ == "__main__":
    main()
