//! What the FMI 3 and FMI 2 C functions share: the entry guard (no panic crosses the C
//! boundary), pointer checks, and getting and setting arrays of values.

use std::panic::{catch_unwind, AssertUnwindSafe};

use crate::instance::{FmuError, Instance, Value};
use crate::variables::{Quantity, ValueReference, Variable};

mod fmi2;
mod fmi3;

/// The status codes, the same numbers in FMI 2 and FMI 3.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(i32)]
pub(crate) enum Status {
    Ok = 0,
    Error = 3,
    Fatal = 4,
}

/// An instance with the master's logger.
pub(crate) trait Host {
    /// The instance.
    fn instance(&mut self) -> &mut Instance;
    /// Logs `message` with `status` through the master's callback.
    fn log(&self, status: Status, message: &str);

    /// The status of `result`, an error logged with its reason.
    fn report(&self, call: &str, result: Result<(), FmuError>) -> Status {
        match result {
            Ok(()) => Status::Ok,
            Err(err) => {
                self.log(Status::Error, &format!("{call}: {err}"));
                Status::Error
            }
        }
    }
}

/// Runs an entry point's body; a panic (there is no panicking path in the crate's code, but a
/// bug must not unwind into the master) becomes `fallback`.
pub(crate) fn guard<T>(fallback: T, body: impl FnOnce() -> T) -> T {
    catch_unwind(AssertUnwindSafe(body)).unwrap_or(fallback)
}

/// The host behind an instance pointer, or `None` for a null pointer.
///
/// # Safety
/// `pointer` is null or was returned by this library's instantiate and not yet freed.
pub(crate) unsafe fn host<'a, H>(pointer: *mut std::ffi::c_void) -> Option<&'a mut H> {
    // SAFETY: the caller's contract: a pointer from `Box::into_raw` of an `H`, or null.
    unsafe { pointer.cast::<H>().as_mut() }
}

/// The `n` elements at `pointer` (none if `n` is 0); `None` for a null pointer with `n` > 0.
///
/// # Safety
/// A non-null `pointer` points to `n` readable elements.
pub(crate) unsafe fn slice<'a, T>(pointer: *const T, n: usize) -> Option<&'a [T]> {
    if n == 0 {
        return Some(&[]);
    }
    if pointer.is_null() {
        return None;
    }
    // SAFETY: the caller's contract.
    Some(unsafe { std::slice::from_raw_parts(pointer, n) })
}

/// As [`slice`], writable.
///
/// # Safety
/// A non-null `pointer` points to `n` writable elements.
pub(crate) unsafe fn slice_mut<'a, T>(pointer: *mut T, n: usize) -> Option<&'a mut [T]> {
    if n == 0 {
        return Some(&mut []);
    }
    if pointer.is_null() {
        return None;
    }
    // SAFETY: the caller's contract.
    Some(unsafe { std::slice::from_raw_parts_mut(pointer, n) })
}

/// The variable of `vr`.
pub(crate) fn variable(vr: ValueReference) -> Result<Variable, FmuError> {
    Quantity::of(vr)
        .map(Quantity::variable)
        .ok_or(FmuError::UnknownReference(vr))
}

/// The wrong-type error of `vr`.
pub(crate) fn wrong_type(vr: ValueReference) -> FmuError {
    match variable(vr) {
        Ok(v) => FmuError::WrongType {
            name: v.name,
            kind: v.kind,
        },
        Err(err) => err,
    }
}

/// Reads each of `vrs` into `out`, converted by `convert` (which refuses another type).
pub(crate) fn get_values<T>(
    instance: &Instance,
    vrs: &[ValueReference],
    out: &mut [T],
    convert: impl Fn(Value) -> Option<T>,
) -> Result<(), FmuError> {
    if vrs.len() != out.len() {
        return Err(FmuError::ValueCount);
    }
    for (vr, slot) in vrs.iter().zip(out.iter_mut()) {
        *slot = convert(instance.get(*vr)?).ok_or_else(|| wrong_type(*vr))?;
    }
    Ok(())
}

/// Sets each of `vrs` from `values`, converted by `convert` (given the variable), in order;
/// stops at the first refusal (the values before it are in force).
pub(crate) fn set_values<T: Copy>(
    instance: &mut Instance,
    vrs: &[ValueReference],
    values: &[T],
    convert: impl Fn(T, &Variable) -> Result<Value, FmuError>,
) -> Result<(), FmuError> {
    if vrs.len() != values.len() {
        return Err(FmuError::ValueCount);
    }
    for (vr, value) in vrs.iter().zip(values) {
        let v = variable(*vr)?;
        instance.set(*vr, convert(*value, &v)?)?;
    }
    Ok(())
}

/// Runs an entry point's `body` on the host `H` behind `pointer`: Error for a null pointer,
/// the refusal logged, Fatal on a panic.
///
/// # Safety
/// As [`host`].
pub(crate) unsafe fn with_host<H: Host>(
    pointer: *mut std::ffi::c_void,
    call: &str,
    body: impl FnOnce(&mut Instance) -> Result<(), FmuError>,
) -> i32 {
    guard(Status::Fatal as i32, || {
        // SAFETY: the caller's contract.
        let Some(h) = (unsafe { host::<H>(pointer) }) else {
            return Status::Error as i32;
        };
        let result = body(h.instance());
        h.report(call, result) as i32
    })
}

/// Refuses the first of the `n` value references at `vrs`, if any: for a type the FMU has no
/// variables of.
///
/// # Safety
/// As [`slice`].
pub(crate) unsafe fn none_of(vrs: *const ValueReference, n: usize) -> Result<(), FmuError> {
    // SAFETY: the caller's contract.
    let vrs = unsafe { slice(vrs, n) }.ok_or_else(null_argument)?;
    match vrs.first() {
        None => Ok(()),
        Some(vr) => Err(match variable(*vr) {
            Ok(_) => wrong_type(*vr),
            Err(err) => err,
        }),
    }
}

/// The null-pointer error of a call.
pub(crate) fn null_argument() -> FmuError {
    FmuError::NullArgument
}
