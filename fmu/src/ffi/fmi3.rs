//! The FMI 3.0 C functions (co-simulation), written from the standard's `fmi3Functions.h`.
//! `fmi3Boolean` is C's `bool`, taken as a byte; every function checks its instance and array
//! pointers, catches panics and reports refusals through the master's `logMessage`.
#![allow(non_snake_case, clippy::missing_safety_doc)]

use std::ffi::{c_char, c_void, CStr, CString};

use super::{
    free, get_boolean, get_exact, get_values, guard, into_pointer, no_variables_of, set_boolean,
    set_exact, set_values, unsupported, with_host, Host, Status,
};
use crate::instance::{FmuError, Instance};
use crate::model_description::instantiation_token;
use crate::variables::ValueReference;

type Fmi3Status = i32;
type Fmi3Boolean = u8;
type LogMessage = unsafe extern "C" fn(
    env: *mut c_void,
    status: i32,
    category: *const c_char,
    message: *const c_char,
);

struct Fmi3Host {
    environment: *mut c_void,
    log_message: Option<LogMessage>,
    instance: Instance,
}

impl Host for Fmi3Host {
    fn instance(&mut self) -> &mut Instance {
        &mut self.instance
    }

    fn log(&self, status: Status, message: &str) {
        let Some(log) = self.log_message else {
            return;
        };
        let category = c"logStatusError";
        let text = CString::new(message.replace('\0', " ")).unwrap_or_default();
        // SAFETY: the master's callback, with its environment and two NUL-terminated strings.
        unsafe {
            log(
                self.environment,
                status as i32,
                category.as_ptr(),
                text.as_ptr(),
            )
        };
    }
}

/// Runs `body` on the instance behind `instance`; Error for a null instance, Fatal on a panic.
unsafe fn with(
    instance: *mut c_void,
    call: &str,
    body: impl FnOnce(&mut Instance) -> Result<(), FmuError>,
) -> Fmi3Status {
    // SAFETY: the master passes an instance this library made, or null.
    unsafe { with_host::<Fmi3Host>(instance, call, body) }
}

#[no_mangle]
pub extern "C" fn fmi3GetVersion() -> *const c_char {
    c"3.0".as_ptr()
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetDebugLogging(
    instance: *mut c_void,
    _logging_on: Fmi3Boolean,
    _n_categories: usize,
    _categories: *const *const c_char,
) -> Fmi3Status {
    // Errors are always logged; there is no debug output to switch.
    unsafe { with(instance, "fmi3SetDebugLogging", |_| Ok(())) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateCoSimulation(
    _instance_name: *const c_char,
    token: *const c_char,
    _resource_path: *const c_char,
    _visible: Fmi3Boolean,
    _logging_on: Fmi3Boolean,
    event_mode_used: Fmi3Boolean,
    _early_return_allowed: Fmi3Boolean,
    _required_intermediate_variables: *const ValueReference,
    _n_required_intermediate_variables: usize,
    instance_environment: *mut c_void,
    log_message: Option<LogMessage>,
    _intermediate_update: *mut c_void,
) -> *mut c_void {
    guard(std::ptr::null_mut(), || {
        let h = Fmi3Host {
            environment: instance_environment,
            log_message,
            instance: match Instance::new() {
                Ok(instance) => instance,
                Err(_) => return std::ptr::null_mut(),
            },
        };
        let expected = instantiation_token();
        let token = (!token.is_null())
            // SAFETY: a non-null token is a NUL-terminated string (the standard's contract).
            .then(|| {
                unsafe { CStr::from_ptr(token) }
                    .to_string_lossy()
                    .into_owned()
            });
        if token.as_deref() != Some(expected.as_str()) {
            h.log(
                Status::Error,
                &format!(
                    "fmi3InstantiateCoSimulation: instantiation token {token:?} is not this library's {expected}"
                ),
            );
            return std::ptr::null_mut();
        }
        if event_mode_used != 0 {
            h.log(
                Status::Error,
                "fmi3InstantiateCoSimulation: event mode is not supported (hasEventMode=\"false\")",
            );
            return std::ptr::null_mut();
        }
        into_pointer(h)
    })
}

#[no_mangle]
pub extern "C" fn fmi3InstantiateModelExchange(
    _instance_name: *const c_char,
    _token: *const c_char,
    _resource_path: *const c_char,
    _visible: Fmi3Boolean,
    _logging_on: Fmi3Boolean,
    _environment: *mut c_void,
    _log_message: Option<LogMessage>,
) -> *mut c_void {
    std::ptr::null_mut()
}

#[no_mangle]
pub unsafe extern "C" fn fmi3FreeInstance(instance: *mut c_void) {
    // SAFETY: made by instantiate; the master frees it once.
    unsafe { free::<Fmi3Host>(instance) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi3EnterInitializationMode(
    instance: *mut c_void,
    _tolerance_defined: Fmi3Boolean,
    _tolerance: f64,
    start_time: f64,
    _stop_time_defined: Fmi3Boolean,
    _stop_time: f64,
) -> Fmi3Status {
    unsafe {
        with(instance, "fmi3EnterInitializationMode", |i| {
            i.enter_initialization(start_time)
        })
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi3ExitInitializationMode(instance: *mut c_void) -> Fmi3Status {
    unsafe {
        with(
            instance,
            "fmi3ExitInitializationMode",
            Instance::exit_initialization,
        )
    }
}

#[no_mangle]
pub unsafe extern "C" fn fmi3EnterStepMode(instance: *mut c_void) -> Fmi3Status {
    // Without event mode the instance is in step mode after initialisation already.
    unsafe { with(instance, "fmi3EnterStepMode", |_| Ok(())) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi3Terminate(instance: *mut c_void) -> Fmi3Status {
    unsafe { with(instance, "fmi3Terminate", Instance::terminate) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi3Reset(instance: *mut c_void) -> Fmi3Status {
    unsafe { with(instance, "fmi3Reset", Instance::reset) }
}

#[no_mangle]
pub unsafe extern "C" fn fmi3DoStep(
    instance: *mut c_void,
    current_communication_point: f64,
    communication_step_size: f64,
    _no_set_fmu_state_prior: Fmi3Boolean,
    event_handling_needed: *mut Fmi3Boolean,
    terminate_simulation: *mut Fmi3Boolean,
    early_return: *mut Fmi3Boolean,
    last_successful_time: *mut f64,
) -> Fmi3Status {
    unsafe {
        with(instance, "fmi3DoStep", |i| {
            let before = current_communication_point;
            let result = i.do_step(current_communication_point, communication_step_size);
            let reached = if result.is_ok() {
                before + communication_step_size
            } else {
                before
            };
            // SAFETY: each out pointer is null or writable (the standard's contract).
            for flag in [event_handling_needed, terminate_simulation, early_return] {
                if let Some(flag) = flag.as_mut() {
                    *flag = 0;
                }
            }
            if let Some(time) = last_successful_time.as_mut() {
                *time = reached;
            }
            result
        })
    }
}

/// Get and set of the types the FMU has variables of, converted by `$to_c` and `$from_c`
/// (`@one` makes one of the two, alike but for the values' constness).
macro_rules! typed_access {
    ($get:ident, $set:ident, $t:ty, $to_c:expr, $from_c:expr) => {
        typed_access!(@one $get, *mut $t, get_values, $to_c);
        typed_access!(@one $set, *const $t, set_values, $from_c);
    };
    (@one $name:ident, $values:ty, $access:ident, $convert:expr) => {
        #[no_mangle]
        pub unsafe extern "C" fn $name(
            instance: *mut c_void,
            vrs: *const ValueReference,
            n_vrs: usize,
            values: $values,
            n_values: usize,
        ) -> Fmi3Status {
            // SAFETY: the master passes an instance this library made, or null, and arrays of
            // the lengths it gives (the standard's contract).
            unsafe {
                with(instance, stringify!($name), |i| {
                    $access(i, (vrs, n_vrs), (values, n_values), $convert)
                })
            }
        }
    };
}

typed_access!(fmi3GetFloat64, fmi3SetFloat64, f64, get_exact, set_exact);
typed_access!(fmi3GetInt32, fmi3SetInt32, i32, get_exact, set_exact);
typed_access!(fmi3GetUInt32, fmi3SetUInt32, u32, get_exact, set_exact);
typed_access!(
    fmi3GetBoolean,
    fmi3SetBoolean,
    Fmi3Boolean,
    get_boolean,
    set_boolean
);

no_variables_of! { Fmi3Host;
    fmi3GetFloat32(values: *mut f32, n_values: usize);
    fmi3SetFloat32(values: *const f32, n_values: usize);
    fmi3GetInt8(values: *mut i8, n_values: usize);
    fmi3SetInt8(values: *const i8, n_values: usize);
    fmi3GetUInt8(values: *mut u8, n_values: usize);
    fmi3SetUInt8(values: *const u8, n_values: usize);
    fmi3GetInt16(values: *mut i16, n_values: usize);
    fmi3SetInt16(values: *const i16, n_values: usize);
    fmi3GetUInt16(values: *mut u16, n_values: usize);
    fmi3SetUInt16(values: *const u16, n_values: usize);
    fmi3GetInt64(values: *mut i64, n_values: usize);
    fmi3SetInt64(values: *const i64, n_values: usize);
    fmi3GetUInt64(values: *mut u64, n_values: usize);
    fmi3SetUInt64(values: *const u64, n_values: usize);
    fmi3GetString(values: *mut *const c_char, n_values: usize);
    fmi3SetString(values: *const *const c_char, n_values: usize);
    fmi3GetBinary(sizes: *mut usize, values: *mut *const u8, n_values: usize);
    fmi3SetBinary(sizes: *const usize, values: *const *const u8, n_values: usize);
    fmi3GetClock(values: *mut Fmi3Boolean);
    fmi3SetClock(values: *const Fmi3Boolean);
}

unsupported! { Fmi3Host;
    fmi3EnterEventMode();
    fmi3GetNumberOfVariableDependencies(vr: ValueReference, n: *mut usize);
    fmi3GetVariableDependencies(dependent: ValueReference, a: *mut usize, b: *mut ValueReference, c: *mut usize, d: *mut i32, n: usize);
    fmi3GetFMUState(state: *mut *mut c_void);
    fmi3SetFMUState(state: *mut c_void);
    fmi3FreeFMUState(state: *mut *mut c_void);
    fmi3SerializedFMUStateSize(state: *mut c_void, size: *mut usize);
    fmi3SerializeFMUState(state: *mut c_void, bytes: *mut u8, size: usize);
    fmi3DeserializeFMUState(bytes: *const u8, size: usize, state: *mut *mut c_void);
    fmi3GetDirectionalDerivative(u: *const ValueReference, nu: usize, k: *const ValueReference, nk: usize, seed: *const f64, ns: usize, out: *mut f64, no: usize);
    fmi3GetAdjointDerivative(u: *const ValueReference, nu: usize, k: *const ValueReference, nk: usize, seed: *const f64, ns: usize, out: *mut f64, no: usize);
    fmi3EnterConfigurationMode();
    fmi3ExitConfigurationMode();
    fmi3GetIntervalDecimal(vrs: *const ValueReference, n: usize, intervals: *mut f64, qualifiers: *mut i32);
    fmi3GetIntervalFraction(vrs: *const ValueReference, n: usize, counters: *mut u64, resolutions: *mut u64, qualifiers: *mut i32);
    fmi3GetShiftDecimal(vrs: *const ValueReference, n: usize, shifts: *mut f64);
    fmi3GetShiftFraction(vrs: *const ValueReference, n: usize, counters: *mut u64, resolutions: *mut u64);
    fmi3SetIntervalDecimal(vrs: *const ValueReference, n: usize, intervals: *const f64);
    fmi3SetIntervalFraction(vrs: *const ValueReference, n: usize, counters: *const u64, resolutions: *const u64);
    fmi3SetShiftDecimal(vrs: *const ValueReference, n: usize, shifts: *const f64);
    fmi3SetShiftFraction(vrs: *const ValueReference, n: usize, counters: *const u64, resolutions: *const u64);
    fmi3EvaluateDiscreteStates();
    fmi3UpdateDiscreteStates(a: *mut Fmi3Boolean, b: *mut Fmi3Boolean, c: *mut Fmi3Boolean, d: *mut Fmi3Boolean, e: *mut Fmi3Boolean, f: *mut f64);
    fmi3GetOutputDerivatives(vrs: *const ValueReference, n: usize, orders: *const i32, values: *mut f64, nv: usize);
    // Model exchange and scheduled execution are not provided (the description claims neither);
    // their functions exist because an importer may resolve every fmi3 symbol.
    fmi3EnterContinuousTimeMode();
    fmi3CompletedIntegratorStep(no_set_prior: Fmi3Boolean, enter_event_mode: *mut Fmi3Boolean, terminate: *mut Fmi3Boolean);
    fmi3SetTime(time: f64);
    fmi3SetContinuousStates(states: *const f64, n: usize);
    fmi3GetContinuousStateDerivatives(derivatives: *mut f64, n: usize);
    fmi3GetEventIndicators(indicators: *mut f64, n: usize);
    fmi3GetContinuousStates(states: *mut f64, n: usize);
    fmi3GetNominalsOfContinuousStates(nominals: *mut f64, n: usize);
    fmi3GetNumberOfEventIndicators(n: *mut usize);
    fmi3GetNumberOfContinuousStates(n: *mut usize);
    fmi3ActivateModelPartition(clock: ValueReference, time: f64);
}

#[no_mangle]
pub extern "C" fn fmi3InstantiateScheduledExecution(
    _instance_name: *const c_char,
    _token: *const c_char,
    _resource_path: *const c_char,
    _visible: Fmi3Boolean,
    _logging_on: Fmi3Boolean,
    _environment: *mut c_void,
    _log_message: Option<LogMessage>,
    _clock_update: *mut c_void,
    _lock_preemption: *mut c_void,
    _unlock_preemption: *mut c_void,
) -> *mut c_void {
    std::ptr::null_mut()
}
