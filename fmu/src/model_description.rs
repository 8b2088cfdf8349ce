//! modelDescription.xml for FMI 3.0 and FMI 2.0, written from the variable table
//! ([`crate::variables`]) and the start values of a fresh instance (the node's power-up
//! configuration read back through its gate): no hand-written copy.

use std::fmt::Write;

use crate::instance::{FmuError, Instance, Value};
use crate::variables::{variables, Causality, Kind, Output, Quantity, Variability, Variable};

/// The FMU's model identifier: the shared library's name in `binaries/<platform>/`.
pub const MODEL_IDENTIFIER: &str = "damper";
/// The model's name.
pub const MODEL_NAME: &str = "SequentialDamper";

/// The FMI version a model description is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FmiVersion {
    /// FMI 2.0.
    Fmi2,
    /// FMI 3.0.
    Fmi3,
}

/// The instantiation token (FMI 3) or GUID (FMI 2): a digest of the variable table and the
/// crate's version, so that a library and a description of different tables do not pair.
pub fn instantiation_token() -> String {
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    let mut feed = |bytes: &[u8]| {
        for byte in bytes {
            hash = (hash ^ u64::from(*byte)).wrapping_mul(0x0100_0000_01b3);
        }
    };
    feed(env!("CARGO_PKG_VERSION").as_bytes());
    for v in variables() {
        feed(v.name.as_bytes());
        feed(&v.value_reference.to_le_bytes());
        feed(format!("{:?}{:?}{:?}", v.kind, v.causality, v.variability).as_bytes());
    }
    let h = format!("{hash:016x}");
    let (a, b) = h.split_at(8);
    let (b, c) = b.split_at(4);
    format!("{{{a}-{b}-{c}-8000-{h:.12}}}")
}

/// A unit's exponents of kg, m, s and its factor to SI.
fn base_unit(unit: &str) -> Option<(i32, i32, i32, f64)> {
    Some(match unit {
        "m" => (0, 1, 0, 1.0),
        "m/s" => (0, 1, -1, 1.0),
        "m2" => (0, 2, 0, 1.0),
        "m3" => (0, 3, 0, 1.0),
        "kg/m3" => (1, -3, 0, 1.0),
        "N" => (1, 1, -2, 1.0),
        "N s/m" => (1, 0, -1, 1.0),
        "N/m" => (1, 0, -2, 1.0),
        "Pa" => (1, -1, -2, 1.0),
        "s" => (0, 0, 1, 1.0),
        "us" => (0, 0, 1, 1e-6),
        _ => return None,
    })
}

fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn causality(c: Causality) -> &'static str {
    match c {
        Causality::Independent => "independent",
        Causality::Input => "input",
        Causality::Output => "output",
        Causality::Parameter => "parameter",
        Causality::CalculatedParameter => "calculatedParameter",
        Causality::Local => "local",
    }
}

fn variability(v: Variability) -> &'static str {
    match v {
        Variability::Fixed => "fixed",
        Variability::Tunable => "tunable",
        Variability::Continuous => "continuous",
        Variability::Discrete => "discrete",
    }
}

fn value_text(value: Value) -> String {
    match value {
        Value::Float64(v) => format!("{v:e}"),
        Value::Int32(v) => v.to_string(),
        Value::UInt32(v) => v.to_string(),
        Value::Boolean(v) => v.to_string(),
    }
}

/// Whether the variable carries a start value (the master's to set): inputs and parameters.
fn has_start(v: &Variable) -> bool {
    matches!(v.causality, Causality::Input | Causality::Parameter)
}

/// The start, min, max and unit attributes of a variable.
fn value_attributes(v: &Variable, start: Value) -> String {
    let mut a = String::new();
    if has_start(v) {
        let _ = write!(a, " start=\"{}\"", value_text(start));
    }
    if let Some((min, max)) = v.limits {
        match v.kind {
            Kind::Float64 => {
                let _ = write!(a, " min=\"{min:e}\" max=\"{max:e}\"");
            }
            Kind::Int32 | Kind::UInt32 => {
                let _ = write!(a, " min=\"{min}\" max=\"{max}\"");
            }
            Kind::Boolean => {}
        }
    }
    if !v.unit.is_empty() && v.kind == Kind::Float64 {
        let _ = write!(a, " unit=\"{}\"", escape(v.unit));
    }
    a
}

fn units() -> Vec<&'static str> {
    let mut units: Vec<&str> = variables()
        .filter(|v| v.kind == Kind::Float64 && !v.unit.is_empty())
        .map(|v| v.unit)
        .collect();
    units.sort_unstable();
    units.dedup();
    units
}

fn unit_definitions(x: &mut String) {
    let _ = writeln!(x, "  <UnitDefinitions>");
    for unit in units() {
        let (kg, m, s, factor) = base_unit(unit).unwrap_or((0, 0, 0, 1.0));
        let mut base = String::new();
        for (name, exponent) in [("kg", kg), ("m", m), ("s", s)] {
            if exponent != 0 {
                let _ = write!(base, " {name}=\"{exponent}\"");
            }
        }
        if factor != 1.0 {
            let _ = write!(base, " factor=\"{factor:e}\"");
        }
        let _ = writeln!(
            x,
            "    <Unit name=\"{}\"><BaseUnit{base}/></Unit>",
            escape(unit)
        );
    }
    let _ = writeln!(x, "  </UnitDefinitions>");
}

fn log_categories(x: &mut String) {
    let _ = writeln!(x, "  <LogCategories>");
    let _ = writeln!(
        x,
        "    <Category name=\"logStatusError\" description=\"calls refused, with the reason\"/>"
    );
    let _ = writeln!(x, "  </LogCategories>");
}

fn default_experiment(x: &mut String, step_s: f64) {
    let _ = writeln!(
        x,
        "  <DefaultExperiment startTime=\"0\" stopTime=\"1\" stepSize=\"{step_s:e}\"/>"
    );
}

/// Whether a variable is one the master reads after initialisation (FMI's initial unknowns).
fn is_initial_unknown(v: &Variable) -> bool {
    matches!(
        v.causality,
        Causality::Output | Causality::CalculatedParameter
    )
}

/// The modelDescription.xml of `version`.
pub fn model_description(version: FmiVersion) -> Result<String, FmuError> {
    let instance = Instance::new()?;
    let mut x = String::new();
    let _ = writeln!(x, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>");
    let description = "The node's sequential damper (one strut): the f32 damper core of \
        damper-firmware, stepping once per node step; inputs Z and dZ, outputs force, slope, \
        gas force, valve opening and flags";
    let token = instantiation_token();
    let tool = concat!("damper-fmu ", env!("CARGO_PKG_VERSION"));
    let step_s = instance.node_step_s();
    match version {
        FmiVersion::Fmi2 => {
            let _ = writeln!(
                x,
                "<fmiModelDescription fmiVersion=\"2.0\" modelName=\"{MODEL_NAME}\" guid=\"{token}\" description=\"{description}\" generationTool=\"{tool}\" variableNamingConvention=\"flat\" numberOfEventIndicators=\"0\">"
            );
            let _ = writeln!(
                x,
                "  <CoSimulation modelIdentifier=\"{MODEL_IDENTIFIER}\" canHandleVariableCommunicationStepSize=\"false\" canBeInstantiatedOnlyOncePerProcess=\"false\" canNotUseMemoryManagementFunctions=\"true\" canGetAndSetFMUstate=\"false\" canSerializeFMUstate=\"false\" providesDirectionalDerivative=\"false\"/>"
            );
        }
        FmiVersion::Fmi3 => {
            let _ = writeln!(
                x,
                "<fmiModelDescription fmiVersion=\"3.0\" modelName=\"{MODEL_NAME}\" instantiationToken=\"{token}\" description=\"{description}\" generationTool=\"{tool}\" variableNamingConvention=\"flat\">"
            );
            let _ = writeln!(
                x,
                "  <CoSimulation modelIdentifier=\"{MODEL_IDENTIFIER}\" canHandleVariableCommunicationStepSize=\"false\" fixedInternalStepSize=\"{step_s:e}\" canBeInstantiatedOnlyOncePerProcess=\"false\" canGetAndSetFMUState=\"false\" canSerializeFMUState=\"false\" providesDirectionalDerivatives=\"false\" providesAdjointDerivatives=\"false\" hasEventMode=\"false\" providesIntermediateUpdate=\"false\" canReturnEarlyAfterIntermediateUpdate=\"false\"/>"
            );
        }
    }
    unit_definitions(&mut x);
    log_categories(&mut x);
    default_experiment(&mut x, step_s);
    let all: Vec<Variable> = variables().collect();
    let _ = writeln!(x, "  <ModelVariables>");
    for v in &all {
        let start = instance.get(v.value_reference)?;
        let attributes = value_attributes(v, start);
        let common = format!(
            "name=\"{}\" valueReference=\"{}\" description=\"{}\" causality=\"{}\"",
            escape(v.name),
            v.value_reference,
            escape(v.description),
            causality(v.causality),
        );
        // The independent variable has no variability attribute in FMI 2 (it is continuous).
        let variability_attribute = if v.causality == Causality::Independent {
            String::new()
        } else {
            format!(" variability=\"{}\"", variability(v.variability))
        };
        let initial = match v.causality {
            Causality::Parameter => " initial=\"exact\"",
            Causality::CalculatedParameter | Causality::Local => " initial=\"calculated\"",
            _ => "",
        };
        match version {
            FmiVersion::Fmi2 => {
                let element = match v.kind {
                    Kind::Float64 => "Real",
                    Kind::Int32 | Kind::UInt32 => "Integer",
                    Kind::Boolean => "Boolean",
                };
                let _ = writeln!(
                    x,
                    "    <ScalarVariable {common}{variability_attribute}{initial}><{element}{attributes}/></ScalarVariable>"
                );
            }
            FmiVersion::Fmi3 => {
                let element = match v.kind {
                    Kind::Float64 => "Float64",
                    Kind::Int32 => "Int32",
                    Kind::UInt32 => "UInt32",
                    Kind::Boolean => "Boolean",
                };
                let _ = writeln!(
                    x,
                    "    <{element} {common}{variability_attribute}{initial}{attributes}/>"
                );
            }
        }
    }
    let _ = writeln!(x, "  </ModelVariables>");
    model_structure(&mut x, &all, version);
    let _ = writeln!(x, "</fmiModelDescription>");
    Ok(x)
}

/// Outputs depend on both inputs (direct feedthrough: the answer to the Motion in force).
fn model_structure(x: &mut String, all: &[Variable], version: FmiVersion) {
    let inputs: Vec<&Variable> = all
        .iter()
        .filter(|v| v.causality == Causality::Input)
        .collect();
    let outputs = Output::ALL.map(|o| Quantity::Output(o).variable());
    let _ = writeln!(x, "  <ModelStructure>");
    match version {
        FmiVersion::Fmi2 => {
            // FMI 2 refers to variables by their 1-based place in ModelVariables.
            let index = |v: &Variable| {
                all.iter()
                    .position(|w| w.value_reference == v.value_reference)
                    .map_or(0, |i| i + 1)
            };
            let input_indices: Vec<String> = inputs.iter().map(|v| index(v).to_string()).collect();
            let _ = writeln!(x, "    <Outputs>");
            for v in &outputs {
                let _ = writeln!(
                    x,
                    "      <Unknown index=\"{}\" dependencies=\"{}\"/>",
                    index(v),
                    input_indices.join(" ")
                );
            }
            let _ = writeln!(x, "    </Outputs>");
            let _ = writeln!(x, "    <InitialUnknowns>");
            for v in all.iter().filter(|v| is_initial_unknown(v)) {
                let _ = writeln!(x, "      <Unknown index=\"{}\"/>", index(v));
            }
            let _ = writeln!(x, "    </InitialUnknowns>");
        }
        FmiVersion::Fmi3 => {
            let input_refs: Vec<String> = inputs
                .iter()
                .map(|v| v.value_reference.to_string())
                .collect();
            for v in &outputs {
                let _ = writeln!(
                    x,
                    "    <Output valueReference=\"{}\" dependencies=\"{}\"/>",
                    v.value_reference,
                    input_refs.join(" ")
                );
            }
            for v in all.iter().filter(|v| is_initial_unknown(v)) {
                let _ = writeln!(
                    x,
                    "    <InitialUnknown valueReference=\"{}\"/>",
                    v.value_reference
                );
            }
        }
    }
    let _ = writeln!(x, "  </ModelStructure>");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_unit_has_a_definition() {
        for unit in units() {
            assert!(base_unit(unit).is_some(), "{unit}");
        }
    }

    #[test]
    fn both_descriptions_name_every_variable_once() {
        for version in [FmiVersion::Fmi2, FmiVersion::Fmi3] {
            let xml = model_description(version).unwrap();
            for v in variables() {
                assert_eq!(
                    xml.matches(&format!("name=\"{}\" ", v.name)).count(),
                    1,
                    "{}",
                    v.name
                );
            }
        }
    }
}
