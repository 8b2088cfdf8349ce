//! The FMU's variables: one table, from which the instance gets and sets values and the
//! modelDescription.xml files are written.
//!
//! Where each variable comes from:
//! - the inputs Z and dZ and the outputs force, slope, gas force and valve opening take their
//!   names and units from the node's measurement table (`xcp::map::Measurement`);
//! - the node parameters are the protocol's parameter table (`ParamId::ALL`), named and
//!   unit-ed as the A2L names them (`xcp::map::parameter_name`, `parameter_unit`), limited by
//!   the node's gate (`node::limits`); the two that only mean something on a bus (the
//!   watchdog and the resync command) are left out;
//! - the damper geometry is [`GEOMETRY`] (the fields of `DamperGeometry`, the host's
//!   `[damper]` keys), the tuning factor's design point [`DESIGN`] (`ReliefTuning`, the host's
//!   `relief.design_*` keys).
//!
//! Value references: time 0, inputs from 1, outputs from 10, node parameters 100 + the parameter's
//! code on the wire, geometry 200 + its index, design point 300 + its index.

use damper_firmware::node::limits;
use damper_firmware::xcp::map::{parameter_name, parameter_unit, Measurement};
use damper_firmware::{DamperGeometry, ReliefTuning};
use damper_protocol::frame::param::ParamId;

/// An FMI value reference.
pub type ValueReference = u32;

/// The smallest f32 above 0: "positive" as an inclusive lower limit, as the node's gate writes
/// it.
pub const SMALLEST_POSITIVE: f32 = f32::from_bits(1);

/// The type of a variable (FMI 3 names; FMI 2 has Real for Float64 and Integer for both
/// integer types).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A 64-bit float.
    Float64,
    /// A signed 32-bit integer (a code).
    Int32,
    /// An unsigned 32-bit integer (a count).
    UInt32,
    /// A flag.
    Boolean,
}

/// FMI causality.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    /// The independent variable, time.
    Independent,
    /// Set by the master at every communication point.
    Input,
    /// Read by the master.
    Output,
    /// Set by the master before or during the run.
    Parameter,
    /// Computed from parameters.
    CalculatedParameter,
    /// Internal, readable.
    Local,
}

/// FMI variability.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variability {
    /// Set only before the end of initialisation.
    Fixed,
    /// Set between steps too.
    Tunable,
    /// Changes continuously in time.
    Continuous,
    /// Changes only at steps.
    Discrete,
}

/// A motion input of the strut.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Input {
    /// Relative displacement Z [m], extension positive.
    Displacement,
    /// Relative velocity dZ [m/s].
    Velocity,
}

/// What the strut answers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Output {
    /// Strut force F_D [N].
    Force,
    /// dF_D/d(dZ) [N s/m].
    Slope,
    /// Gas-column part of the force [N].
    GasForce,
    /// Relief-valve opening, 0 to 1.
    ValveOpening,
    /// The largest orifice force an instantaneous valve allows within the step [N].
    ForceLimit,
    /// The relief valve is latched open.
    ReliefOpen,
    /// The gas column has collapsed: the force is not physical.
    BottomedOut,
}

impl Output {
    /// Every output, in value-reference order.
    pub const ALL: [Self; 7] = [
        Self::Force,
        Self::Slope,
        Self::GasForce,
        Self::ValveOpening,
        Self::ForceLimit,
        Self::ReliefOpen,
        Self::BottomedOut,
    ];
}

/// One f32 field of a parameter struct `T` (`DamperGeometry`, `ReliefTuning`), exposed as a
/// fixed, positive Float64 parameter.
#[derive(Debug, Clone, Copy)]
pub struct Field<T> {
    /// The field's name (the host's key: in `[damper]` for the geometry, `relief.design_*`
    /// for the design point).
    pub name: &'static str,
    /// Its unit ("" if dimensionless).
    pub unit: &'static str,
    /// What it is.
    pub description: &'static str,
    /// Reads it.
    pub get: fn(&T) -> f32,
    /// Writes it.
    pub set: fn(&mut T, f32),
}

impl<T> Field<T> {
    /// The variable row of `field` (empty names for an index beyond the table).
    fn row(field: Option<&Self>) -> Row {
        (
            field.map_or("", |f| f.name),
            field.map_or("", |f| f.unit),
            field.map_or("", |f| f.description),
            Kind::Float64,
            Causality::Parameter,
            Variability::Fixed,
            POSITIVE,
        )
    }
}

/// The damper geometry, field by field (paper Table 1).
pub const GEOMETRY: [Field<DamperGeometry>; 11] = [
    Field {
        name: "fluid_density_kg_m3",
        unit: "kg/m3",
        description: "hydraulic fluid density rho",
        get: |g| g.fluid_density_kg_m3,
        set: |g, v| g.fluid_density_kg_m3 = v,
    },
    Field {
        name: "piston_area_m2",
        unit: "m2",
        description: "piston area A_p",
        get: |g| g.piston_area_m2,
        set: |g, v| g.piston_area_m2 = v,
    },
    Field {
        name: "rod_area_m2",
        unit: "m2",
        description: "piston-rod area A_r",
        get: |g| g.rod_area_m2,
        set: |g, v| g.rod_area_m2 = v,
    },
    Field {
        name: "piston_orifice_area_m2",
        unit: "m2",
        description: "area of one piston orifice A_n1",
        get: |g| g.piston_orifice_area_m2,
        set: |g, v| g.piston_orifice_area_m2 = v,
    },
    Field {
        name: "base_orifice_area_m2",
        unit: "m2",
        description: "base orifice area A_n2",
        get: |g| g.base_orifice_area_m2,
        set: |g, v| g.base_orifice_area_m2 = v,
    },
    Field {
        name: "piston_discharge_coefficient",
        unit: "",
        description: "discharge coefficient of the piston orifices C_d1",
        get: |g| g.piston_discharge_coefficient,
        set: |g, v| g.piston_discharge_coefficient = v,
    },
    Field {
        name: "base_discharge_coefficient",
        unit: "",
        description: "discharge coefficient of the base orifice C_d2",
        get: |g| g.base_discharge_coefficient,
        set: |g, v| g.base_discharge_coefficient = v,
    },
    Field {
        name: "piston_orifice_count",
        unit: "",
        description: "number of piston orifices n",
        get: |g| g.piston_orifice_count,
        set: |g, v| g.piston_orifice_count = v,
    },
    Field {
        name: "gas_pressure_pa",
        unit: "Pa",
        description: "gas pressure at static equilibrium P_0",
        get: |g| g.gas_pressure_pa,
        set: |g, v| g.gas_pressure_pa = v,
    },
    Field {
        name: "gas_volume_m3",
        unit: "m3",
        description: "gas volume at static equilibrium V_0",
        get: |g| g.gas_volume_m3,
        set: |g, v| g.gas_volume_m3 = v,
    },
    Field {
        name: "polytropic_index",
        unit: "",
        description: "polytropic index of the gas nu",
        get: |g| g.polytropic_index,
        set: |g, v| g.polytropic_index = v,
    },
];

/// The design point the tuning factor is taken at (paper eqs. 12-14): the fields of
/// `ReliefTuning`.
pub const DESIGN: [Field<ReliefTuning>; 2] = [
    Field {
        name: "design_damping_ratio",
        unit: "",
        description: "damping ratio xi of the linear design system the tuning factor refers to",
        get: |t| t.design_damping_ratio,
        set: |t, v| t.design_damping_ratio = v,
    },
    Field {
        name: "design_amplitude_m",
        unit: "m",
        description: "base amplitude X_r of the design point the tuning factor refers to",
        get: |t| t.design_amplitude_m,
        set: |t, v| t.design_amplitude_m = v,
    },
];

/// What a variable stands for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// The communication point the instance is at [s].
    Time,
    /// A motion input.
    Input(Input),
    /// An answer of the strut.
    Output(Output),
    /// A node parameter of the protocol's table.
    Node(ParamId),
    /// A damper-geometry field, by its index in [`GEOMETRY`].
    Geometry(usize),
    /// A design-point field, by its index in [`DESIGN`].
    Design(usize),
}

const OUTPUT_BASE: ValueReference = 10;
const NODE_BASE: ValueReference = 100;
const GEOMETRY_BASE: ValueReference = 200;
const DESIGN_BASE: ValueReference = 300;

/// How the FMU exposes a node parameter: its type, causality and variability; `None` for a
/// parameter that only means something on a bus.
pub fn node_role(param: ParamId) -> Option<(Kind, Causality, Variability)> {
    use Causality::*;
    use Variability::*;
    Some(match param {
        ParamId::Mode => (Kind::Int32, Parameter, Tunable),
        ParamId::ReliefPressurePa
        | ParamId::TuningFactor
        | ParamId::ValveTimeConstantS
        | ParamId::ValveReseatRatio
        | ParamId::SpringStiffnessNPerM => (Kind::Float64, Parameter, Tunable),
        ParamId::ForceCapN => (Kind::Float64, CalculatedParameter, Tunable),
        ParamId::StepCount => (Kind::UInt32, Local, Discrete),
        ParamId::ExchangePeriodUs => (Kind::UInt32, Parameter, Fixed),
        ParamId::WatchdogPeriods | ParamId::Resync => return None,
    })
}

fn node_description(param: ParamId) -> &'static str {
    match param {
        ParamId::Mode => "damper mode: 0 constant orifice, 1 sequential",
        ParamId::ReliefPressurePa => {
            "relief (cracking) pressure (P12)_0; setting it or the tuning factor clears the other"
        }
        ParamId::TuningFactor => {
            "tuning factor tf: the relief pressure tf K_s X_s / alpha, with the spring stiffness, \
             the design point and the geometry in force"
        }
        ParamId::ValveTimeConstantS => "relief-valve time constant tau, 0 = ideal valve",
        ParamId::ValveReseatRatio => "reseat pressure as a fraction of the cracking pressure",
        ParamId::SpringStiffnessNPerM => "spring stiffness K_s of the axle (for the tuning factor)",
        ParamId::ForceCapN => "largest orifice force of the relief valve, alpha (P12)_0",
        ParamId::StepCount => "steps the damper core has taken",
        ParamId::ExchangePeriodUs => "the node's integration step: the communication step",
        ParamId::WatchdogPeriods | ParamId::Resync => "",
    }
}

/// One variable of the FMU.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Variable {
    /// What it stands for.
    pub quantity: Quantity,
    /// Its value reference.
    pub value_reference: ValueReference,
    /// Its name.
    pub name: &'static str,
    /// What it is.
    pub description: &'static str,
    /// Its unit ("" if none).
    pub unit: &'static str,
    /// Its type.
    pub kind: Kind,
    /// FMI causality.
    pub causality: Causality,
    /// FMI variability.
    pub variability: Variability,
    /// Inclusive limits, if any.
    pub limits: Option<(f64, f64)>,
}

/// Positive and finite, as f32 limits.
const POSITIVE: Option<(f64, f64)> = Some((SMALLEST_POSITIVE as f64, f32::MAX as f64));

impl Quantity {
    /// Every quantity of the FMU, in value-reference order.
    pub fn all() -> impl Iterator<Item = Self> {
        core::iter::once(Self::Time)
            .chain(
                [Input::Displacement, Input::Velocity]
                    .into_iter()
                    .map(Self::Input),
            )
            .chain(Output::ALL.into_iter().map(Self::Output))
            .chain(
                ParamId::ALL
                    .into_iter()
                    .filter(|p| node_role(*p).is_some())
                    .map(Self::Node),
            )
            .chain((0..GEOMETRY.len()).map(Self::Geometry))
            .chain((0..DESIGN.len()).map(Self::Design))
    }

    /// The quantity of a value reference.
    pub fn of(value_reference: ValueReference) -> Option<Self> {
        Self::all().find(|q| q.value_reference() == value_reference)
    }

    /// Its value reference.
    pub fn value_reference(self) -> ValueReference {
        let index = |i: usize| ValueReference::try_from(i).unwrap_or(ValueReference::MAX);
        match self {
            Self::Time => 0,
            Self::Input(Input::Displacement) => 1,
            Self::Input(Input::Velocity) => 2,
            Self::Output(o) => {
                OUTPUT_BASE + index(Output::ALL.iter().position(|x| *x == o).unwrap_or(0))
            }
            Self::Node(p) => NODE_BASE + ValueReference::from(p.code()),
            Self::Geometry(i) => GEOMETRY_BASE + index(i),
            Self::Design(i) => DESIGN_BASE + index(i),
        }
    }

    /// The variable: name, unit, type, causality, variability and limits.
    pub fn variable(self) -> Variable {
        let measurement = |m: Measurement| (m.name(), m.unit());
        let (name, unit, description, kind, causality, variability, limits) = match self {
            Self::Time => (
                "time",
                "s",
                "simulation time",
                Kind::Float64,
                Causality::Independent,
                Variability::Continuous,
                None,
            ),
            Self::Input(input) => {
                let (m, description) = match input {
                    Input::Displacement => (
                        Measurement::RelativeDisplacementM,
                        "relative displacement Z = x_s - x_u, extension positive",
                    ),
                    Input::Velocity => (Measurement::RelativeVelocityMPerS, "relative velocity dZ"),
                };
                let (name, unit) = measurement(m);
                let input = (Kind::Float64, Causality::Input, Variability::Continuous);
                (name, unit, description, input.0, input.1, input.2, None)
            }
            Self::Output(output) => output_variable(output),
            Self::Node(param) => {
                let (kind, causality, variability) = node_role(param).unwrap_or((
                    Kind::Float64,
                    Causality::Local,
                    Variability::Discrete,
                ));
                let limits = match param {
                    ParamId::ExchangePeriodUs => Some((1.0, f64::from(i32::MAX))),
                    _ => limits(param).map(|l| (f64::from(l.lower), f64::from(l.upper))),
                };
                (
                    parameter_name(param),
                    parameter_unit(param),
                    node_description(param),
                    kind,
                    causality,
                    variability,
                    limits,
                )
            }
            Self::Geometry(i) => Field::row(GEOMETRY.get(i)),
            Self::Design(i) => Field::row(DESIGN.get(i)),
        };
        Variable {
            quantity: self,
            value_reference: self.value_reference(),
            name,
            description,
            unit,
            kind,
            causality,
            variability,
            limits,
        }
    }
}

type Row = (
    &'static str,
    &'static str,
    &'static str,
    Kind,
    Causality,
    Variability,
    Option<(f64, f64)>,
);

fn output_variable(output: Output) -> Row {
    let continuous = |m: Measurement, description| {
        (
            m.name(),
            m.unit(),
            description,
            Kind::Float64,
            Causality::Output,
            Variability::Continuous,
            None,
        )
    };
    let flag = |name, description| {
        (
            name,
            "",
            description,
            Kind::Boolean,
            Causality::Output,
            Variability::Discrete,
            None,
        )
    };
    match output {
        Output::Force => continuous(Measurement::ForceN, "strut force F_D = F_d + F_a"),
        Output::Slope => continuous(
            Measurement::SlopeNSPerM,
            "local slope dF_D/d(dZ), for a linearised coupling",
        ),
        Output::GasForce => continuous(Measurement::GasForceN, "gas-column part F_a of the force"),
        Output::ValveOpening => continuous(
            Measurement::ValveOpening,
            "relief-valve opening, 0 closed to 1 open",
        ),
        Output::ForceLimit => (
            "orifice_force_limit",
            "N",
            "the largest orifice force an instantaneous relief valve allows within the step \
             (3.4028235e38 where nothing caps it: constant orifice, or a valve with a lag)",
            Kind::Float64,
            Causality::Output,
            Variability::Continuous,
            None,
        ),
        Output::ReliefOpen => flag("relief_open", "the relief valve is latched open"),
        Output::BottomedOut => flag(
            "bottomed_out",
            "the gas column collapsed (V_0 + A_r Z below 0.1 % of V_0): the force is not physical",
        ),
    }
}

/// Every variable, in value-reference order.
pub fn variables() -> impl Iterator<Item = Variable> {
    Quantity::all().map(Quantity::variable)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn value_references_are_unique_and_map_back() {
        let all: Vec<Variable> = variables().collect();
        for (i, v) in all.iter().enumerate() {
            assert_eq!(Quantity::of(v.value_reference), Some(v.quantity));
            assert!(all[..i]
                .iter()
                .all(|w| w.value_reference != v.value_reference));
            assert!(all[..i].iter().all(|w| w.name != v.name), "{}", v.name);
        }
        assert_eq!(Quantity::of(99), None);
    }

    #[test]
    fn the_geometry_table_names_the_fields_the_firmware_checks() {
        for field in GEOMETRY {
            let mut geometry = DamperGeometry::PAPER;
            (field.set)(&mut geometry, 0.0);
            assert_eq!(geometry.first_invalid_field(), Some((field.name, 0.0)));
            assert_eq!((field.get)(&geometry), 0.0);
        }
    }

    #[test]
    fn the_node_parameters_take_the_gates_limits() {
        let relief = Quantity::Node(ParamId::ValveTimeConstantS).variable();
        assert_eq!(relief.limits, Some((0.0, 10.0)));
        assert_eq!(relief.name, "valve_time_constant");
        assert_eq!(relief.value_reference, 104);
    }
}
