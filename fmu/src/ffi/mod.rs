//! What the FMI 3 and FMI 2 C functions share: the entry guard (no panic crosses the C
//! boundary), pointer checks, an instance's allocation, and getting and setting arrays of
//! values with the conversions between the C types and the variables' values.

use std::panic::{catch_unwind, AssertUnwindSafe};

use crate::instance::{FmuError, Instance, Value};
use crate::variables::{Kind, Quantity, ValueReference, Variable};

mod fmi2;
mod fmi3;

/// The get and set functions of types the FMU has no variables of, on the host `$host` (the
/// FMI version's): a value reference is unknown (refused in the log), an empty call is OK.
/// Each takes the instance, the value references and their count, and the arguments listed
/// (the standard's, unused), and returns the status (a C int in both versions).
macro_rules! no_variables_of {
    ($host:ty; $($name:ident ( $($arg:ident : $t:ty),* );)*) => {$(
        #[no_mangle]
        pub unsafe extern "C" fn $name(
            instance: *mut ::std::ffi::c_void,
            vrs: *const $crate::variables::ValueReference,
            n_vrs: usize
            $(, $arg: $t)*
        ) -> i32 {
            $(let _ = $arg;)*
            // SAFETY: the master passes an instance this library made, or null, and `n_vrs`
            // value references (the standard's contract).
            unsafe {
                $crate::ffi::with_host::<$host>(instance, stringify!($name), |_| {
                    $crate::ffi::none_of(vrs, n_vrs)
                })
            }
        }
    )*};
}
pub(crate) use no_variables_of;

/// The functions of capabilities the model description does not claim, on the host `$host`
/// (the FMI version's): each refuses in the log. Each takes the instance and the arguments
/// listed (the standard's, unused), and returns the status (a C int in both versions).
macro_rules! unsupported {
    ($host:ty; $($name:ident ( $($arg:ident : $t:ty),* );)*) => {$(
        #[no_mangle]
        pub unsafe extern "C" fn $name(instance: *mut ::std::ffi::c_void $(, $arg: $t)*) -> i32 {
            $(let _ = $arg;)*
            // SAFETY: the master passes an instance this library made, or null.
            unsafe {
                $crate::ffi::with_host::<$host>(instance, stringify!($name), |_| {
                    Err($crate::instance::FmuError::Unsupported(stringify!($name)))
                })
            }
        }
    )*};
}
pub(crate) use unsupported;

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

/// The pointer the master holds for the host `h` (freed by [`free`]).
pub(crate) fn into_pointer<H>(h: H) -> *mut std::ffi::c_void {
    Box::into_raw(Box::new(h)).cast()
}

/// Frees the host `H` behind `pointer` (nothing for a null pointer); a panic in the drop is
/// caught.
///
/// # Safety
/// `pointer` is null or was returned by [`into_pointer`] of an `H` and not yet freed.
pub(crate) unsafe fn free<H>(pointer: *mut std::ffi::c_void) {
    guard((), || {
        if !pointer.is_null() {
            // SAFETY: the caller's contract: made by `Box::into_raw`, freed once.
            drop(unsafe { Box::from_raw(pointer.cast::<H>()) });
        }
    })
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

/// The body of a typed get function (fmi3GetFloat64, fmi2GetReal, ...): reads the `n_vrs`
/// variables at `vrs` into the `n_values` values at `values`, each converted by `convert`
/// (which refuses another type).
///
/// # Safety
/// As [`slice`] for `vrs` and as [`slice_mut`] for `values`.
pub(crate) unsafe fn get_values<T>(
    instance: &Instance,
    (vrs, n_vrs): (*const ValueReference, usize),
    (values, n_values): (*mut T, usize),
    convert: impl Fn(Value) -> Option<T>,
) -> Result<(), FmuError> {
    // SAFETY: the caller's contract.
    let vrs = unsafe { slice(vrs, n_vrs) }.ok_or_else(null_argument)?;
    // SAFETY: the caller's contract.
    let out = unsafe { slice_mut(values, n_values) }.ok_or_else(null_argument)?;
    if vrs.len() != out.len() {
        return Err(FmuError::ValueCount);
    }
    for (vr, slot) in vrs.iter().zip(out.iter_mut()) {
        *slot = convert(instance.get(*vr)?).ok_or_else(|| wrong_type(*vr))?;
    }
    Ok(())
}

/// The body of a typed set function (fmi3SetFloat64, fmi2SetReal, ...): sets the `n_vrs`
/// variables at `vrs` from the `n_values` values at `values`, each converted by `convert`
/// (given the variable), in order; stops at the first refusal (the values before it are in
/// force).
///
/// # Safety
/// As [`slice`] for `vrs` and `values`.
pub(crate) unsafe fn set_values<T: Copy>(
    instance: &mut Instance,
    (vrs, n_vrs): (*const ValueReference, usize),
    (values, n_values): (*const T, usize),
    convert: impl Fn(T, &Variable) -> Result<Value, FmuError>,
) -> Result<(), FmuError> {
    // SAFETY: the caller's contract.
    let vrs = unsafe { slice(vrs, n_vrs) }.ok_or_else(null_argument)?;
    // SAFETY: the caller's contract.
    let values = unsafe { slice(values, n_values) }.ok_or_else(null_argument)?;
    if vrs.len() != values.len() {
        return Err(FmuError::ValueCount);
    }
    for (vr, value) in vrs.iter().zip(values) {
        let v = variable(*vr)?;
        instance.set(*vr, convert(*value, &v)?)?;
    }
    Ok(())
}

/// A C type that holds the values of one variable type as they are: `f64` those of Float64
/// (FMI 2 Real), `i32` of Int32, `u32` of UInt32.
pub(crate) trait Exact: Copy {
    /// The variable type.
    const KIND: Kind;
    /// The C value of `value`; `None` for a value of another type.
    fn from_value(value: Value) -> Option<Self>;
    /// The value of the C value.
    fn into_value(self) -> Value;
}

/// [`Exact`] for `$t`, the C type of `Kind::$kind` and `Value::$kind`.
macro_rules! exact {
    ($t:ty, $kind:ident) => {
        impl Exact for $t {
            const KIND: Kind = Kind::$kind;

            fn from_value(value: Value) -> Option<Self> {
                match value {
                    Value::$kind(x) => Some(x),
                    _ => None,
                }
            }

            fn into_value(self) -> Value {
                Value::$kind(self)
            }
        }
    };
}

exact!(f64, Float64);
exact!(i32, Int32);
exact!(u32, UInt32);

/// The C value of a variable's `value` of an exact type `T`; `None` for another type.
pub(crate) fn get_exact<T: Exact>(value: Value) -> Option<T> {
    T::from_value(value)
}

/// The value `x` sets variable `v` to; refused unless `v` is of `T`'s type.
pub(crate) fn set_exact<T: Exact>(x: T, v: &Variable) -> Result<Value, FmuError> {
    if v.kind == T::KIND {
        Ok(x.into_value())
    } else {
        Err(wrong_type(v.value_reference))
    }
}

/// A Boolean variable's `value` as a C boolean `T` (FMI 3's byte, FMI 2's int): 1 for true, 0
/// for false; `None` for a value of another type.
pub(crate) fn get_boolean<T: From<bool>>(value: Value) -> Option<T> {
    match value {
        Value::Boolean(x) => Some(T::from(x)),
        _ => None,
    }
}

/// The value the C boolean `x` sets variable `v` to: true unless 0; refused unless `v` is a
/// Boolean.
pub(crate) fn set_boolean<T: Default + PartialEq>(x: T, v: &Variable) -> Result<Value, FmuError> {
    match v.kind {
        Kind::Boolean => Ok(Value::Boolean(x != T::default())),
        _ => Err(wrong_type(v.value_reference)),
    }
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
