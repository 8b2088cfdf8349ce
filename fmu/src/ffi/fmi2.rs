//! The FMI 2.0 C functions (co-simulation), written from the standard's `fmi2Functions.h`.
//! `fmi2Boolean` is an int; Integer variables are the Int32 and UInt32 ones (a count above
//! 2^31 - 1 reads as 2^31 - 1). Every function checks its pointers, catches panics and reports
//! refusals through the master's (variadic) logger.
#![allow(non_snake_case, clippy::missing_safety_doc)]

use std::ffi::{c_char, c_int, c_void, CStr, CString};

use super::{
    free, get_boolean, get_exact, get_values, guard, into_pointer, no_variables_of, null_argument,
    set_boolean, set_exact, set_values, unsupported, with_host, wrong_type, Host, Status,
};
use crate::instance::{FmuError, Instance, Value};
use crate::model_description::instantiation_token;
use crate::variables::{Kind, ValueReference, Variable};

type Fmi2Status = c_int;
type Fmi2Boolean = c_int;
type Logger = unsafe extern "C" fn(
    env: *mut c_void,
    instance_name: *const c_char,
    status: c_int,
    category: *const c_char,
    message: *const c_char,
    ...
);

/// fmi2CallbackFunctions.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct CallbackFunctions {
    logger: Option<Logger>,
    allocate_memory: *mut c_void,
    free_memory: *mut c_void,
    step_finished: *mut c_void,
    component_environment: *mut c_void,
}

struct Fmi2Host {
    name: CString,
    logger: Option<Logger>,
    environment: *mut c_void,
    instance: Instance,
}

impl Host for Fmi2Host {
    fn instance(&mut self) -> &mut Instance {
        &mut self.instance
    }

    fn log(&self, status: Status, message: &str) {
        let Some(log) = self.logger else {
            return;
        };
        let text = CString::new(message.replace('\0', " ")).unwrap_or_default();
        // SAFETY: the master's logger; the message goes through "%s" so that a '%' in it is
        // never read as a format.
        unsafe {
            log(
                self.environment,
                self.name.as_ptr(),
                status as c_int,
                c"logStatusError".as_ptr(),
                c"%s".as_ptr(),
                text.as_ptr(),
            )
        };
    }
}

unsafe fn with(
    component: *mut c_void,
    call: &str,
    body: impl FnOnce(&mut Instance) -> Result<(), FmuError>,
) -> Fmi2Status {
    // SAFETY: the master passes an instance this library made, or null.
    unsafe { with_host::<Fmi2Host>(component, call, body) }
}

#[no_mangle]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

#[no_mangle]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    component: *mut c_void,
    _logging_on: Fmi2Boolean,
    _n_categories: usize,
    _categories: *const *const c_char,
) -> Fmi2Status {
    unsafe { with(component, "fmi2SetDebugLogging", |_| Ok(())) }
}

/// fmi2CoSimulation.
const CO_SIMULATION: c_int = 1;

#[no_mangle]
pub unsafe extern "C" fn fmi2Instantiate(
    instance_name: *const c_char,
    fmu_type: c_int,
    fmu_guid: *const c_char,
    _resource_location: *const c_char,
    functions: *const CallbackFunctions,
    _visible: Fmi2Boolean,
    _logging_on: Fmi2Boolean,
) -> *mut c_void {
    guard(std::ptr::null_mut(), || {
        // SAFETY: the callbacks are null or the master's struct (the standard's contract).
        let functions = unsafe { functions.as_ref() }.copied();
        let text = |p: *const c_char| {
            // SAFETY: a non-null string argument is NUL-terminated.
            (!p.is_null()).then(|| unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned())
        };
        let name = text(instance_name).unwrap_or_default();
        let Ok(instance) = Instance::new() else {
            return std::ptr::null_mut();
        };
        let h = Fmi2Host {
            name: CString::new(name).unwrap_or_default(),
            logger: functions.and_then(|f| f.logger),
            environment: functions.map_or(std::ptr::null_mut(), |f| f.component_environment),
            instance,
        };
        let expected = instantiation_token();
        let guid = text(fmu_guid);
        if guid.as_deref() != Some(expected.as_str()) {
            h.log(
                Status::Error,
                &format!("fmi2Instantiate: GUID {guid:?} is not this library's {expected}"),
            );
            return std::ptr::null_mut();
        }
        if fmu_type != CO_SIMULATION {
            h.log(
                Status::Error,
                "fmi2Instantiate: only co-simulation is provided (no model exchange)",
            );
            return std::ptr::null_mut();
        }
        into_pointer(h)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2FreeInstance(component: *mut c_void) {
    // SAFETY: made by fmi2Instantiate; the master frees it once.
    unsafe { free::<Fmi2Host>(component) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetupExperiment(
    component: *mut c_void,
    _tolerance_defined: Fmi2Boolean,
    _tolerance: f64,
    _start_time: f64,
    _stop_time_defined: Fmi2Boolean,
    _stop_time: f64,
) -> Fmi2Status {
    unsafe { with(component, "fmi2SetupExperiment", |_| Ok(())) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2EnterInitializationMode(component: *mut c_void) -> Fmi2Status {
    unsafe {
        with(component, "fmi2EnterInitializationMode", |i| {
            i.enter_initialization(0.0)
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2ExitInitializationMode(component: *mut c_void) -> Fmi2Status {
    unsafe {
        with(
            component,
            "fmi2ExitInitializationMode",
            Instance::exit_initialization,
        )
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Terminate(component: *mut c_void) -> Fmi2Status {
    unsafe { with(component, "fmi2Terminate", Instance::terminate) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Reset(component: *mut c_void) -> Fmi2Status {
    unsafe { with(component, "fmi2Reset", Instance::reset) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi2DoStep(
    component: *mut c_void,
    current_communication_point: f64,
    communication_step_size: f64,
    _no_set_fmu_state_prior: Fmi2Boolean,
) -> Fmi2Status {
    unsafe {
        with(component, "fmi2DoStep", |i| {
            i.do_step(current_communication_point, communication_step_size)
        })
    }
}

/// Get and set of the types the FMU has variables of, converted by `$to_c` and `$from_c`;
/// one count for the value references and the values (`@one` makes one of the two, alike but
/// for the values' constness).
macro_rules! typed_access {
    ($get:ident, $set:ident, $t:ty, $to_c:expr, $from_c:expr) => {
        typed_access!(@one $get, *mut $t, get_values, $to_c);
        typed_access!(@one $set, *const $t, set_values, $from_c);
    };
    (@one $name:ident, $values:ty, $access:ident, $convert:expr) => {
        #[no_mangle]
        pub unsafe extern "C" fn $name(
            component: *mut c_void,
            vrs: *const ValueReference,
            n: usize,
            values: $values,
        ) -> Fmi2Status {
            // SAFETY: the master passes an instance this library made, or null, and arrays of
            // `n` elements (the standard's contract).
            unsafe {
                with(component, stringify!($name), |i| {
                    $access(i, (vrs, n), (values, n), $convert)
                })
            }
        }
    };
}

/// An Integer variable's value: an Int32 as it is, a UInt32 above 2^31 - 1 as 2^31 - 1;
/// `None` for another type.
fn get_integer(value: Value) -> Option<c_int> {
    match value {
        Value::Int32(x) => Some(x),
        Value::UInt32(x) => Some(i32::try_from(x).unwrap_or(i32::MAX)),
        _ => None,
    }
}

/// The value `x` sets an Integer variable `v` to: a UInt32 refuses a negative `x`; refused
/// for a variable of another type.
fn set_integer(x: c_int, v: &Variable) -> Result<Value, FmuError> {
    match v.kind {
        Kind::Int32 => Ok(Value::Int32(x)),
        Kind::UInt32 => u32::try_from(x)
            .map(Value::UInt32)
            .map_err(|_| FmuError::OutOfRange {
                name: v.name,
                value: f64::from(x),
            }),
        _ => Err(wrong_type(v.value_reference)),
    }
}

typed_access!(fmi2GetReal, fmi2SetReal, f64, get_exact, set_exact);
typed_access!(
    fmi2GetInteger,
    fmi2SetInteger,
    c_int,
    get_integer,
    set_integer
);
typed_access!(
    fmi2GetBoolean,
    fmi2SetBoolean,
    Fmi2Boolean,
    get_boolean,
    set_boolean
);

no_variables_of! { Fmi2Host;
    fmi2GetString(values: *mut *const c_char);
    fmi2SetString(values: *const *const c_char);
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetStatus(
    component: *mut c_void,
    _kind: c_int,
    value: *mut Fmi2Status,
) -> Fmi2Status {
    unsafe {
        with(component, "fmi2GetStatus", |_| {
            // Every step completes synchronously: the status of the last one is OK.
            let value = value.as_mut().ok_or_else(null_argument)?;
            *value = Status::Ok as c_int;
            Ok(())
        })
    }
}

unsupported! { Fmi2Host;
    fmi2GetFMUstate(state: *mut *mut c_void);
    fmi2SetFMUstate(state: *mut c_void);
    fmi2FreeFMUstate(state: *mut *mut c_void);
    fmi2SerializedFMUstateSize(state: *mut c_void, size: *mut usize);
    fmi2SerializeFMUstate(state: *mut c_void, bytes: *mut c_char, size: usize);
    fmi2DeSerializeFMUstate(bytes: *const c_char, size: usize, state: *mut *mut c_void);
    fmi2GetDirectionalDerivative(u: *const ValueReference, nu: usize, k: *const ValueReference, nk: usize, seed: *const f64, out: *mut f64);
    fmi2SetRealInputDerivatives(vrs: *const ValueReference, n: usize, orders: *const c_int, values: *const f64);
    fmi2GetRealOutputDerivatives(vrs: *const ValueReference, n: usize, orders: *const c_int, values: *mut f64);
    fmi2CancelStep();
    fmi2GetRealStatus(kind: c_int, value: *mut f64);
    fmi2GetIntegerStatus(kind: c_int, value: *mut c_int);
    fmi2GetBooleanStatus(kind: c_int, value: *mut Fmi2Boolean);
    fmi2GetStringStatus(kind: c_int, value: *mut *const c_char);
}
