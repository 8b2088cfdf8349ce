//! One FMU instance: one strut, its settings, the damper core it steps, and the FMI state
//! machine, without any C: the FFI layers (`ffi::fmi2`, `ffi::fmi3`) only translate.
//!
//! Timing: the outputs are the core's answer to the inputs in force (direct feedthrough), the
//! Force a node sends for the Motion it received: reading them steps a copy of the core with
//! the inputs, and `do_step` commits that step. A communication step of n node steps (n a
//! whole number, at most [`MAX_STEPS_PER_CALL`]) takes n core steps, the first with the
//! inputs and the rest with dZ held and Z extrapolated by the core's trapezoid rule (as a
//! node does for a lost sample); any other step size is refused and nothing changes.

use damper_firmware::node::NodeConfig;
use damper_firmware::{
    DamperCore, DamperGeometry, MotionSample, ReliefTuning, StrutOutput, ValveDynamics,
};
use damper_protocol::frame::param::{ParamId, ParamValue};
use damper_protocol::NodeId;

use crate::gate::{Gate, Refusal};
use crate::variables::{
    Causality, Input, Kind, Output, Quantity, ValueReference, Variability, DESIGN, GEOMETRY,
};

/// Most node steps one communication step may take (100 s at 1 kHz, a few milliseconds of
/// work): a longer one is refused rather than hanging the master.
pub const MAX_STEPS_PER_CALL: f64 = 100_000.0;

/// A value of a variable.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    /// Float64 (FMI 2 Real).
    Float64(f64),
    /// Int32 (FMI 2 Integer).
    Int32(i32),
    /// UInt32 (FMI 2 Integer).
    UInt32(u32),
    /// Boolean.
    Boolean(bool),
}

/// Where an instance is in the FMI state machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Instantiated (or reset): parameters may be set.
    Instantiated,
    /// In initialisation mode.
    Initialization,
    /// Stepping (FMI 2 "step complete", FMI 3 "step mode").
    Stepping,
    /// Terminated: values may be read, nothing else until reset.
    Terminated,
}

/// How the relief setting was last given: the project's rule, setting one clears the other.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Relief {
    /// A tuning factor: the node turns it into a pressure with the spring, design point and
    /// geometry in force, again whenever one of them changes.
    TuningFactor(f32),
    /// A pressure, held as given [Pa].
    PressurePa(f32),
}

/// What the master has set, validated: everything the node's configuration is built from.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Settings {
    geometry: DamperGeometry,
    design: ReliefTuning,
    exchange_period_us: u32,
    mode_code: i32,
    relief: Relief,
    valve: ValveDynamics,
    spring_stiffness_n_per_m: f32,
}

impl Settings {
    /// The node's power-up configuration (the front strut of the paper at tf = 1).
    fn paper() -> Self {
        let node = NodeConfig::paper(NodeId::FRONT);
        Self {
            geometry: node.strut.geometry,
            design: node.tuning,
            exchange_period_us: node.exchange_period_us,
            mode_code: i32::from(node.strut.mode.code()),
            relief: Relief::TuningFactor(1.0),
            valve: node.strut.valve,
            spring_stiffness_n_per_m: node.spring_stiffness_n_per_m,
        }
    }

    /// The node's configuration from these settings, every tunable value through its gate.
    fn apply(&self) -> Result<Applied, Refusal> {
        let paper = NodeConfig::paper(NodeId::FRONT);
        let config = NodeConfig {
            exchange_period_us: self.exchange_period_us,
            strut: damper_firmware::StrutConfig {
                geometry: self.geometry,
                // Built as a constant orifice (no pressure needed), then set through the gate.
                mode: damper_firmware::DamperMode::ConstantOrifice,
                relief_pressure_pa: f32::MAX,
                valve: ValveDynamics::IDEAL,
            },
            spring_stiffness_n_per_m: self.spring_stiffness_n_per_m,
            tuning: self.design,
            ..paper
        };
        let mut gate = Gate::new(config)?;
        // The mode first, so that a sequential strut's pressure is checked when it is set.
        gate.set(ParamId::Mode, ParamValue::Float(self.mode_code as f32))?;
        gate.set(
            ParamId::SpringStiffnessNPerM,
            ParamValue::Float(self.spring_stiffness_n_per_m),
        )?;
        gate.set(
            ParamId::ValveTimeConstantS,
            ParamValue::Float(self.valve.time_constant_s),
        )?;
        gate.set(
            ParamId::ValveReseatRatio,
            ParamValue::Float(self.valve.reseat_ratio),
        )?;
        match self.relief {
            Relief::TuningFactor(tf) => gate.set(ParamId::TuningFactor, ParamValue::Float(tf))?,
            Relief::PressurePa(p) => gate.set(ParamId::ReliefPressurePa, ParamValue::Float(p))?,
        };
        Ok(Applied {
            node: *gate.config(),
            tuning_factor: gate.get(ParamId::TuningFactor)?.as_f32(),
            force_cap_n: gate.get(ParamId::ForceCapN)?.as_f32(),
        })
    }
}

/// The node's configuration in force and what it reads back.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Applied {
    node: NodeConfig,
    tuning_factor: f32,
    force_cap_n: f32,
}

/// Why a call was refused. Nothing changed.
#[derive(Debug, Clone, PartialEq)]
pub enum FmuError {
    /// No variable has this value reference.
    UnknownReference(ValueReference),
    /// The variable has another type than the call's.
    WrongType {
        /// The variable.
        name: &'static str,
        /// Its type.
        kind: Kind,
    },
    /// The variable cannot be set (an output or computed value).
    NotSettable(&'static str),
    /// A fixed parameter after initialisation.
    Fixed(&'static str),
    /// The node (or its configuration) refused the value.
    Refused(Refusal),
    /// A value outside the variable's limits that the node has no gate for.
    OutOfRange {
        /// The variable.
        name: &'static str,
        /// The value given.
        value: f64,
    },
    /// The call is not allowed in the instance's phase.
    Phase {
        /// The call.
        call: &'static str,
        /// The phase.
        phase: Phase,
    },
    /// The call's arrays are not as long as its value references.
    ValueCount,
    /// A required pointer argument is null.
    NullArgument,
    /// The call is not supported by this FMU.
    Unsupported(&'static str),
    /// A communication step that is not a whole number of node steps.
    StepSize {
        /// The step asked for [s].
        step_s: f64,
        /// The node's step [s].
        node_step_s: f64,
    },
}

impl core::fmt::Display for FmuError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::UnknownReference(vr) => write!(f, "no variable has value reference {vr}"),
            Self::WrongType { name, kind } => write!(f, "{name} is a {kind:?} variable"),
            Self::NotSettable(name) => write!(f, "{name} cannot be set (it is computed)"),
            Self::Fixed(name) => write!(
                f,
                "{name} is a fixed parameter: set it before the end of initialisation"
            ),
            Self::Refused(refusal) => write!(f, "{refusal}; the previous value stays in force"),
            Self::OutOfRange { name, value } => write!(
                f,
                "{name} = {value:e} refused: it must be finite and > 0 as an f32; the previous value stays in force"
            ),
            Self::ValueCount => f.write_str("the number of values is not the number of value references"),
            Self::NullArgument => f.write_str("a required pointer argument is null"),
            Self::Unsupported(what) => write!(f, "not supported by this FMU: {what}"),
            Self::Phase { call, phase } => write!(f, "{call} is not allowed in phase {phase:?}"),
            Self::StepSize {
                step_s,
                node_step_s,
            } => write!(
                f,
                "doStep: the communication step {step_s:e} s is not a whole number (1 to {MAX_STEPS_PER_CALL}) of the node's steps of {node_step_s:e} s; nothing was stepped"
            ),
        }
    }
}

impl From<Refusal> for FmuError {
    fn from(refusal: Refusal) -> Self {
        Self::Refused(refusal)
    }
}

/// One strut as an FMU instance.
#[derive(Debug, Clone, PartialEq)]
pub struct Instance {
    phase: Phase,
    settings: Settings,
    applied: Applied,
    core: DamperCore,
    displacement_m: f64,
    velocity_m_s: f64,
    time_s: f64,
}

impl Instance {
    /// An instance in its start values (the node's power-up configuration, at rest).
    pub fn new() -> Result<Self, FmuError> {
        let settings = Settings::paper();
        let applied = settings.apply()?;
        let core = DamperCore::new(&applied.node.strut, applied.node.step_s())
            .map_err(|e| FmuError::Refused(Refusal::Config(e)))?;
        Ok(Self {
            phase: Phase::Instantiated,
            settings,
            applied,
            core,
            displacement_m: 0.0,
            velocity_m_s: 0.0,
            time_s: 0.0,
        })
    }

    /// The phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The node's step [s]: the communication step (the exact period; the core steps with
    /// its nearest f32).
    pub fn node_step_s(&self) -> f64 {
        f64::from(self.applied.node.exchange_period_us) / 1e6
    }

    /// Enters initialisation mode at `start_time_s`.
    pub fn enter_initialization(&mut self, start_time_s: f64) -> Result<(), FmuError> {
        self.expect(Phase::Instantiated, "enterInitializationMode")?;
        self.phase = Phase::Initialization;
        self.time_s = start_time_s;
        Ok(())
    }

    /// Leaves initialisation mode: stepping may begin.
    pub fn exit_initialization(&mut self) -> Result<(), FmuError> {
        self.expect(Phase::Initialization, "exitInitializationMode")?;
        self.phase = Phase::Stepping;
        Ok(())
    }

    /// Terminates.
    pub fn terminate(&mut self) -> Result<(), FmuError> {
        match self.phase {
            Phase::Initialization | Phase::Stepping => {
                self.phase = Phase::Terminated;
                Ok(())
            }
            phase => Err(FmuError::Phase {
                call: "terminate",
                phase,
            }),
        }
    }

    /// Back to the start values, instantiated.
    pub fn reset(&mut self) -> Result<(), FmuError> {
        *self = Self::new()?;
        Ok(())
    }

    fn expect(&self, phase: Phase, call: &'static str) -> Result<(), FmuError> {
        if self.phase == phase {
            Ok(())
        } else {
            Err(FmuError::Phase {
                call,
                phase: self.phase,
            })
        }
    }

    fn sample(&self) -> MotionSample {
        MotionSample {
            relative_velocity_m_s: self.velocity_m_s as f32,
            relative_displacement_m: Some(self.displacement_m as f32),
        }
    }

    /// The core's answer to the inputs in force and the valve's opening after it, without
    /// committing the step.
    fn answer(&self) -> (StrutOutput, f32) {
        let mut trial = self.core;
        let (output, _) = trial.step(Some(self.sample()));
        (output, trial.valve().opening())
    }

    /// Advances one communication step of `step_s` seconds from `time_s`.
    pub fn do_step(&mut self, time_s: f64, step_s: f64) -> Result<(), FmuError> {
        self.expect(Phase::Stepping, "doStep")?;
        let node_step_s = self.node_step_s();
        let steps = (step_s / node_step_s).round();
        let whole = (step_s - steps * node_step_s).abs() <= 1e-9 * step_s.abs();
        if !(whole && (1.0..=MAX_STEPS_PER_CALL).contains(&steps)) {
            return Err(FmuError::StepSize {
                step_s,
                node_step_s,
            });
        }
        self.core.step(Some(self.sample()));
        let held = MotionSample {
            relative_displacement_m: None,
            ..self.sample()
        };
        for _ in 1..(steps as u32) {
            self.core.step(Some(held));
        }
        self.time_s = time_s + step_s;
        Ok(())
    }

    /// The value of variable `vr`.
    pub fn get(&self, vr: ValueReference) -> Result<Value, FmuError> {
        let quantity = Quantity::of(vr).ok_or(FmuError::UnknownReference(vr))?;
        let f = |v: f32| Value::Float64(f64::from(v));
        Ok(match quantity {
            Quantity::Time => Value::Float64(self.time_s),
            Quantity::Input(Input::Displacement) => Value::Float64(self.displacement_m),
            Quantity::Input(Input::Velocity) => Value::Float64(self.velocity_m_s),
            Quantity::Output(output) => output_value(&self.answer(), output),
            Quantity::Node(param) => self.node_value(param),
            Quantity::Geometry(i) => f(GEOMETRY
                .get(i)
                .map_or(0.0, |g| (g.get)(&self.settings.geometry))),
            Quantity::Design(i) => f(DESIGN
                .get(i)
                .map_or(0.0, |d| (d.get)(&self.settings.design))),
        })
    }

    fn node_value(&self, param: ParamId) -> Value {
        let strut = &self.applied.node.strut;
        let f = |v: f32| Value::Float64(f64::from(v));
        match param {
            ParamId::Mode => Value::Int32(i32::from(strut.mode.code())),
            ParamId::ReliefPressurePa => f(strut.relief_pressure_pa),
            ParamId::TuningFactor => f(self.applied.tuning_factor),
            ParamId::ValveTimeConstantS => f(strut.valve.time_constant_s),
            ParamId::ValveReseatRatio => f(strut.valve.reseat_ratio),
            ParamId::SpringStiffnessNPerM => f(self.applied.node.spring_stiffness_n_per_m),
            ParamId::ForceCapN => f(self.applied.force_cap_n),
            ParamId::StepCount => Value::UInt32(self.core.steps()),
            ParamId::ExchangePeriodUs => Value::UInt32(self.applied.node.exchange_period_us),
            ParamId::WatchdogPeriods | ParamId::Resync => Value::UInt32(0),
        }
    }

    /// Sets variable `vr` to `value`; on refusal nothing changes.
    pub fn set(&mut self, vr: ValueReference, value: Value) -> Result<(), FmuError> {
        let variable = Quantity::of(vr)
            .ok_or(FmuError::UnknownReference(vr))?
            .variable();
        if self.phase == Phase::Terminated {
            return Err(FmuError::Phase {
                call: "set",
                phase: self.phase,
            });
        }
        match variable.causality {
            Causality::Input | Causality::Parameter => {}
            Causality::Independent
            | Causality::Output
            | Causality::CalculatedParameter
            | Causality::Local => return Err(FmuError::NotSettable(variable.name)),
        }
        if variable.variability == Variability::Fixed && self.phase == Phase::Stepping {
            return Err(FmuError::Fixed(variable.name));
        }
        let wrong_type = FmuError::WrongType {
            name: variable.name,
            kind: variable.kind,
        };
        match (variable.quantity, value) {
            (Quantity::Input(Input::Displacement), Value::Float64(v)) => self.displacement_m = v,
            (Quantity::Input(Input::Velocity), Value::Float64(v)) => self.velocity_m_s = v,
            (quantity, value) => {
                let mut settings = self.settings;
                settings
                    .update(quantity, value, variable.name)
                    .map_err(|e| match e {
                        UpdateError::WrongType => wrong_type,
                        UpdateError::Other(e) => e,
                    })?;
                self.configure(settings)?;
            }
        }
        Ok(())
    }

    /// Puts `settings` in force if the node takes them; the core keeps its motion and valve.
    fn configure(&mut self, settings: Settings) -> Result<(), FmuError> {
        let applied = settings.apply()?;
        let step_changed = applied.node.exchange_period_us != self.applied.node.exchange_period_us;
        if step_changed {
            // Only before stepping (the period is fixed): a core at rest with the new step.
            self.core = DamperCore::new(&applied.node.strut, applied.node.step_s())
                .map_err(|e| FmuError::Refused(Refusal::Config(e)))?;
        } else {
            self.core
                .reconfigure(&applied.node.strut)
                .map_err(|e| FmuError::Refused(Refusal::Config(e)))?;
        }
        self.settings = settings;
        self.applied = applied;
        Ok(())
    }
}

enum UpdateError {
    WrongType,
    Other(FmuError),
}

impl Settings {
    /// These settings with `quantity` set to `value` (not yet validated by the node).
    fn update(
        &mut self,
        quantity: Quantity,
        value: Value,
        name: &'static str,
    ) -> Result<(), UpdateError> {
        let float = |value: Value| match value {
            Value::Float64(v) => Ok(v as f32),
            _ => Err(UpdateError::WrongType),
        };
        let positive = |value: Value| {
            let v = float(value)?;
            if v.is_finite() && v > 0.0 {
                Ok(v)
            } else {
                Err(UpdateError::Other(FmuError::OutOfRange {
                    name,
                    value: match value {
                        Value::Float64(v) => v,
                        _ => f64::NAN,
                    },
                }))
            }
        };
        match quantity {
            Quantity::Node(ParamId::Mode) => match value {
                Value::Int32(code) => self.mode_code = code,
                _ => return Err(UpdateError::WrongType),
            },
            Quantity::Node(ParamId::ReliefPressurePa) => {
                self.relief = Relief::PressurePa(float(value)?)
            }
            Quantity::Node(ParamId::TuningFactor) => {
                self.relief = Relief::TuningFactor(float(value)?)
            }
            Quantity::Node(ParamId::ValveTimeConstantS) => {
                self.valve.time_constant_s = float(value)?
            }
            Quantity::Node(ParamId::ValveReseatRatio) => self.valve.reseat_ratio = float(value)?,
            Quantity::Node(ParamId::SpringStiffnessNPerM) => {
                self.spring_stiffness_n_per_m = float(value)?
            }
            Quantity::Node(ParamId::ExchangePeriodUs) => match value {
                Value::UInt32(us) => self.exchange_period_us = us,
                _ => return Err(UpdateError::WrongType),
            },
            // The node checks the geometry when it is built from it.
            Quantity::Geometry(i) => {
                let v = float(value)?;
                if let Some(field) = GEOMETRY.get(i) {
                    (field.set)(&mut self.geometry, v);
                }
            }
            Quantity::Design(i) => {
                let v = positive(value)?;
                if let Some(field) = DESIGN.get(i) {
                    (field.set)(&mut self.design, v);
                }
            }
            Quantity::Node(_) | Quantity::Time | Quantity::Input(_) | Quantity::Output(_) => {
                return Err(UpdateError::Other(FmuError::NotSettable(name)))
            }
        }
        Ok(())
    }
}

fn output_value((answer, valve_opening): &(StrutOutput, f32), output: Output) -> Value {
    let f = |v: f32| Value::Float64(f64::from(v));
    match output {
        Output::Force => f(answer.force_n),
        Output::Slope => f(answer.slope_n_s_per_m),
        Output::GasForce => f(answer.gas_force_n),
        Output::ValveOpening => f(*valve_opening),
        Output::ForceLimit => f(answer.orifice_force_limit_n.min(f32::MAX)),
        Output::ReliefOpen => Value::Boolean(answer.status.relief_open),
        Output::BottomedOut => Value::Boolean(answer.status.bottomed_out),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::variables::GEOMETRY;

    fn vr(q: Quantity) -> ValueReference {
        q.value_reference()
    }

    fn stepping() -> Instance {
        let mut i = Instance::new().unwrap();
        i.enter_initialization(0.0).unwrap();
        i.exit_initialization().unwrap();
        i
    }

    #[test]
    fn a_zero_area_is_refused_with_the_firmwares_message_and_changes_nothing() {
        let mut i = Instance::new().unwrap();
        let before = i.clone();
        let rod = GEOMETRY
            .iter()
            .position(|g| g.name == "rod_area_m2")
            .unwrap();
        let err = i
            .set(vr(Quantity::Geometry(rod)), Value::Float64(0.0))
            .unwrap_err();
        assert!(
            err.to_string()
                .contains("damper geometry: rod_area_m2 must be finite and > 0"),
            "{err}"
        );
        assert_eq!(i, before);
    }

    #[test]
    fn the_exchange_period_is_fixed_once_stepping() {
        let mut i = stepping();
        let period = vr(Quantity::Node(ParamId::ExchangePeriodUs));
        assert_eq!(
            i.set(period, Value::UInt32(500)),
            Err(FmuError::Fixed("exchange_period"))
        );
    }

    #[test]
    fn a_step_of_three_periods_takes_three_core_steps_and_half_a_period_none() {
        let mut i = stepping();
        i.set(vr(Quantity::Input(Input::Velocity)), Value::Float64(0.1))
            .unwrap();
        i.do_step(0.0, 0.003).unwrap();
        let steps = vr(Quantity::Node(ParamId::StepCount));
        assert_eq!(i.get(steps), Ok(Value::UInt32(3)));
        // Z extrapolated from the held dZ by the trapezoid rule over the two later steps.
        assert!((i.core.relative_displacement_m() - 0.0002).abs() < 1e-9);
        assert!(matches!(
            i.do_step(0.003, 0.0005),
            Err(FmuError::StepSize { .. })
        ));
        assert_eq!(i.get(steps), Ok(Value::UInt32(3)));
    }

    #[test]
    fn a_tuning_factor_follows_a_later_spring_and_a_pressure_does_not() {
        let mut i = Instance::new().unwrap();
        let spring = vr(Quantity::Node(ParamId::SpringStiffnessNPerM));
        let pressure = vr(Quantity::Node(ParamId::ReliefPressurePa));
        let at_front = i.get(pressure).unwrap();
        i.set(spring, Value::Float64(4000.0)).unwrap();
        let Value::Float64(one_dof) = i.get(pressure).unwrap() else {
            unreachable!()
        };
        let expected = ReliefTuning::PAPER.relief_pressure_pa(1.0, 4000.0, &DamperGeometry::PAPER);
        assert_eq!(one_dof, f64::from(expected));
        i.set(pressure, at_front).unwrap();
        i.set(spring, Value::Float64(19960.0)).unwrap();
        assert_eq!(i.get(pressure).unwrap(), at_front);
    }
}
