"""pyxcp as the XCP master of a running damper node, with nothing but the node's A2L file.

Run by tests/tests/vcan/xcp.rs inside the test VM (the host's Python and .venv, shared with
virtio-9p). Every address, id, event channel and data type comes from the A2L as pya2l reads
it. Prints one JSON object a line on stdout, in phases:

1. connect, GET_ID, upload every CHARACTERISTIC:  {"phase": "uploaded", ...}
   then waits for a line on stdin (the test starts the closed loop meanwhile);
2. DOWNLOAD the new value of --set NAME=VALUE:     {"phase": "downloaded", ...}
3. one DAQ list of the MEASUREMENTs --daq NAME,NAME on the event --event for --daq-seconds,
   one ODT per packet as the slave's MAX_DTO allows; every DAQ packet pyxcp received is
   counted by ODT:                                   {"phase": "measured", ...}
4. once stdin ends (the test's loop has ended), DISCONNECT.

usage: xcp_master.py A2L CHANNEL [--fd] --set relief_pressure=3e5 --daq force,valve_opening
       --event exchange --daq-seconds 2
"""

import argparse
import json
import os
import struct
import sys
import time

# The records go to the standard output as it was; everything else written there (pyxcp logs
# through rich to the standard output) goes to the standard error instead.
RECORDS = os.fdopen(os.dup(1), "w")
os.dup2(2, 1)
sys.stdout = sys.stderr

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "..", "bench"))

from check_a2l import flat_elements, generic_blocks  # noqa: E402
from google.protobuf.json_format import MessageToDict  # noqa: E402
from pya2l.parser import A2lParser  # noqa: E402
from pyxcp.config import create_application_from_config  # noqa: E402
from pyxcp.master import Master  # noqa: E402

FORMATS = {"FLOAT32_IEEE": "<f", "ULONG": "<I"}


def say(**record):
    print(json.dumps(record), file=RECORDS, flush=True)


class A2l:
    """What the master needs from the A2L: characteristics, measurements, events, CAN ids."""

    def __init__(self, path):
        text = open(path, encoding="ascii").read()
        with A2lParser() as parser:
            tree = parser.tree_from_a2l(text.encode("ascii"))
        (module,) = tree.PROJECT.MODULE
        self.name = tree.PROJECT.Name.Value
        layouts = {r.Name.Value: r.FNC_VALUES.DataType.Value for r in module.RECORD_LAYOUT}
        self.characteristics = [
            {
                "name": c.Name.Value,
                "long": c.LongIdentifier.Value,
                "address": c.Address.Value,
                "type": layouts[c.Deposit.Value],
            }
            for c in module.CHARACTERISTIC
        ]
        self.measurements = {
            m.Name.Value: {"address": m.ECU_ADDRESS.Address.Value, "type": m.DataType.Value}
            for m in module.MEASUREMENT
        }
        if_data = MessageToDict(module).get("IF_DATA", [])
        (on_can,) = generic_blocks(if_data, "XCP_ON_CAN", [])
        tokens = flat_elements(on_can)
        self.can_id_master = int(tokens[tokens.index("CAN_ID_MASTER") + 1])
        self.can_id_slave = int(tokens[tokens.index("CAN_ID_SLAVE") + 1])
        self.events = {}
        for event in generic_blocks(if_data, "EVENT", []):
            name, _short, channel = flat_elements(event)[:3]
            self.events[name] = int(channel)

    def characteristic(self, name):
        (found,) = [c for c in self.characteristics if c["name"] == name]
        return found


class DaqCollector:
    """A pyxcp frame policy that keeps every DAQ packet (the first byte is the ODT number)."""

    def __init__(self):
        self.packets = []
        self.filter_out = None

    def feed(self, category, counter, timestamp, payload):
        if getattr(category, "name", str(category)).endswith("DAQ"):
            self.packets.append(bytes(payload))

    def finalize(self, *args):
        pass


def master_for(a2l, channel, fd, policy):
    app = create_application_from_config(
        {
            "Transport": {
                "CAN": {
                    "interface": "socketcan",
                    "channel": channel,
                    "can_id_master": a2l.can_id_master,
                    "can_id_slave": a2l.can_id_slave,
                    "fd": fd,
                    "max_dlc_required": False,
                }
            }
        }
    )
    app.transport.layer = "CAN"
    app.transport.timeout = 2.0
    return Master("CAN", config=app, policy=policy)


def upload(master, address, datatype):
    raw = master.shortUpload(4, address)
    return struct.unpack(FORMATS[datatype], bytes(raw))[0]


def setup_daq(master, a2l, names, event, max_dto):
    """One DAQ list, as many ODTs as the packets need (whole 4-byte words, after the ODT
    number), on `event`. Returns the ODTs' measurement names."""
    words_per_odt = (max_dto - 1) // 4
    odts = [names[i : i + words_per_odt] for i in range(0, len(names), words_per_odt)]
    master.freeDaq()
    master.allocDaq(1)
    master.allocOdt(0, len(odts))
    for number, odt in enumerate(odts):
        master.allocOdtEntry(0, number, len(odt))
    for number, odt in enumerate(odts):
        master.setDaqPtr(0, number, 0)
        for name in odt:
            master.writeDaq(0xFF, 4, 0, a2l.measurements[name]["address"])
    master.setDaqListMode(0, 0, a2l.events[event], 1, 0)
    first_pid = master.startStopDaqList(2, 0)
    return odts, first_pid.firstPid


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("a2l")
    ap.add_argument("channel")
    ap.add_argument("--fd", action="store_true")
    ap.add_argument("--set", required=True, help="NAME=VALUE: the characteristic to download")
    ap.add_argument("--daq", required=True, help="measurements of the DAQ list, comma-separated")
    ap.add_argument("--event", default="exchange")
    ap.add_argument("--daq-seconds", type=float, default=2.0)
    args = ap.parse_args()
    started = time.monotonic()
    a2l = A2l(args.a2l)
    collector = DaqCollector()
    with master_for(a2l, args.channel, args.fd, collector) as master:
        connect = master.connect()
        max_cto, max_dto = master.slaveProperties.maxCto, master.slaveProperties.maxDto
        identifier = master.identifier(0x01)
        values = {c["name"]: upload(master, c["address"], c["type"]) for c in a2l.characteristics}
        say(
            phase="uploaded",
            a2l_name=a2l.name,
            identifier=identifier,
            max_cto=max_cto,
            max_dto=max_dto,
            seconds_since_start=time.monotonic() - started,
            characteristics=[dict(c, value=values[c["name"]]) for c in a2l.characteristics],
        )
        sys.stdin.readline()

        name, value = args.set.split("=")
        target = a2l.characteristic(name)
        master.setMta(target["address"])
        master.download(struct.pack(FORMATS[target["type"]], float(value)))
        read_back = upload(master, target["address"], target["type"])
        say(phase="downloaded", name=name, value=float(value), read_back=read_back)

        names = args.daq.split(",")
        odts, first_pid = setup_daq(master, a2l, names, args.event, max_dto)
        master.startStopSynch(1)
        time.sleep(args.daq_seconds)
        master.startStopSynch(0)
        time.sleep(0.1)
        by_odt = {}
        for packet in collector.packets:
            by_odt[packet[0]] = by_odt.get(packet[0], 0) + 1
        say(
            phase="measured",
            odts=odts,
            first_pid=first_pid,
            event_channel=a2l.events[args.event],
            packets_by_odt={str(k): v for k, v in sorted(by_odt.items())},
            packets=[p.hex() for p in collector.packets],
        )
        # Connected until the test says the loop has ended (the end of stdin): a process's
        # exit frees its memory in the kernel, which on the VM's one vCPU (a kernel that
        # preempts only voluntarily) held the loop's SCHED_FIFO thread 3.4 ms.
        sys.stdin.read()
        master.disconnect()


if __name__ == "__main__":
    main()
