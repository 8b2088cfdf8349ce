//! How the plant reaches its dampers: one exchange per period, whatever carries it.
//!
//! At exchange step k the plant sends each strut's relative motion (Z_k, dZ_k) and gets back
//! the strut force F_k and its slope dF/d(dZ). Within the period the plant applies the
//! linearised force `F_k + slope_k (dZ(t) - dZ_k)` ([`StrutForce::at`]): the quadratic
//! orifice is stiff, and a force held constant over a 1 ms period goes unstable on a 36 kg
//! wheel at a few m/s (docs/design.md §4). The same plant code runs against the in-process
//! cores ([`DirectLink`]) and, through the codec, against nodes on a bus.

pub mod bus;
pub mod continuous;
pub mod direct;
pub mod integrator;

use damper_firmware::StrutStatus;

pub use crate::model::StrutMotion;
pub use direct::{DirectLink, LinearDamperLink};

/// A strut's answer to one exchange.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StrutForce {
    /// Strut force F_D at the exchange instant [N] (the f32 value the node computed).
    pub force_n: f64,
    /// dF_D/d(dZ) at that point [N s/m].
    pub slope_n_s_per_m: f64,
    /// Gas-column part of `force_n` [N].
    pub gas_force_n: f64,
    /// Largest |orifice force| within the step [N] (`f64::INFINITY`: no cap).
    pub orifice_force_limit_n: f64,
    /// The relative velocity the node evaluated the force at [m/s] (after any quantisation on
    /// the way), the point of the linearisation.
    pub linearised_at_m_s: f64,
    /// Valve and bottoming flags.
    pub status: StrutStatus,
}

impl StrutForce {
    /// The linearised strut force at relative velocity `relative_velocity_m_s` [N]:
    /// `F_k + slope (dZ - dZ_k)`, with the orifice part clamped to the relief cap, so that
    /// the sampled force never passes it (the gas part is held over the step).
    #[inline]
    pub fn at(&self, relative_velocity_m_s: f64) -> f64 {
        let delta = self.slope_n_s_per_m * (relative_velocity_m_s - self.linearised_at_m_s);
        let limit = self.orifice_force_limit_n;
        let orifice = (self.force_n - self.gas_force_n + delta).clamp(-limit, limit);
        self.gas_force_n + orifice
    }
}

/// Why an exchange failed.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The transport failed (bus error, bad frame) with a reason.
    #[error("damper link: {0}")]
    Transport(String),
    /// The real-time deadline clock refused a call.
    #[error("damper link: {call}: {source}")]
    Clock {
        /// What was called (`CLOCK_MONOTONIC`, `clock_nanosleep`).
        call: &'static str,
        /// The system's answer.
        source: std::io::Error,
    },
    /// A node's Force frames stopped coming: more steps in a row than may be held.
    #[error(
        "damper link: node {node}: {missing} ({in_a_row} in a row; {used} Force frames used so far, \
         {stale} stale, {corrupt} corrupt)"
    )]
    ForceMissing {
        /// Node id.
        node: u8,
        /// How the last one failed to come.
        missing: MissingForce,
        /// Steps in a row without it.
        in_a_row: u32,
        /// Force frames used in the run so far.
        used: u64,
        /// Force frames discarded as stale so far.
        stale: u64,
        /// Corrupt frames so far.
        corrupt: u64,
    },
    /// A SocketCAN interface could not be opened.
    #[error(
        "damper link: cannot open CAN interface {interface}: {source} ({})",
        bring_up_hint(interface)
    )]
    Open {
        /// The interface.
        interface: String,
        /// What the kernel said.
        source: std::io::Error,
    },
    /// An FD run on an interface that carries classic frames only.
    #[error(
        "damper link: {interface} carries classic CAN frames only (MTU {mtu}); the FD frame set \
         needs MTU 72: ip link set {interface} down && ip link set {interface} mtu 72 && ip link \
         set {interface} up"
    )]
    NotFd {
        /// The interface.
        interface: String,
        /// Its MTU (16 for classic CAN, 72 for CAN FD).
        mtu: u32,
    },
    /// An open interface could not be set up (its read timeout).
    #[error("damper link: {interface}: {source}")]
    Setup {
        /// The interface.
        interface: String,
        /// What the kernel said.
        source: std::io::Error,
    },
    /// A frame could not be sent.
    #[error("damper link: {interface}: send: {source}")]
    Send {
        /// The interface.
        interface: String,
        /// What the kernel said.
        source: std::io::Error,
    },
    /// A receiver or logger thread could not be started.
    #[error("damper link: cannot start a thread: {0}")]
    Thread(#[source] std::io::Error),
    /// The candump log could not be created.
    #[error("damper link: cannot write {}: {source}", path.display())]
    Log {
        /// The log file.
        path: std::path::PathBuf,
        /// What failed.
        source: std::io::Error,
    },
    /// The receiver thread stopped; the reason it reported, if any.
    #[error("damper link: {interface}: receiver stopped: {reason}")]
    ReceiverStopped {
        /// The interface.
        interface: String,
        /// What the thread reported (may be empty).
        reason: String,
    },
    /// A frame does not fit a classic CAN data frame.
    #[error("damper link: {0}")]
    NotACanFrame(&'static str),
}

/// How to bring `interface` up: a virtual one is created, a real adapter is given its bit
/// rate (docs/rig.md).
fn bring_up_hint(interface: &str) -> String {
    if interface.starts_with("vcan") {
        format!(
            "does it exist and is it up? ip link add dev {interface} type vcan && ip link set up \
             {interface}"
        )
    } else {
        format!(
            "is the adapter plugged in, its driver loaded (ip -details link show {interface}) and \
             the interface up at the bus's bit rate? ip link set {interface} up type can bitrate \
             1000000 (CAN FD: add dbitrate 5000000 fd on); see docs/rig.md"
        )
    }
}

/// How a node's Force frame for an exchange failed to come.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MissingForce {
    /// Lockstep: none arrived within the timeout.
    NotWithin {
        /// Exchange step.
        step: u64,
        /// The timeout [ms].
        timeout_ms: u128,
    },
    /// Real time: it was not in by the late threshold.
    Late {
        /// Exchange step.
        step: u64,
    },
}

impl std::fmt::Display for MissingForce {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NotWithin { step, timeout_ms } => write!(
                f,
                "no Force frame for exchange {step} within {timeout_ms} ms"
            ),
            Self::Late { step } => write!(f, "Force frame for exchange {step} late"),
        }
    }
}

/// Something that answers exchanges for `S` struts.
pub trait DamperLink<const S: usize> {
    /// Exchange step `step`: sends the struts' motions, returns their forces.
    fn exchange(
        &mut self,
        step: u64,
        motions: &[StrutMotion; S],
    ) -> Result<[StrutForce; S], LinkError>;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_real_interface_is_told_how_to_bring_an_adapter_up_not_to_make_a_vcan() {
        let open = |interface: &str| {
            LinkError::Open {
                interface: interface.into(),
                source: std::io::Error::from_raw_os_error(19),
            }
            .to_string()
        };
        let can0 = open("can0");
        assert!(
            can0.contains("ip link set can0 up type can bitrate 1000000"),
            "{can0}"
        );
        assert!(
            can0.contains("docs/rig.md") && !can0.contains("vcan"),
            "{can0}"
        );
        let vcan1 = open("vcan1");
        assert!(vcan1.contains("ip link add dev vcan1 type vcan"), "{vcan1}");
    }
}
