"""asammdf reads the run.mf4 of a `damper-host simulate --mdf4` or `run --mdf4` and the check
holds it to what the run wrote independently of it:

- every CSV of the run is a channel group of that name whose channels are the CSV's columns
  in order, each with its unit (the unit its column name ends in, `_m_s2` m/s^2, `_m_s` m/s,
  `_rad` rad, `_m` m, `_n` N, `_s` s; the relief flags none but the texts closed/open), and
  every value is the CSV's, the same f64 (the relief flags the same 0/1);
- for a bus run, the CAN bus logging group (bus event group, CAN source) holds the frames
  python-can reads from traffic.log, in order: the same count, ids, lengths, bytes and FD and
  bit-rate-switch flags; python-can's own MF4 reader reads the same frames from run.mf4; and
  asammdf's bus-logging extraction decodes every frame with the DBC of the frame set
  (protocol/damper.dbc, or damper_fd.dbc for FD frames), the counts per message printed.

Then the same check must refuse two tampered copies: one CSV value changed, one traffic.log
line removed.

usage: python protocol/check_mdf4.py OUT_DIR...   (run directories of runs made with --mdf4)
"""

import csv
import pathlib
import sys

import asammdf
import can
import numpy as np

from tamper import require_refusals

UNITS = [("_relief_open", ""), ("_m_s2", "m/s^2"), ("_m_s", "m/s"), ("_rad", "rad"),
         ("_m", "m"), ("_n", "N"), ("_s", "s")]
HERE = pathlib.Path(__file__).parent


def expected_unit(column):
    return next(unit for suffix, unit in UNITS if column.endswith(suffix))


def group_named(mdf, name):
    found = [i for i, g in enumerate(mdf.groups) if g.channel_group.acq_name == name]
    assert len(found) == 1, f"{len(found)} channel groups named {name!r}"
    return found[0]


def check_trace(mdf, path):
    """The CSV at `path` against its channel group; the number of values compared."""
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = next(reader)
        rows = list(reader)
    index = group_named(mdf, path.stem)
    names = [c.name for c in mdf.groups[index].channels]
    assert names == header, f"{path.name}: channels {names} against columns {header}"
    for column, name in enumerate(header):
        signal = mdf.get(name, group=index, raw=True)
        assert signal.unit == expected_unit(name), f"{name}: unit {signal.unit!r}"
        recorded = np.array([float(row[column]) for row in rows])
        values = signal.timestamps if column == 0 else signal.samples.astype(np.float64)
        assert len(values) == len(recorded), f"{name}: {len(values)} values, {len(recorded)} rows"
        differ = np.flatnonzero(values != recorded)
        assert differ.size == 0, (f"{path.name} {name}: {differ.size} values differ, first at "
                                  f"row {differ[0] + 1}: {values[differ[0]]!r} against {recorded[differ[0]]!r}")
        if name.endswith("_relief_open"):
            texts = set(mdf.get(name, group=index).samples.tolist())
            assert texts <= {b"closed", b"open"}, f"{name}: texts {texts}"
    return len(rows) * len(header)


def bus_group(mdf):
    found = [i for i, g in enumerate(mdf.groups) if g.channel_group.flags & 0x2]
    assert len(found) == 1, f"{len(found)} bus event groups"
    source = mdf.groups[found[0]].channel_group.acq_source
    assert source is not None and source.bus_type == 2, "the bus group's source is not a CAN bus"
    return found[0]


def check_traffic(mdf, mf4, log):
    """The bus logging group against traffic.log; what was read and decoded."""
    with can.CanutilsLogReader(log) as reader:
        frames = list(reader)
    index = bus_group(mdf)

    def column(name):
        return mdf.get(f"CAN_DataFrame.{name}", group=index, raw=True).samples

    ids, lengths, data = column("ID"), column("DataLength"), column("DataBytes")
    edl, brs = column("EDL"), column("BRS")
    assert len(ids) == len(frames), f"{len(ids)} frames in run.mf4, {len(frames)} in traffic.log"
    for number, frame in enumerate(frames):
        got = (int(ids[number]), bytes(data[number][: lengths[number]]), bool(edl[number]), bool(brs[number]))
        want = (frame.arbitration_id, bytes(frame.data), frame.is_fd, frame.bitrate_switch)
        assert got == want, f"frame {number + 1}: {got} in run.mf4, {want} in traffic.log"
    with can.MF4Reader(mf4) as reader:
        again = [(m.arbitration_id, bytes(m.data), m.is_fd) for m in reader]
    assert again == [(f.arbitration_id, bytes(f.data), f.is_fd) for f in frames], \
        "python-can's MF4 reader reads other frames"
    dbc = HERE / ("damper_fd.dbc" if any(f.is_fd for f in frames) else "damper.dbc")
    decoded = mdf.extract_bus_logging({"CAN": [(str(dbc), 0)]})
    decoded_per_id = {}
    for group in decoded.groups:  # a multiplexed message makes more than one group
        ident = int(group.channel_group.acq_name.split("ID=")[1].split()[0], 16)
        decoded_per_id[ident] = max(decoded_per_id.get(ident, 0), group.channel_group.cycles_nr)
    logged_per_id = {}
    for frame in frames:
        logged_per_id[frame.arbitration_id] = logged_per_id.get(frame.arbitration_id, 0) + 1
    assert decoded_per_id == logged_per_id, (
        f"{dbc.name} decodes {decoded_per_id} frames per id, traffic.log has {logged_per_id}")
    counts = {f"{ident:#05x}": n for ident, n in sorted(decoded_per_id.items())}
    return (f"{len(frames)} frames equal to traffic.log's (python-can's MF4 reader agrees), all "
            f"decoded with {dbc.name} by asammdf: {counts}")


def check(out):
    """Checks run.mf4 in `out` against the run's CSVs and log; what it compared."""
    mf4 = out / "run.mf4"
    mdf = asammdf.MDF(mf4)
    assert mdf.version == "4.10", f"MDF version {mdf.version}"
    csvs = sorted(out.glob("*.csv"))
    assert csvs, f"no CSV in {out}"
    values = sum(check_trace(mdf, path) for path in csvs)
    said = f"{out.name}: {len(csvs)} time series, {values} values equal to the CSVs', units present"
    log = out / "traffic.log"
    if log.exists():
        said += "; " + check_traffic(mdf, mf4, log)
    mdf.close()
    return said


def faults(out):
    """The tampered copies the check must refuse (see `tamper.require_refusals`)."""
    csv_name = next(out.glob("*.csv")).name
    changes = {"a CSV value changed": (csv_name, lambda l: l.startswith("0.004000,"),
                                       lambda l: [l.replace(",", ",1", 1)])}
    if (out / "traffic.log").exists():
        changes["a traffic.log line removed"] = ("traffic.log", lambda l: " 181#" in l, lambda l: [])
    return changes


def main(outs):
    print(f"asammdf {asammdf.__version__}, python-can {can.__version__}")
    for out in outs:
        print(check(out))
        require_refusals(check, out, faults(out))


if __name__ == "__main__":
    main([pathlib.Path(a) for a in sys.argv[1:]])
