//! The node runtime: the damper core behind a CAN interface, a valve actuator and a status pin.
//!
//! The node is driven by two inputs, both of which the board (or the Linux runner) supplies:
//! - [`Node::handle_frame`] for every received frame: a valid Motion frame triggers exactly one
//!   fixed step of the [`DamperCore`] and one Force frame back (the exchange is the step);
//!   parameter requests are applied between two steps and acknowledged; XCP commands go to
//!   the node's XCP slave ([`xcp`]), whose "exchange" DAQ event follows every Force frame and
//!   whose "tick" event follows every tick.
//! - [`Node::tick`] once per exchange period from a timer: the watchdog (no valid Motion for
//!   `watchdog_periods` ticks puts the node in failsafe) and the periodic heartbeat.
//!
//! States: `Init` until the first valid Motion, `Run`, and `Failsafe` after the watchdog
//! expires, left again after `recovery_frames` consecutive valid Motion frames. In `Init` and
//! `Failsafe` the valve actuator is held at [`FAILSAFE_VALVE_OPENING`] (fully open: the
//! lowest hydraulic force, so that a rig that lost its host cannot be driven against a stiff
//! damper) and the status pin is low; in `Run` the pin is high and the duty cycle follows the
//! valve opening.
//!
//! Frame sets: a node speaks the classic set or the FD set ([`NodeConfig::format`], fixed
//! when it starts). On FD it takes MotionFd and answers ForceFd; parameter requests,
//! acknowledges and heartbeats keep their classic payloads and travel as FD frames (the bus
//! port sends every frame in its bus's format). A frame of the other format on one of the
//! node's ids (a classic Motion to an FD node, an FD frame to a classic node) is refused and
//! counted ([`NodeCounters::wrong_format`]). The controller tells the formats apart (the FDF
//! bit): [`Node::handle_frame_as`] takes the format with the frame, [`Node::handle_frame`] and
//! [`Node::poll`] are for classic controllers (the STM32F4 board's bxCAN is classic-only).

mod counters;
mod memory;
mod params;
mod xcp;

use damper_protocol::e2e::E2eCheck;
use damper_protocol::exchange::{AnyForce, AnyMotion, ExchangeFrameError, ForceSignals};
use damper_protocol::fd::any::FrameFormat;
use damper_protocol::fd::force::ForceFd;
use damper_protocol::fd::FdFrameError;
use damper_protocol::frame::force::Force;
use damper_protocol::frame::heartbeat::{Heartbeat, NodeState};
use damper_protocol::frame::param::{ParamRequest, ParsedRequest};
use damper_protocol::{AliveCounter, E2eReceiver, FrameError, FrameId, NodeId};
use embedded_can::{Frame, Id, StandardId};
use embedded_hal::digital::OutputPin;
use embedded_hal::pwm::SetDutyCycle;

pub use self::counters::NodeCounters;
use self::memory::NodeMemory;
pub use self::params::{limits, ParamLimits};
use crate::config::{ConfigError, StrutConfig};
use crate::integrator::{DamperCore, MotionSample, StepInput};
use crate::tuning::ReliefTuning;
use crate::xcp::daq::{EVENT_EXCHANGE, EVENT_TICK};
use crate::xcp::XcpSlave;

/// Valve opening commanded in `Init` and `Failsafe` (1 = fully open).
pub const FAILSAFE_VALVE_OPENING: f32 = 1.0;

/// Largest Motion counter gap accepted as "some lost" rather than a wrong sequence.
pub const MAX_COUNTER_DELTA: u8 = 3;

/// How a node is set up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NodeConfig {
    /// Which strut this node is (0 = front, 1 = rear).
    pub node: NodeId,
    /// Exchange period T [us]: the core's fixed step and the tick period, fixed when the node
    /// starts. Readable as [`ParamId::ExchangePeriodUs`](damper_protocol::frame::param::ParamId),
    /// so that the host can check that it exchanges at the same period.
    pub exchange_period_us: u32,
    /// The strut's force law at power-up.
    pub strut: StrutConfig,
    /// Spring stiffness of this node's axle [N/m], for the tuning-factor parameter.
    pub spring_stiffness_n_per_m: f32,
    /// Design point of the tuning factor.
    pub tuning: ReliefTuning,
    /// Ticks without a valid Motion frame before failsafe.
    pub watchdog_periods: u32,
    /// Consecutive valid Motion frames needed to leave failsafe.
    pub recovery_frames: u32,
    /// Ticks between heartbeats.
    pub heartbeat_period_ticks: u32,
    /// The frame set the node speaks, fixed when it starts.
    pub format: FrameFormat,
}

impl NodeConfig {
    /// The paper's strut for `node` (front: K_s = 19960 N/m, rear: 17550 N/m; tf = 1) at
    /// 1 kHz, with a 10-period watchdog, 3 recovery frames and a 10 Hz heartbeat.
    pub fn paper(node: NodeId) -> Self {
        let spring = if node == NodeId::REAR {
            17550.0
        } else {
            19960.0
        };
        let mut config = Self {
            node,
            exchange_period_us: 1000,
            strut: StrutConfig::sequential(0.0),
            spring_stiffness_n_per_m: spring,
            tuning: ReliefTuning::PAPER,
            watchdog_periods: 10,
            recovery_frames: 3,
            heartbeat_period_ticks: 100,
            format: FrameFormat::Classic,
        };
        config.strut.relief_pressure_pa = config.relief_pressure_pa(1.0);
        config
    }

    /// The integrator's fixed step [s]: the exchange period.
    pub fn step_s(&self) -> f32 {
        // Both operands are exact in f32 (periods below 2^24 us): the quotient is the f32
        // nearest the period, as `Duration::as_secs_f32` gives it.
        self.exchange_period_us as f32 / 1.0e6
    }

    /// The relief pressure (P12)_0 [Pa] that tuning factor `tuning_factor` gives this node's
    /// strut: from its spring, its geometry and its design point ([`ReliefTuning`]). The one
    /// place a node turns tf into a pressure.
    pub fn relief_pressure_pa(&self, tuning_factor: f32) -> f32 {
        self.tuning.relief_pressure_pa(
            tuning_factor,
            self.spring_stiffness_n_per_m,
            &self.strut.geometry,
        )
    }
}

/// What went wrong talking to the peripherals. Bus and PWM errors are reported, never
/// panicked on; the node's state stays consistent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NodeError<C, P, S> {
    /// The CAN controller refused a frame.
    Bus(C),
    /// A transmit found no free mailbox: the frame was dropped (counted).
    TransmitBusy,
    /// The valve actuator refused a duty cycle.
    Valve(P),
    /// The status pin could not be driven.
    StatusPin(S),
}

/// What a received frame led to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FrameOutcome {
    /// A Motion frame was answered with this Force frame.
    Answered(Force),
    /// A MotionFd frame was answered with this ForceFd frame (an FD node).
    AnsweredFd(ForceFd),
    /// A parameter request was served (accepted or rejected).
    Parameter,
    /// An XCP command went to the node's XCP handler (answered or not).
    Xcp,
    /// The frame was dropped, with the reason.
    Dropped(DropReason),
    /// Not addressed to this node (another node's or a foreign id): ignored.
    NotForUs,
}

/// Why a received frame for this node was not used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DropReason {
    /// Wrong length, CRC or counter range.
    Corrupt(FrameError),
    /// An FD frame with the wrong length, CRC or reserved flags.
    CorruptFd(FdFrameError),
    /// A frame of the other format (classic to an FD node, FD to a classic node).
    WrongFormat,
    /// The same counter again.
    Repeated,
    /// The counter jumped too far; the next frame starts a new sequence.
    WrongSequence,
}

impl From<ExchangeFrameError> for DropReason {
    fn from(err: ExchangeFrameError) -> Self {
        match err {
            ExchangeFrameError::Classic(err) => Self::Corrupt(err),
            ExchangeFrameError::Fd(err) => Self::CorruptFd(err),
        }
    }
}

/// The node: core, bus, valve actuator, status pin and XCP slave.
#[derive(Debug)]
pub struct Node<C, P, S>
where
    C: embedded_can::nb::Can,
{
    config: NodeConfig,
    core: DamperCore,
    bus: C,
    valve: P,
    status_pin: S,
    state: NodeState,
    motion_check: E2eReceiver,
    ticks_since_motion: u32,
    good_streak: u32,
    ticks_since_heartbeat: u32,
    heartbeat_counter: AliveCounter,
    ack_counter: AliveCounter,
    counters: NodeCounters,
    xcp: XcpSlave,
}

type Result<T, C, P, S> = core::result::Result<
    T,
    NodeError<
        <C as embedded_can::nb::Can>::Error,
        <P as embedded_hal::pwm::ErrorType>::Error,
        <S as embedded_hal::digital::ErrorType>::Error,
    >,
>;

impl<C, P, S> Node<C, P, S>
where
    C: embedded_can::nb::Can,
    P: SetDutyCycle,
    S: OutputPin,
{
    /// A node in `Init`, valve in its failsafe state, its XCP slave disconnected. Rejects an
    /// invalid configuration.
    pub fn new(
        config: NodeConfig,
        bus: C,
        valve: P,
        status_pin: S,
    ) -> core::result::Result<Self, ConfigError> {
        let core = DamperCore::new(&config.strut, config.step_s())?;
        Ok(Self {
            config,
            core,
            bus,
            valve,
            status_pin,
            state: NodeState::Init,
            motion_check: E2eReceiver::for_format(config.format, MAX_COUNTER_DELTA),
            ticks_since_motion: 0,
            good_streak: 0,
            ticks_since_heartbeat: 0,
            heartbeat_counter: AliveCounter::default(),
            ack_counter: AliveCounter::default(),
            counters: NodeCounters::default(),
            xcp: xcp::slave_for(&config),
        })
    }

    /// The node's fields other than the bus, the actuators and the XCP slave, borrowed as one
    /// view, beside the slave and the bus.
    fn parts(&mut self) -> (NodeMemory<'_>, &mut XcpSlave, &mut C) {
        let memory = NodeMemory {
            config: &mut self.config,
            core: &mut self.core,
            motion_check: &mut self.motion_check,
            state: self.state,
            counters: &mut self.counters,
        };
        (memory, &mut self.xcp, &mut self.bus)
    }

    /// Drives the valve and the status pin to the state's outputs. Call once after `new`.
    pub fn start(&mut self) -> Result<(), C, P, S> {
        self.apply_outputs(FAILSAFE_VALVE_OPENING)
    }

    /// State of the node.
    pub fn state(&self) -> NodeState {
        self.state
    }

    /// The damper core (for read-back and tests).
    pub fn core(&self) -> &DamperCore {
        &self.core
    }

    /// Fault and traffic counters.
    pub fn counters(&self) -> &NodeCounters {
        &self.counters
    }

    /// The node's configuration as currently in force.
    pub fn config(&self) -> &NodeConfig {
        &self.config
    }

    /// The bus, e.g. to inspect a mock in tests.
    pub fn bus(&mut self) -> &mut C {
        &mut self.bus
    }

    /// The valve actuator.
    pub fn valve(&self) -> &P {
        &self.valve
    }

    /// Handles one received classic frame (from a classic controller).
    pub fn handle_frame(&mut self, frame: &C::Frame) -> Result<FrameOutcome, C, P, S> {
        self.handle_frame_as(frame, FrameFormat::Classic)
    }

    /// Handles one received frame of `format` (as an FD-capable controller reports it). A
    /// frame on one of this node's ids in the format the node does not speak is refused.
    pub fn handle_frame_as(
        &mut self,
        frame: &C::Frame,
        format: FrameFormat,
    ) -> Result<FrameOutcome, C, P, S> {
        let Some(id) = standard_id(frame).and_then(FrameId::from_raw) else {
            self.counters.foreign_frames = self.counters.foreign_frames.saturating_add(1);
            return Ok(FrameOutcome::NotForUs);
        };
        let me = self.config.node;
        let ours = matches!(id,
            FrameId::Motion(n) | FrameId::ParamRequest(n) | FrameId::XcpCommand(n) if n == me);
        if ours && format != self.config.format {
            self.counters.wrong_format = self.counters.wrong_format.saturating_add(1);
            return Ok(FrameOutcome::Dropped(DropReason::WrongFormat));
        }
        match id {
            FrameId::Motion(n) if n == me => self.handle_motion(frame.data()),
            FrameId::ParamRequest(n) if n == me => self.handle_param(frame.data()),
            FrameId::XcpCommand(n) if n == me => {
                self.handle_xcp_command(frame.data());
                Ok(FrameOutcome::Xcp)
            }
            _ => {
                self.counters.foreign_frames = self.counters.foreign_frames.saturating_add(1);
                Ok(FrameOutcome::NotForUs)
            }
        }
    }

    /// Receives and handles every frame waiting in the controller; returns how many.
    pub fn poll(&mut self) -> Result<usize, C, P, S> {
        let mut handled: usize = 0;
        loop {
            match self.bus.receive() {
                Ok(frame) => {
                    self.handle_frame(&frame)?;
                    handled = handled.saturating_add(1);
                }
                Err(nb::Error::WouldBlock) => return Ok(handled),
                Err(nb::Error::Other(e)) => return Err(NodeError::Bus(e)),
            }
        }
    }

    /// One exchange period elapsed: watchdog and heartbeat.
    pub fn tick(&mut self) -> Result<(), C, P, S> {
        self.ticks_since_motion = self.ticks_since_motion.saturating_add(1);
        if self.state == NodeState::Run && self.ticks_since_motion > self.config.watchdog_periods {
            self.state = NodeState::Failsafe;
            self.good_streak = 0;
            self.counters.watchdog_trips = self.counters.watchdog_trips.saturating_add(1);
            self.motion_check.reset();
            self.apply_outputs(FAILSAFE_VALVE_OPENING)?;
        }
        self.ticks_since_heartbeat = self.ticks_since_heartbeat.saturating_add(1);
        if self.ticks_since_heartbeat >= self.config.heartbeat_period_ticks {
            self.ticks_since_heartbeat = 0;
            self.send_heartbeat()?;
        }
        self.raise_xcp_event(EVENT_TICK);
        Ok(())
    }

    /// Sends a heartbeat now.
    pub fn send_heartbeat(&mut self) -> Result<(), C, P, S> {
        let heartbeat = Heartbeat {
            counter: self.heartbeat_counter,
            state: self.state,
            faults: self.counters.heartbeat(),
        };
        self.heartbeat_counter = self.heartbeat_counter.next();
        let bytes = heartbeat.emit(self.config.node);
        self.transmit(FrameId::Heartbeat(self.config.node), &bytes)
    }

    /// A Motion of the node's frame set: checked, stepped, answered with a Force of the same set.
    fn handle_motion(&mut self, payload: &[u8]) -> Result<FrameOutcome, C, P, S> {
        let motion = match AnyMotion::parse(self.config.format, self.config.node, payload) {
            Ok(motion) => motion,
            Err(err) => {
                self.counters.corrupt = self.counters.corrupt.saturating_add(1);
                return Ok(FrameOutcome::Dropped(DropReason::from(err)));
            }
        };
        let check = self.motion_check.check(motion.counter());
        if let Some(dropped) = self.count_check(check) {
            return Ok(FrameOutcome::Dropped(dropped));
        }
        let step = self.step_on_motion(motion.signals())?;
        let (payload, sent) = motion
            .answer(&self.force_signals(&step))
            .emit(self.config.node);
        self.transmit(FrameId::Force(self.config.node), payload.as_bytes())?;
        self.counters.answered = self.counters.answered.saturating_add(1);
        self.raise_xcp_event(EVENT_EXCHANGE);
        Ok(match sent {
            AnyForce::Classic(force) => FrameOutcome::Answered(force),
            AnyForce::Fd(force) => FrameOutcome::AnsweredFd(force),
        })
    }

    /// What the Force of a step says (the cap and the opening go out on FD only).
    fn force_signals(&self, step: &MotionStep) -> ForceSignals {
        let strut = self.core.strut();
        // The cap the host clamps to, as the host computes it from its own copy of the strut
        // on the classic bus: none where the valve lags (its force is already the valve's).
        let force_cap_n = if strut.config().valve.time_constant_s > 0.0 {
            f32::INFINITY
        } else {
            strut.orifice_force_limit_n(step.output.status.relief_open || step.failsafe)
        };
        ForceSignals {
            force_n: step.output.force_n,
            slope_n_s_per_m: step.output.slope_n_s_per_m,
            gas_force_n: step.output.gas_force_n,
            valve_opening: step.opening,
            force_cap_n: Some(force_cap_n),
            relief_open: step.output.status.relief_open,
            failsafe: step.failsafe,
            fault: step.fault,
        }
    }

    /// Counts a Motion's E2E check; the reason it is dropped, if it is.
    fn count_check(&mut self, check: E2eCheck) -> Option<DropReason> {
        match check {
            E2eCheck::Ok => None,
            E2eCheck::OkSomeLost { lost } => {
                self.counters.lost = self.counters.lost.saturating_add(u32::from(lost));
                None
            }
            E2eCheck::Repeated => {
                self.counters.repeated = self.counters.repeated.saturating_add(1);
                Some(DropReason::Repeated)
            }
            E2eCheck::WrongSequence => {
                self.counters.wrong_sequence = self.counters.wrong_sequence.saturating_add(1);
                Some(DropReason::WrongSequence)
            }
            E2eCheck::NoNewData | E2eCheck::Error => {
                self.counters.corrupt = self.counters.corrupt.saturating_add(1);
                Some(DropReason::Repeated)
            }
        }
    }

    /// One step of the core on a valid Motion (either set), the actuator driven to its result.
    fn step_on_motion(
        &mut self,
        (relative_velocity_m_s, relative_displacement_m, invalid): (f32, f32, bool),
    ) -> Result<MotionStep, C, P, S> {
        self.ticks_since_motion = 0;
        self.update_state_on_valid_motion();
        let sample = (!invalid).then_some(MotionSample {
            relative_velocity_m_s,
            relative_displacement_m: Some(relative_displacement_m),
        });
        if invalid {
            self.counters.invalid_samples = self.counters.invalid_samples.saturating_add(1);
        }
        let (mut output, input) = self.core.step(sample);
        let failsafe = self.state != NodeState::Run;
        if failsafe {
            // The actuator holds the valve open: report the force of that valve state.
            let (z, dz) = (
                self.core.relative_displacement_m(),
                self.core.relative_velocity_m_s(),
            );
            output = self
                .core
                .strut()
                .evaluate(z, dz, FAILSAFE_VALVE_OPENING, true);
        }
        let opening = if failsafe {
            FAILSAFE_VALVE_OPENING
        } else {
            self.core.valve().opening()
        };
        self.apply_outputs(opening)?;
        Ok(MotionStep {
            output,
            failsafe,
            fault: output.status.bottomed_out || input == StepInput::Held,
            opening,
        })
    }

    fn update_state_on_valid_motion(&mut self) {
        match self.state {
            NodeState::Init => self.state = NodeState::Run,
            NodeState::Failsafe => {
                self.good_streak = self.good_streak.saturating_add(1);
                if self.good_streak >= self.config.recovery_frames {
                    self.state = NodeState::Run;
                    self.good_streak = 0;
                }
            }
            NodeState::Run => {}
        }
    }

    fn handle_param(&mut self, payload: &[u8]) -> Result<FrameOutcome, C, P, S> {
        let parsed = match ParamRequest::parse(self.config.node, payload) {
            Ok(parsed) => parsed,
            Err(err) => {
                self.counters.corrupt_params = self.counters.corrupt_params.saturating_add(1);
                return Ok(FrameOutcome::Dropped(DropReason::Corrupt(err)));
            }
        };
        let ack = match parsed {
            ParsedRequest::Request(request) => params::serve(&mut self.parts().0, &request),
            ParsedRequest::Undefined {
                param_code,
                sequence,
                reason,
                ..
            } => params::reject_undefined(param_code, sequence, reason),
        };
        if ack.result.is_err() {
            self.counters.rejected_params = self.counters.rejected_params.saturating_add(1);
        }
        let ack = damper_protocol::frame::param::ParamAck {
            counter: self.ack_counter,
            ..ack
        };
        self.ack_counter = self.ack_counter.next();
        let bytes = ack.emit(self.config.node);
        self.transmit(FrameId::ParamAck(self.config.node), &bytes)?;
        Ok(FrameOutcome::Parameter)
    }

    fn apply_outputs(&mut self, valve_opening: f32) -> Result<(), C, P, S> {
        let permille = (valve_opening.clamp(0.0, 1.0) * 1000.0 + 0.5) as u16;
        self.valve
            .set_duty_cycle_fraction(permille, 1000)
            .map_err(NodeError::Valve)?;
        let result = if self.state == NodeState::Run {
            self.status_pin.set_high()
        } else {
            self.status_pin.set_low()
        };
        result.map_err(NodeError::StatusPin)
    }

    fn transmit(&mut self, id: FrameId, bytes: &[u8]) -> Result<(), C, P, S> {
        let refused = match send_frame(&mut self.bus, id, bytes) {
            Ok(()) => return Ok(()),
            Err(refused) => refused,
        };
        if refused.counts_as_transmit_dropped() {
            self.counters.transmit_dropped = self.counters.transmit_dropped.saturating_add(1);
        }
        match refused {
            // Unreachable with the protocol's ids (all < 0x800) and 8 bytes, and for an FD
            // node's frame type with its FD lengths; counted anyway (a classic-only frame
            // type cannot carry a ForceFd).
            Refused::NoFrame => Ok(()),
            Refused::Busy => Err(NodeError::TransmitBusy),
            Refused::Bus(e) => Err(NodeError::Bus(e)),
        }
    }
}

/// Why a frame did not go out.
#[derive(Debug, Clone, Copy)]
enum Refused<E> {
    /// The bus's frame type cannot carry the id or that many bytes.
    NoFrame,
    /// No room in the controller: the frame was dropped.
    Busy,
    /// The controller failed.
    Bus(E),
}

impl<E> Refused<E> {
    /// Whether the refusal counts in [`NodeCounters::transmit_dropped`].
    fn counts_as_transmit_dropped(&self) -> bool {
        matches!(self, Self::NoFrame | Self::Busy)
    }
}

/// Sends `bytes` on `id` without waiting: a full controller refuses the frame.
fn send_frame<C: embedded_can::nb::Can>(
    bus: &mut C,
    id: FrameId,
    bytes: &[u8],
) -> core::result::Result<(), Refused<C::Error>> {
    let frame = StandardId::new(id.raw()).and_then(|sid| C::Frame::new(sid, bytes));
    let frame = frame.ok_or(Refused::NoFrame)?;
    match bus.transmit(&frame) {
        Ok(_) => Ok(()),
        Err(nb::Error::WouldBlock) => Err(Refused::Busy),
        Err(nb::Error::Other(e)) => Err(Refused::Bus(e)),
    }
}

/// What one step on a valid Motion gave.
#[derive(Debug, Clone, Copy)]
struct MotionStep {
    output: crate::strut::StrutOutput,
    failsafe: bool,
    fault: bool,
    opening: f32,
}

fn standard_id<F: Frame>(frame: &F) -> Option<u16> {
    match frame.id() {
        Id::Standard(id) if !frame.is_remote_frame() => Some(id.as_raw()),
        _ => None,
    }
}
