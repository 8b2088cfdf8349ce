"""FMPy against the damper FMUs (a stage of scripts/test-all).

usage: check_fmu.py DAMPER_HOST FMU_DIR

1. fmpy.validate_fmu finds no problem in the FMI 3 and the FMI 2 FMU.
2. The dyno: FMPy drives each FMU with `damper-host dyno`'s sinusoidal motion (its default
   amplitude, frequencies, cycles and 1 ms step, the motion computed with the same f64
   operations), both dampers, tf 0.5, 1 and 2: every force equals the dyno's CSV bit for bit.
3. The quarter car: a 1-DOF system over the half-round in plain Python (its mass, spring and
   road from `damper-host params`, the relief pressure from `simulate`'s metrics.json), FMPy
   as the master stepping the FMU at the node's step as the damper, with the sampled
   coupling of docs/design.md §4 (Z and dZ out at each exchange, the force, slope, gas force
   and orifice force limit back, 10 RK4 sub-steps with the linearised, capped force law), both
   dampers: every peak and every trace value agrees with `damper-host simulate --model 1dof`
   within QUARTER_CAR_BOUND (the bound and its reason: docs/design.md §8), and the same run with
   the FMU's piston orifice area 10 % off fails that bound.
4. Two instances with different parameters at once share no state; a bad parameter is refused
   through the logger with the node's message and the instance stays usable; a step size that
   is not a whole number of node steps is refused.
Exits 1 naming the first check that failed.
"""

import csv
import json
import math
import struct
from ctypes import byref
import subprocess
import sys
import tempfile
import tomllib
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

# The quarter car: simulated time [s] (the half-round is under the wheel from 0.023 to 0.050 s),
# and the largest relative difference from `simulate --model 1dof` allowed in a peak or a trace
# value (relative to that quantity's largest magnitude in the run; docs/design.md §8).
QUARTER_CAR_DURATION_S = 2.0
QUARTER_CAR_BOUND = 1e-9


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


def f32(x):
    """x rounded to f32, as Rust's `as f32` (to nearest)."""
    return struct.unpack("f", struct.pack("f", x))[0]


class QuarterCar:
    """The 1-DOF system of docs/design.md §3.2 over the half-round (§3.4): its base is the road
    under the wheel, y(t); state x, v; the operations in host/src's order (model/one_dof.rs,
    model/road.rs, coupling/integrator.rs, coupling/mod.rs's StrutForce::at)."""

    def __init__(self, params):
        self.mass = params["one_dof"]["mass_kg"]
        self.spring = params["one_dof"]["spring_n_per_m"]
        road = params["road"]
        self.radius = road["half_round_radius_m"]
        self.speed = road["speed_m_s"]
        self.start = road["initial_distance_m"]
        numerics = params["numerics"]
        self.period = numerics["exchange_period_s"]
        self.substeps = numerics["substeps_per_exchange"]

    def road(self, t):
        """y and y' of the half-round under the wheel at t."""
        s, r = self.speed * t - self.start, self.radius
        height = math.sqrt(max(r * r - (s - r) * (s - r), 0.0)) if 0.0 <= s <= 2.0 * r else 0.0
        slope = (r - s) / height if 0.0 < s < 2.0 * r and height > 0.0 else 0.0
        return height, self.speed * slope

    def motion(self, t, x, v):
        y, dy = self.road(t)
        return x - y, v - dy

    def rate(self, t, x, v, answer, linearised_at):
        """(x', v', dZ, F_D) with the sampled force law about the exchange's answer."""
        z, dz = self.motion(t, x, v)
        delta = answer["slope"] * (dz - linearised_at)
        limit = answer["orifice_force_limit"]
        orifice = min(max(answer["force"] - answer["gas_force"] + delta, -limit), limit)
        force = answer["gas_force"] + orifice
        return v, -(self.spring * z + force) / self.mass, dz, force

    def run(self, damper, duration):
        """Runs from rest with `damper` (a started FMU instance) at the node's step: the
        trace at each exchange (time, heave, acceleration, Z, dZ, force) and the peaks."""
        steps = math.ceil(duration / self.period - 1e-9)
        h = self.period / self.substeps
        x = v = 0.0
        rows = []
        peaks = dict(heave=0.0, accel=0.0, force=0.0, velocity=0.0)
        for k in range(steps):
            t0 = k * self.period
            z, dz = self.motion(t0, x, v)
            damper.motion(z, dz)
            answer = damper.answer()
            damper.step(t0, self.period)
            at = f32(dz)
            for j in range(self.substeps):
                t = t0 + j * h
                k1x, k1v, dz1, force1 = self.rate(t, x, v, answer, at)
                if j == 0:
                    rows.append((t, x, k1v, z, dz1, force1))
                peaks["heave"] = max(peaks["heave"], abs(x))
                peaks["accel"] = max(peaks["accel"], abs(k1v))
                peaks["force"] = max(peaks["force"], abs(force1))
                peaks["velocity"] = max(peaks["velocity"], abs(dz1))
                k2x, k2v, _, _ = self.rate(t + 0.5 * h, x + k1x * (0.5 * h), v + k1v * (0.5 * h), answer, at)
                k3x, k3v, _, _ = self.rate(t + 0.5 * h, x + k2x * (0.5 * h), v + k2v * (0.5 * h), answer, at)
                k4x, k4v, _, _ = self.rate(t + h, x + k3x * h, v + k3v * h, answer, at)
                x = x + (k1x + k2x * 2.0 + k3x * 2.0 + k4x) * (h / 6.0)
                v = v + (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (h / 6.0)
        return rows, peaks


def simulate_one_dof(host, duration):
    """`damper-host simulate --model 1dof` over the half-round: per damper, its trace rows
    (time, heave, acceleration, Z, dZ, force) and peaks; and the relief pressure it used."""
    with tempfile.TemporaryDirectory() as out:
        subprocess.run(
            [host, "simulate", "--model", "1dof", "--scenario", "half-round",
             "--duration", str(duration), "--damper", "both", "--out", out],
            check=True, stdout=subprocess.DEVNULL,
        )
        metrics = json.loads((Path(out) / "metrics.json").read_text())
        runs = {}
        for run in metrics["runs"]:
            with open(Path(out) / f"half-round-{run['damper']}.csv") as f:
                rows = [tuple(float(r[c]) for c in (
                    "time_s", "heave_m", "heave_accel_m_s2", "strut_relative_displacement_m",
                    "strut_relative_velocity_m_s", "strut_damper_force_n"))
                        for r in csv.DictReader(f)]
            m, strut = run["metrics"], run["metrics"]["struts"][0]
            peaks = dict(heave=m["peak_heave_m"], accel=m["peak_heave_accel_m_s2"],
                         force=strut["peak_damper_force_n"],
                         velocity=strut["peak_relative_velocity_m_s"])
            runs[run["damper"]] = (rows, peaks)
    return runs, metrics["relief_pressure_pa"][0]


def quarter_car_difference(expected, got):
    """The largest relative difference of a peak, or of a trace column against its largest
    magnitude, and what it is."""
    (rows_e, peaks_e), (rows_g, peaks_g) = expected, got
    if len(rows_e) != len(rows_g):
        return math.inf, f"{len(rows_g)} exchanges, simulate's CSV {len(rows_e)}"
    worst, what = 0.0, "every peak and trace value equal"
    for name in peaks_e:
        d = abs(peaks_g[name] - peaks_e[name]) / abs(peaks_e[name])
        if d > worst:
            worst, what = d, f"peak {name}: FMU {peaks_g[name]!r}, simulate {peaks_e[name]!r}"
    columns = ["time", "heave", "acceleration", "Z", "dZ", "force"]
    for c, name in enumerate(columns):
        scale = max(abs(r[c]) for r in rows_e) or 1.0
        for re, rg in zip(rows_e, rows_g):
            # The CSV writes time with 6 decimals.
            got_value = round(rg[c], 6) if c == 0 else rg[c]
            d = abs(got_value - re[c]) / scale
            if d > worst:
                worst, what = d, f"{name} at t {re[0]}: FMU {got_value!r}, simulate {re[c]!r}"
    return worst, what


def check_quarter_car(host, paths):
    params = tomllib.loads(subprocess.run([host, "params"], check=True, capture_output=True,
                                          text=True).stdout)
    car = QuarterCar(params)
    expected, relief_pressure = simulate_one_dof(host, QUARTER_CAR_DURATION_S)

    def drive(path, damper_name, wrong_orifice=False):
        damper = Damper(path, f"quarter-car-{damper_name}")
        damper.set("mode", {"constant": 0, "sequential": 1}[damper_name])
        damper.set("relief_pressure", relief_pressure)
        if wrong_orifice:
            damper.set("piston_orifice_area_m2", 1.1 * damper.get("piston_orifice_area_m2"))
        damper.start()
        result = car.run(damper, QUARTER_CAR_DURATION_S)
        damper.close()
        return result

    for path in paths:
        for damper_name in ["constant", "sequential"]:
            worst, what = quarter_car_difference(expected[damper_name], drive(path, damper_name))
            if worst > QUARTER_CAR_BOUND:
                fail(f"quarter car {path.name} {damper_name}: {worst:.3g} > {QUARTER_CAR_BOUND:g} ({what})")
            peaks = expected[damper_name][1]
            print(f"quarter car {path.name} {damper_name}: peaks heave {peaks['heave']:.6g} m, "
                  f"force {peaks['force']:.6g} N; worst relative difference from simulate "
                  f"--model 1dof {worst:.3g} (bound {QUARTER_CAR_BOUND:g}; {what})")
    for damper_name in ["constant", "sequential"]:
        worst, what = quarter_car_difference(expected[damper_name],
                                             drive(paths[0], damper_name, wrong_orifice=True))
        if worst <= QUARTER_CAR_BOUND:
            fail(f"quarter car: a 10 % larger piston orifice passed the bound ({worst:.3g})")
        print(f"quarter car {damper_name}, piston orifice area 10 % larger: {worst:.3g} "
              f"(fails the bound, as it must; {what})")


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
    check_quarter_car(host, paths)
    for path in paths:
        check_instances_and_errors(path)
    print("check_fmu: all checks passed")


if __name__ == "__main__":
    main()
