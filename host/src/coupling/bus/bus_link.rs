//! The damper link over a bus: each exchange sends one Motion frame per node and waits for
//! the Force frames that echo its counter. The same code runs on SocketCAN and on the
//! in-process loopback test double, so their results are bit-identical in lockstep.
//!
//! Pacing:
//! - lockstep: the next exchange starts only when every Force of this one has arrived; a
//!   node silent for the timeout ends the run with an error naming it, unless
//!   `max_held_steps` allows holding its previous force for that many steps in a row;
//! - real time: exchange k starts at the absolute deadline t0 + k T (`CLOCK_MONOTONIC`,
//!   `clock_nanosleep` with `TIMER_ABSTIME`: a late wake-up does not shift later ones); a
//!   Force not in by t0 + k T + 0.8 T is *late*: the host holds that strut's previous force
//!   (linearised about its own point) for this step, counts it, and discards the frame when
//!   it turns up; more than `max_held_steps` late steps in a row end the run with an error.
//!
//! The frame set is the transport's ([`Transport::format`]): on the classic set Motion and
//! Force with their scaled integers and 4-bit counters, on the FD set MotionFd and ForceFd
//! with f32 signals and 8-bit counters, the force clamped to the cap the node sends.

use std::time::{Duration, Instant};

use damper_firmware::{DamperMode, Strut, StrutConfig, StrutStatus};
use damper_protocol::exchange::{counter_of_step, AnyForce, AnyMotion};
use damper_protocol::frame::heartbeat::Heartbeat;
use damper_protocol::frame::param::{ParamAck, ParamId, ParamValue};
use damper_protocol::{FrameId, NodeId};
use damper_realtime::DeadlineClock;

use super::latency::LatencyHistogram;
use super::param_client::ParamClient;
use super::{BusFrame, FrameFormat, Transport};
use crate::coupling::{DamperLink, LinkError, MissingForce, StrutForce, StrutMotion};

/// How exchanges are paced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pacing {
    /// Wait for every answer; deterministic.
    Lockstep {
        /// Longest wait for a node's Force frame.
        timeout: Duration,
        /// Consecutive missing Force frames per strut replaced by the previous force before
        /// the run is aborted (0: abort at the first).
        max_held_steps: u32,
    },
    /// Absolute deadlines every `period`.
    RealTime {
        /// Exchange period.
        period: Duration,
        /// Consecutive late steps tolerated per strut before the run is aborted.
        max_held_steps: u32,
    },
}

/// Share of the period a Force frame may take before it counts as late.
pub const LATE_AFTER_PERIOD_FRACTION: f64 = 0.8;

/// Counts and timings of a run's exchanges (in a run's metrics.json under the names given).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct ExchangeStats {
    /// Exchanges made.
    pub exchanges: u64,
    /// Motion frames sent.
    pub motions_sent: u64,
    /// Force frames used (on time, right counter).
    pub forces_used: u64,
    /// Steps for which a strut's Force was late and its previous force was held.
    #[serde(rename = "late_held")]
    pub late: u64,
    /// Force frames that arrived after their step (discarded).
    pub stale_discarded: u64,
    /// Frames on our ids that failed to parse (E2E, length).
    pub corrupt: u64,
    /// Real-time exchanges that started after their deadline (the host itself was late).
    pub deadline_misses: u64,
    /// Response latency of every used Force frame (send of Motion to arrival of Force).
    #[serde(rename = "latency_histogram")]
    pub latency: LatencyHistogram,
    /// Real time: how late the host woke for each exchange (actual start minus its absolute
    /// deadline t0 + k T), cyclictest's figure.
    #[serde(rename = "wakeup_lateness_histogram")]
    pub wakeup_lateness: LatencyHistogram,
    /// Parameter acknowledges seen during the run (live tuning by another client).
    #[serde(rename = "live_parameter_acks")]
    pub live_acks: u64,
    /// Valid heartbeats received.
    pub heartbeats: u64,
    /// Motion frames the transport refused (e.g. the interface was down); the step then
    /// counts as late for that strut if holding is allowed, else the run stops.
    pub send_errors: u64,
}

impl ExchangeStats {
    /// p-th percentile of the latencies [us] (0 <= p <= 100), if any were measured; the
    /// 100th is the exact maximum.
    pub fn latency_percentile_us(&self, p: f64) -> Option<u32> {
        self.latency.percentile_us(p)
    }
}

/// Exchanges through a [`Transport`] with one node per strut.
#[derive(Debug)]
pub struct BusLink<T, const S: usize> {
    transport: T,
    format: FrameFormat,
    nodes: [NodeId; S],
    struts: [Strut; S],
    pacing: Pacing,
    clock: Option<DeadlineClock>,
    last: [Option<StrutForce>; S],
    held_in_a_row: [u32; S],
    /// Struts whose relief pressure another client changed (through the tuning factor): read
    /// back from the node after the exchange.
    relief_changed: [bool; S],
    params: ParamClient,
    stats: ExchangeStats,
}

impl<T: Transport, const S: usize> BusLink<T, S> {
    /// A link to `nodes`, which run `struts` (as configured beforehand, see
    /// [`ParamClient::configure_strut`]). It follows parameter changes other clients make
    /// during the run; a new tuning factor it does not turn into a pressure itself: it reads
    /// the relief pressure the node derived.
    pub fn new(
        transport: T,
        nodes: [NodeId; S],
        struts: [StrutConfig; S],
        pacing: Pacing,
    ) -> Result<Self, damper_firmware::ConfigError> {
        let mut built = [Strut::new(&StrutConfig::constant_orifice())?; S];
        for (slot, config) in built.iter_mut().zip(&struts) {
            *slot = Strut::new(config)?;
        }
        let ack_timeout = match pacing {
            Pacing::Lockstep { timeout, .. } => timeout,
            Pacing::RealTime { period, .. } => period,
        };
        Ok(Self {
            format: transport.format(),
            transport,
            nodes,
            struts: built,
            pacing,
            clock: None,
            last: [None; S],
            held_in_a_row: [0; S],
            relief_changed: [false; S],
            params: ParamClient::new(ack_timeout),
            stats: ExchangeStats::default(),
        })
    }

    /// Counts and timings so far.
    pub fn stats(&self) -> &ExchangeStats {
        &self.stats
    }

    /// Ends the link, handing back the transport.
    pub fn into_transport(self) -> T {
        self.transport
    }

    fn index_of(&self, node: NodeId) -> Option<usize> {
        self.nodes.iter().position(|n| *n == node)
    }

    fn max_held_steps(&self) -> u32 {
        match self.pacing {
            Pacing::Lockstep { max_held_steps, .. } | Pacing::RealTime { max_held_steps, .. } => {
                max_held_steps
            }
        }
    }

    /// Follows an accepted parameter change seen on the bus.
    fn follow_ack(&mut self, index: usize, ack: &ParamAck) {
        if ack.result.is_err() {
            return;
        }
        self.stats.live_acks += 1;
        let mut config = *self.struts[index].config();
        let value = ack.value.as_f32();
        match ack.param() {
            Some(ParamId::Mode) => match DamperMode::from_value(ack.value) {
                Some(mode) => config.mode = mode,
                None => return,
            },
            Some(ParamId::ReliefPressurePa) => config.relief_pressure_pa = value,
            Some(ParamId::TuningFactor | ParamId::SpringStiffnessNPerM) => {
                self.relief_changed[index] = true;
                return;
            }
            Some(ParamId::ValveTimeConstantS) => config.valve.time_constant_s = value,
            Some(ParamId::ValveReseatRatio) => config.valve.reseat_ratio = value,
            _ => return,
        }
        if let Ok(strut) = Strut::new(&config) {
            self.struts[index] = strut;
        }
    }

    /// Reads back the relief pressure of every strut whose tuning changed. A node that does
    /// not answer in time is asked again after the next exchange.
    fn read_back_relief_pressures(&mut self) {
        let mut others: Vec<BusFrame> = Vec::new();
        for index in 0..S {
            if !self.relief_changed[index] {
                continue;
            }
            let read = self.params.get_passing_others(
                &mut self.transport,
                self.nodes[index],
                ParamId::ReliefPressurePa,
                &mut |frame| others.push(*frame),
            );
            if let Ok(ParamValue::Float(relief_pressure_pa)) = read {
                self.relief_changed[index] = false;
                let config = StrutConfig {
                    relief_pressure_pa,
                    ..*self.struts[index].config()
                };
                if let Ok(strut) = Strut::new(&config) {
                    self.struts[index] = strut;
                }
            }
        }
        for frame in &others {
            // Between two exchanges a Force can only be a late one.
            if self.dispatch(frame).is_some() {
                self.stats.stale_discarded += 1;
            }
        }
    }

    /// Handles a frame that is not an awaited Force; returns the Force if it is one.
    fn dispatch(&mut self, frame: &BusFrame) -> Option<(usize, AnyForce)> {
        let id = FrameId::from_raw(frame.raw_id())?;
        let index = self.index_of(id.node())?;
        match id {
            FrameId::Force(node) => {
                let parsed = AnyForce::parse(self.format, node, frame.bytes()).ok();
                if parsed.is_none() {
                    self.stats.corrupt += 1;
                }
                parsed.map(|answer| (index, answer))
            }
            FrameId::ParamAck(node) => {
                match ParamAck::parse(node, frame.bytes()) {
                    Ok(ack) => self.follow_ack(index, &ack),
                    Err(_) => self.stats.corrupt += 1,
                }
                None
            }
            FrameId::Heartbeat(node) => {
                match Heartbeat::parse(node, frame.bytes()) {
                    Ok(_) => self.stats.heartbeats += 1,
                    Err(_) => self.stats.corrupt += 1,
                }
                None
            }
            // Frames the host sends, and XCP traffic between a calibration tool and a node.
            FrameId::Motion(_)
            | FrameId::ParamRequest(_)
            | FrameId::XcpCommand(_)
            | FrameId::XcpResponse(_) => None,
        }
    }

    fn strut_force(&self, index: usize, force: &AnyForce, linearised_at_m_s: f32) -> StrutForce {
        let force = force.signals();
        let strut = &self.struts[index];
        let lagged = strut.config().valve.time_constant_s > 0.0;
        let limit = match force.force_cap_n {
            Some(cap) => cap,
            None if lagged => f32::INFINITY,
            None => strut.orifice_force_limit_n(force.relief_open || force.failsafe),
        };
        StrutForce {
            force_n: f64::from(force.force_n),
            slope_n_s_per_m: f64::from(force.slope_n_s_per_m),
            gas_force_n: f64::from(force.gas_force_n),
            orifice_force_limit_n: f64::from(limit),
            linearised_at_m_s: f64::from(linearised_at_m_s),
            status: StrutStatus {
                relief_open: force.relief_open,
                // The Motion was valid, so a fault means the strut bottomed out.
                bottomed_out: force.fault,
            },
        }
    }

    /// When the answers to exchange `step` must be in: after the lockstep timeout, or (real
    /// time) 0.8 T after the step's absolute deadline, which it first sleeps until.
    fn answer_deadline(&mut self, step: u64) -> Result<Instant, LinkError> {
        let period = match self.pacing {
            Pacing::Lockstep { timeout, .. } => return Ok(Instant::now() + timeout),
            Pacing::RealTime { period, .. } => period,
        };
        let clock = match self.clock {
            Some(clock) => clock,
            None => {
                let clock = DeadlineClock::start(period).map_err(|e| LinkError::Clock {
                    call: "CLOCK_MONOTONIC",
                    source: e.into(),
                })?;
                *self.clock.insert(clock)
            }
        };
        // Step k starts at its absolute deadline t0 + k T (no drift from late wake-ups).
        let wake = clock.wait_for(step).map_err(|e| LinkError::Clock {
            call: "clock_nanosleep",
            source: e.into(),
        })?;
        if wake.lateness > period {
            self.stats.deadline_misses += 1;
        }
        self.stats.wakeup_lateness.record(wake.lateness);
        Ok(clock.deadline(step) + period.mul_f64(LATE_AFTER_PERIOD_FRACTION))
    }

    /// The Motion frame of exchange `step` for strut `i`, and the velocity its node will see
    /// (after the codec's quantisation on the classic set).
    fn motion_frame(&self, step: u64, i: usize, motion: &StrutMotion) -> (BusFrame, f32) {
        let (dz, z) = (
            motion.relative_velocity_m_s as f32,
            motion.relative_displacement_m as f32,
        );
        let id = FrameId::Motion(self.nodes[i]);
        let motion = AnyMotion::for_step(self.format, step, dz, z);
        let (payload, as_received) = motion.emit(self.nodes[i]);
        // 8 bytes are a classic length and 12 an FD one: the fallback is never taken.
        let frame = BusFrame::new_of(self.format, id.raw(), payload.as_bytes())
            .unwrap_or(BusFrame::of(id, &[0; 8]));
        (frame, as_received.signals().0)
    }

    /// The counter the answers to exchange `step` echo.
    fn counter_of(&self, step: u64) -> u8 {
        counter_of_step(self.format, step)
    }

    /// Sends each strut's Motion frame; returns the velocity each node will see (after the
    /// codec's quantisation) and when each frame went out.
    fn send_motions(
        &mut self,
        step: u64,
        motions: &[StrutMotion; S],
    ) -> Result<([f32; S], [Instant; S]), LinkError> {
        let mut sent_velocity = [0.0f32; S];
        let mut sent_at = [Instant::now(); S];
        let max_held = self.max_held_steps();
        for i in 0..S {
            let (frame, velocity) = self.motion_frame(step, i, &motions[i]);
            sent_velocity[i] = velocity;
            sent_at[i] = Instant::now();
            match self.transport.send(&frame) {
                Ok(()) => self.stats.motions_sent += 1,
                Err(_) if max_held > 0 => self.stats.send_errors += 1,
                Err(e) => return Err(e),
            }
        }
        Ok((sent_velocity, sent_at))
    }

    /// Receives until every strut's Force echoing `counter` is in or `deadline` passed.
    fn collect_answers(
        &mut self,
        counter: u8,
        deadline: Instant,
        sent_velocity: &[f32; S],
        sent_at: &[Instant; S],
    ) -> Result<[Option<StrutForce>; S], LinkError> {
        let mut answers: [Option<StrutForce>; S] = [None; S];
        while answers.iter().any(Option::is_none) {
            let Some(received) = self.transport.receive_until(deadline)? else {
                break;
            };
            let Some((i, force)) = self.dispatch(&received.frame) else {
                continue;
            };
            // A Force that arrived after the answer deadline is late even when the loop,
            // itself behind schedule, only picks it up now.
            if force.counter() != counter || answers[i].is_some() || received.at > deadline {
                self.stats.stale_discarded += 1;
                continue;
            }
            answers[i] = Some(self.strut_force(i, &force, sent_velocity[i]));
            self.stats
                .latency
                .record(received.at.saturating_duration_since(sent_at[i]));
            self.stats.forces_used += 1;
        }
        Ok(answers)
    }

    /// Each strut's force for exchange `step`: its answer, or its previous force held while
    /// the steps in a row without one stay within `max_held_steps`.
    fn settle(
        &mut self,
        step: u64,
        answers: [Option<StrutForce>; S],
    ) -> Result<[StrutForce; S], LinkError> {
        let max_held = self.max_held_steps();
        let mut forces = [StrutForce::default(); S];
        for i in 0..S {
            forces[i] = match answers[i] {
                Some(force) => {
                    self.held_in_a_row[i] = 0;
                    force
                }
                None => {
                    self.stats.late += 1;
                    self.held_in_a_row[i] += 1;
                    if self.held_in_a_row[i] > max_held {
                        return Err(self.force_missing(i, step));
                    }
                    self.last[i].unwrap_or_default()
                }
            };
            self.last[i] = Some(forces[i]);
        }
        Ok(forces)
    }

    fn force_missing(&self, index: usize, step: u64) -> LinkError {
        let missing = match self.pacing {
            Pacing::Lockstep { timeout, .. } => MissingForce::NotWithin {
                step,
                timeout_ms: timeout.as_millis(),
            },
            Pacing::RealTime { .. } => MissingForce::Late { step },
        };
        LinkError::ForceMissing {
            node: self.nodes[index].value(),
            missing,
            in_a_row: self.held_in_a_row[index],
            used: self.stats.forces_used,
            stale: self.stats.stale_discarded,
            corrupt: self.stats.corrupt,
        }
    }
}

impl<T: Transport, const S: usize> DamperLink<S> for BusLink<T, S> {
    fn exchange(
        &mut self,
        step: u64,
        motions: &[StrutMotion; S],
    ) -> Result<[StrutForce; S], LinkError> {
        let counter = self.counter_of(step);
        let deadline = self.answer_deadline(step)?;
        let (sent_velocity, sent_at) = self.send_motions(step, motions)?;
        let answers = self.collect_answers(counter, deadline, &sent_velocity, &sent_at)?;
        let forces = self.settle(step, answers)?;
        self.stats.exchanges += 1;
        if self.relief_changed.contains(&true) {
            self.read_back_relief_pressures();
        }
        Ok(forces)
    }
}

#[cfg(test)]
mod tests {
    use damper_protocol::frame::force::Force;
    use damper_protocol::frame::motion::Motion;
    use damper_protocol::frame::param::{Command, ParamRequest};
    use damper_protocol::AliveCounter;

    use super::*;
    use crate::coupling::bus::loopback::LoopbackBus;
    use crate::coupling::bus::Received;

    /// Answers every Motion at once with the right Force, stamped as arriving `delay` after
    /// it was sent (as if the loop, behind schedule, only now read a frame that came late).
    struct AnswersStampedLate {
        delay: Duration,
        queue: Vec<Received>,
    }

    impl Transport for AnswersStampedLate {
        fn send(&mut self, frame: &BusFrame) -> Result<(), LinkError> {
            if let Some(FrameId::Motion(node)) = FrameId::from_raw(frame.raw_id()) {
                let motion = Motion::parse(node, frame.bytes()).expect("our Motion");
                let force = Force {
                    counter: motion.counter,
                    force_n: 100.0,
                    slope_n_s_per_m: 1000.0,
                    gas_force_n: 0.0,
                    relief_open: false,
                    failsafe: false,
                    fault: false,
                    saturated: false,
                };
                let bytes = force.emit(node).0;
                let frame = BusFrame::of(FrameId::Force(node), &bytes);
                self.queue.push(Received {
                    frame,
                    at: Instant::now() + self.delay,
                });
            }
            Ok(())
        }

        fn receive_until(&mut self, _deadline: Instant) -> Result<Option<Received>, LinkError> {
            Ok(self.queue.pop())
        }

        fn format(&self) -> FrameFormat {
            FrameFormat::Classic
        }
    }

    fn link(delay: Duration) -> BusLink<AnswersStampedLate, 1> {
        let transport = AnswersStampedLate {
            delay,
            queue: Vec::new(),
        };
        // A 200 ms period: the on-time answers stay on time however loaded the machine is (at
        // 20 ms, one was late under a load average of 10 on two cores).
        let pacing = Pacing::RealTime {
            period: Duration::from_millis(200),
            max_held_steps: 100,
        };
        let strut = StrutConfig::constant_orifice();
        BusLink::new(transport, [NodeId::FRONT], [strut], pacing).expect("valid strut")
    }

    #[test]
    fn a_force_that_arrived_after_the_late_threshold_is_late_however_soon_it_is_read() {
        let mut late = link(Duration::from_millis(1000));
        let mut on_time = link(Duration::ZERO);
        for step in 0..3 {
            let motion = [StrutMotion::default()];
            late.exchange(step, &motion).expect("held, not aborted");
            on_time.exchange(step, &motion).expect("answered");
        }
        assert_eq!((late.stats().late, late.stats().forces_used), (3, 0));
        assert_eq!(late.stats().stale_discarded, 3);
        assert_eq!((on_time.stats().late, on_time.stats().forces_used), (0, 3));
    }

    /// The loopback bus with another client on it: just before the front node's Motion frame
    /// of exchange `at`, it sets the node's tuning factor to `tf`; the acknowledge reaches
    /// the link, as it would on a shared bus.
    struct TunedByAnotherClient {
        bus: LoopbackBus,
        at: u64,
        motions: u64,
        tf: f32,
    }

    impl Transport for TunedByAnotherClient {
        fn send(&mut self, frame: &BusFrame) -> Result<(), LinkError> {
            if FrameId::from_raw(frame.raw_id()) == Some(FrameId::Motion(NodeId::FRONT)) {
                if self.motions == self.at {
                    let request = ParamRequest {
                        counter: AliveCounter::default(),
                        command: Command::Set,
                        param: ParamId::TuningFactor,
                        value: ParamValue::Float(self.tf),
                        sequence: 200,
                    };
                    let id = FrameId::ParamRequest(NodeId::FRONT);
                    self.bus
                        .send(&BusFrame::of(id, &request.emit(NodeId::FRONT)))?;
                }
                self.motions += 1;
            }
            self.bus.send(frame)
        }

        fn receive_until(&mut self, deadline: Instant) -> Result<Option<Received>, LinkError> {
            self.bus.receive_until(deadline)
        }

        fn format(&self) -> FrameFormat {
            self.bus.format()
        }
    }

    #[test]
    fn a_tuning_factor_set_by_another_client_caps_the_force_as_the_node_derived_it() {
        let bus = LoopbackBus::paper_nodes(
            &[NodeId::FRONT],
            crate::coupling::bus::exchange_period::ExchangePeriod::from_micros(1000).unwrap(),
            FrameFormat::Classic,
        )
        .expect("paper node");
        let strut = bus.nodes()[0].config().strut;
        let transport = TunedByAnotherClient {
            bus,
            at: 2,
            motions: 0,
            tf: 1.5,
        };
        let pacing = Pacing::Lockstep {
            timeout: Duration::from_millis(100),
            max_held_steps: 0,
        };
        let mut link =
            BusLink::new(transport, [NodeId::FRONT], [strut], pacing).expect("valid strut");
        // Fast enough that the relief valve is open at every step.
        let motion = [StrutMotion {
            relative_displacement_m: 0.0,
            relative_velocity_m_s: 2.0,
        }];
        let limits: Vec<f64> = (0..5)
            .map(|step| link.exchange(step, &motion).expect("answered")[0])
            .map(|force| force.orifice_force_limit_n)
            .collect();
        assert_eq!(link.stats().live_acks, 1);
        let transport = link.into_transport();
        let node = &transport.bus.nodes()[0];
        let node_limit = Strut::new(&node.config().strut)
            .expect("node's strut")
            .orifice_force_limit_n(true);
        let before = f64::from(
            Strut::new(&strut)
                .expect("strut")
                .orifice_force_limit_n(true),
        );
        // The exchange that carried the change still used the old cap; the next ones the node's.
        assert_eq!(limits[..3], [before; 3]);
        assert_eq!(limits[3..], [f64::from(node_limit); 2]);
        assert!((limits[3] / before - 1.5).abs() < 1e-5, "{limits:?}");
    }
}
