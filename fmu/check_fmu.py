"""FMPy against the damper FMUs (a stage of scripts/test-all).

usage: check_fmu.py DAMPER_HOST FMU_DIR

1. fmpy.validate_fmu finds no problem in the FMI 3 and the FMI 2 FMU.
2. The dyno: FMPy drives each FMU with `damper-host dyno`'s sinusoidal motion (its default
   amplitude, frequencies, cycles and 1 ms step, the motion computed with the same f64
   operations), both dampers, tf 0.5, 1 and 2: every force equals the dyno's CSV bit for bit.
3. Two instances with different parameters at once share no state; a bad parameter is refused
   through the logger with the node's message and the instance stays usable; a step size that
   is not a whole number of node steps is refused.
Exits 1 naming the first check that failed.
"""

import csv
import math
from ctypes import byref
import subprocess
import sys
import tempfile
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.fmi3 import FMU3Slave
from fmpy.logging import addLoggerProxy
from fmpy.validation import validate_fmu

# damper-host dyno's defaults (host/src/cli/dyno.rs) and the exchange period.
AMPLITUDE_M = 0.025
FREQUENCIES_HZ = [0.5, 1.0, 2.0, 4.0, 8.0]
CYCLES = 2
PERIOD_S = 0.001
TUNING_FACTORS = [0.5, 1.0, 2.0]


def fail(message):
    print(f"check_fmu: FAILED: {message}")
    sys.exit(1)


# FMPy's proxy that formats FMI 2's variadic log messages keeps one logger for the process:
# one callback for every FMI 2 instance, each message filed under its instance's name.
FMI2_LOGS = {}


def _fmi2_log(_env, name, status, _category, message):
    FMI2_LOGS.setdefault(name.decode(), []).append((status, message.decode()))


FMI2_CALLBACKS = fmi2CallbackFunctions()
FMI2_CALLBACKS.logger = fmi2CallbackLoggerTYPE(_fmi2_log)
addLoggerProxy(byref(FMI2_CALLBACKS))


class Damper:
    """One FMU instance through FMPy, FMI 2 or 3, with its log kept."""

    def __init__(self, path, name):
        self.md = read_model_description(path)
        self.version = self.md.fmiVersion
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.log = []
        unzipped = extract(path)
        common = dict(
            guid=self.md.guid,
            unzipDirectory=unzipped,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        if self.version == "3.0":
            self.fmu = FMU3Slave(**common)

            def log(_env, status, _category, message):
                self.log.append((status, message.decode()))

            self.fmu.instantiate(logMessage=log)
        else:
            self.fmu = FMU2Slave(**common)
            FMI2_LOGS[name] = self.log
            self.fmu.instantiate(callbacks=FMI2_CALLBACKS)
            self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.kind = {v.name: v.type for v in self.md.modelVariables}

    def set(self, name, value):
        vr = [self.vr[name]]
        kind = self.kind[name]
        if self.version == "3.0":
            {"Float64": self.fmu.setFloat64, "Int32": self.fmu.setInt32,
             "UInt32": self.fmu.setUInt32}[kind](vr, [value])
        else:
            {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger}[kind](vr, [value])

    def get(self, name):
        vr = [self.vr[name]]
        kind = self.kind[name]
        if self.version == "3.0":
            getter = {"Float64": self.fmu.getFloat64, "Int32": self.fmu.getInt32,
                      "UInt32": self.fmu.getUInt32, "Boolean": self.fmu.getBoolean}[kind]
        else:
            getter = {"Real": self.fmu.getReal, "Integer": self.fmu.getInteger,
                      "Boolean": self.fmu.getBoolean}[kind]
        return getter(vr)[0]

    def start(self):
        self.fmu.exitInitializationMode()

    def motion(self, z, dz):
        vrs = [self.vr["Z"], self.vr["dZ"]]
        if self.version == "3.0":
            self.fmu.setFloat64(vrs, [z, dz])
        else:
            self.fmu.setReal(vrs, [z, dz])

    def answer(self):
        names = ["force", "slope", "gas_force", "orifice_force_limit"]
        vrs = [self.vr[n] for n in names]
        get = self.fmu.getFloat64 if self.version == "3.0" else self.fmu.getReal
        return dict(zip(names, get(vrs)))

    def step(self, t, h):
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def check_validation(paths):
    for path in paths:
        problems = validate_fmu(str(path))
        if problems:
            fail(f"validate_fmu({path.name}): {problems}")
        print(f"validate_fmu({path.name}): no problems")


def rust_round(x):
    """f64::round: half away from zero."""
    return math.floor(x + 0.5) if x >= 0 else -math.floor(-x + 0.5)


def dyno_drive(damper, mode, tf):
    """host/src/studies/dyno: drive(), every frequency in turn on one instance."""
    damper.set("mode", mode)
    damper.set("tuning_factor", tf)
    damper.start()
    rows = []
    for f in FREQUENCIES_HZ:
        w = 2.0 * math.pi * f
        per_cycle = max(rust_round(1.0 / (f * PERIOD_S)), 4)
        for k in range(per_cycle * (CYCLES + 1)):
            t = k * PERIOD_S
            z = AMPLITUDE_M * math.sin(w * t)
            dz = AMPLITUDE_M * w * math.cos(w * t)
            damper.motion(z, dz)
            force = damper.answer()["force"]
            damper.step(t, PERIOD_S)
            if k >= per_cycle:
                rows.append((f, z, dz, force))
    return rows


def check_dyno(host, paths):
    worst = 0.0
    count = 0
    for tf in TUNING_FACTORS:
        with tempfile.TemporaryDirectory() as out:
            subprocess.run(
                [host, "dyno", "--tf", str(tf), "--damper", "both", "--out", out],
                check=True, stdout=subprocess.DEVNULL,
            )
            with open(Path(out) / "dyno.csv") as f:
                table = list(csv.DictReader(f))
        for path in paths:
            for damper_name, mode in [("constant", 0), ("sequential", 1)]:
                expected = [r for r in table if r["damper"] == damper_name]
                damper = Damper(path, f"dyno-{damper_name}")
                rows = dyno_drive(damper, mode, tf)
                damper.close()
                if len(rows) != len(expected):
                    fail(f"dyno {path.name} {damper_name} tf {tf}: {len(rows)} samples, CSV {len(expected)}")
                for (f, z, dz, force), r in zip(rows, expected):
                    if (float(r["relative_displacement_m"]), float(r["relative_velocity_m_s"])) != (z, dz):
                        fail(f"dyno {path.name}: the motion at {f} Hz differs from the CSV's")
                    diff = abs(force - float(r["force_n"]))
                    worst = max(worst, diff)
                    if force != float(r["force_n"]):
                        fail(f"dyno {path.name} {damper_name} tf {tf} at {f} Hz t {r['time_s']}: FMU {force!r}, CSV {r['force_n']}")
                count += len(rows)
    print(f"dyno: {count} forces from both FMUs (2 dampers x 3 tf x 5 frequencies) equal the dyno's CSV bit for bit; worst difference {worst} N")


def check_instances_and_errors(path):
    a = Damper(path, "a")
    b = Damper(path, "b")
    solo = Damper(path, "solo")
    a.set("tuning_factor", 0.5)
    solo.set("tuning_factor", 0.5)
    b.set("tuning_factor", 2.0)
    b.set("valve_time_constant", 0.005)
    for d in (a, b, solo):
        d.start()
    differ = False
    for k in range(2000):
        t = k * PERIOD_S
        z, dz = 0.02 * math.sin(6.0 * t), 0.12 * math.cos(6.0 * t) + 0.8 * math.sin(40.0 * t)
        for d in (a, b, solo):
            d.motion(z, dz)
        fa, fb, fs = a.answer(), b.answer(), solo.answer()
        if fa != fs:
            fail(f"{path.name}: instance a differs from the same instance alone at step {k}: another instance's state leaked")
        differ |= fa["force"] != fb["force"]
        if k == 1000:
            # A bad value: refused with the node's message, nothing changes, still usable.
            before = len(a.log)
            try:
                a.set("tuning_factor", -1.0)
                fail(f"{path.name}: tuning_factor = -1 was accepted")
            except Exception:
                pass
            messages = [m for _, m in a.log[before:]]
            if not any("the node refused tuning_factor = -1e0: value out of range" in m for m in messages):
                fail(f"{path.name}: the refusal was not logged with the node's message: {messages}")
            if a.get("tuning_factor") != 0.5:
                fail(f"{path.name}: the refused tuning factor changed the one in force")
            try:
                a.step(t, 0.0005)
                fail(f"{path.name}: a half-period step was accepted")
            except Exception:
                pass
            if not any("not a whole number" in m for _, m in a.log):
                fail(f"{path.name}: the refused step size was not logged: {a.log}")
        for d in (a, b, solo):
            d.step(t, PERIOD_S)
    if not differ:
        fail(f"{path.name}: instances with different parameters gave the same forces")
    print(f"{path.name}: two instances (tf 0.5 and tf 2 with a 5 ms valve) share no state; "
          f"refused: {a.log[0][1]!r}")
    for d in (a, b, solo):
        d.close()


def main():
    host, fmu_dir = sys.argv[1], Path(sys.argv[2])
    paths = [fmu_dir / "SequentialDamper-fmi3.fmu", fmu_dir / "SequentialDamper-fmi2.fmu"]
    check_validation(paths)
    check_dyno(host, paths)
    for path in paths:
        check_instances_and_errors(path)
    print("check_fmu: all checks passed")


if __name__ == "__main__":
    main()
