//! The node's damper core as an FMU (FMI 3.0 and FMI 2.0 co-simulation): one strut per
//! instance, the same f32 code a node runs (`damper_firmware::DamperCore`), its parameters
//! through the node's own parameter gate.
//!
//! A tour, bottom-up:
//! - [`variables`]: the one table of the FMU's variables (inputs, outputs, parameters), taken
//!   from the node's parameter and measurement tables;
//! - [`gate`]: the node's parameter gate, reached with the node's own `ParamRequest`;
//! - [`instance`]: one instance: settings, damper core, get/set, step, the FMI phases;
//! - [`model_description`]: modelDescription.xml for either FMI version, from the table;
//! - (the packager, `src/bin/package/`, writes the .fmu archive: a zip);
//! - `ffi`: the C functions of FMI 3 (`fmi3*`) and FMI 2 (`fmi2*`), one shared library for
//!   both; every entry point checks its pointers and catches any panic.

pub mod gate;
pub mod instance;
pub mod model_description;
pub mod variables;

mod ffi;
