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

use std::time::{Duration, Instant};

use damper_firmware::DamperMode;
use damper_firmware::{DamperGeometry, ReliefTuning, Strut, StrutConfig, StrutStatus};
use damper_protocol::frame::force::Force;
use damper_protocol::frame::heartbeat::Heartbeat;
use damper_protocol::frame::motion::Motion;
use damper_protocol::frame::param::{ParamAck, ParamId};
use damper_protocol::{AliveCounter, FrameId, NodeId};
use damper_realtime::DeadlineClock;

use super::latency::LatencyHistogram;
use super::{BusFrame, Transport};
use crate::coupling::{DamperLink, LinkError, StrutForce, StrutMotion};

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
    nodes: [NodeId; S],
    struts: [Strut; S],
    springs_n_per_m: [f32; S],
    pacing: Pacing,
    clock: Option<DeadlineClock>,
    last: [Option<StrutForce>; S],
    held_in_a_row: [u32; S],
    stats: ExchangeStats,
}

impl<T: Transport, const S: usize> BusLink<T, S> {
    /// A link to `nodes`, which run `struts` (as configured beforehand, see
    /// [`super::nodes::ParamClient::configure_strut`]); `springs_n_per_m` lets it follow
    /// tuning-factor changes made by other clients.
    pub fn new(
        transport: T,
        nodes: [NodeId; S],
        struts: [StrutConfig; S],
        springs_n_per_m: [f32; S],
        pacing: Pacing,
    ) -> Result<Self, damper_firmware::ConfigError> {
        let mut built = [Strut::new(&StrutConfig::constant_orifice())?; S];
        for (slot, config) in built.iter_mut().zip(&struts) {
            *slot = Strut::new(config)?;
        }
        Ok(Self {
            transport,
            nodes,
            struts: built,
            springs_n_per_m,
            pacing,
            clock: None,
            last: [None; S],
            held_in_a_row: [0; S],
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

    /// Follows an accepted parameter change seen on the bus.
    fn follow_ack(&mut self, index: usize, ack: &ParamAck) {
        if ack.result.is_err() {
            return;
        }
        self.stats.live_acks += 1;
        let mut config = *self.struts[index].config();
        let value = ack.value.as_f32();
        match ack.param() {
            Some(ParamId::Mode) => {
                config.mode = if value == 0.0 {
                    DamperMode::ConstantOrifice
                } else {
                    DamperMode::Sequential
                }
            }
            Some(ParamId::ReliefPressurePa) => config.relief_pressure_pa = value,
            Some(ParamId::TuningFactor) => {
                config.relief_pressure_pa = ReliefTuning::PAPER.relief_pressure_pa(
                    value,
                    self.springs_n_per_m[index],
                    &DamperGeometry::PAPER,
                )
            }
            Some(ParamId::ValveTimeConstantS) => config.valve.time_constant_s = value,
            Some(ParamId::ValveReseatRatio) => config.valve.reseat_ratio = value,
            _ => return,
        }
        if let Ok(strut) = Strut::new(&config) {
            self.struts[index] = strut;
        }
    }

    /// Handles a frame that is not an awaited Force; returns the Force if it is one.
    fn dispatch(&mut self, frame: &BusFrame) -> Option<(usize, Force)> {
        let id = FrameId::from_raw(frame.raw_id())?;
        let index = self.index_of(id.node())?;
        match id {
            FrameId::Force(node) => match Force::parse(node, frame.bytes()) {
                Ok(force) => Some((index, force)),
                Err(_) => {
                    self.stats.corrupt += 1;
                    None
                }
            },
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
            FrameId::Motion(_) | FrameId::ParamRequest(_) => None,
        }
    }

    fn strut_force(&self, index: usize, force: &Force, linearised_at_m_s: f32) -> StrutForce {
        let strut = &self.struts[index];
        let lagged = strut.config().valve.time_constant_s > 0.0;
        let limit = if lagged {
            f32::INFINITY
        } else {
            strut.orifice_force_limit_n(force.relief_open || force.failsafe)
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
}

impl<T: Transport, const S: usize> DamperLink<S> for BusLink<T, S> {
    fn exchange(
        &mut self,
        step: u64,
        motions: &[StrutMotion; S],
    ) -> Result<[StrutForce; S], LinkError> {
        let counter = AliveCounter::for_step(step);
        let answer_deadline = match self.pacing {
            Pacing::Lockstep { timeout, .. } => Instant::now() + timeout,
            Pacing::RealTime { period, .. } => {
                let clock = match self.clock {
                    Some(clock) => clock,
                    None => {
                        let clock = DeadlineClock::start(period)
                            .map_err(|e| LinkError::Transport(format!("CLOCK_MONOTONIC: {e}")))?;
                        *self.clock.insert(clock)
                    }
                };
                // Step k starts at its absolute deadline t0 + k T (no drift from late wake-ups).
                let wake = clock
                    .wait_for(step)
                    .map_err(|e| LinkError::Transport(format!("clock_nanosleep: {e}")))?;
                if wake.lateness > period {
                    self.stats.deadline_misses += 1;
                }
                self.stats.wakeup_lateness.record(wake.lateness);
                clock.deadline(step) + period.mul_f64(LATE_AFTER_PERIOD_FRACTION)
            }
        };

        let mut sent_velocity = [0.0f32; S];
        let mut sent_at = [Instant::now(); S];
        for i in 0..S {
            let motion = Motion::new(
                counter,
                motions[i].relative_velocity_m_s as f32,
                motions[i].relative_displacement_m as f32,
            );
            let (bytes, as_received) = motion.emit(self.nodes[i]);
            sent_velocity[i] = as_received.relative_velocity_m_s;
            let frame = BusFrame::new_standard(FrameId::Motion(self.nodes[i]).raw(), &bytes)
                .ok_or_else(|| LinkError::Transport("Motion frame does not fit".into()))?;
            sent_at[i] = Instant::now();
            let max_held = match self.pacing {
                Pacing::Lockstep { max_held_steps, .. }
                | Pacing::RealTime { max_held_steps, .. } => max_held_steps,
            };
            match self.transport.send(&frame) {
                Ok(()) => self.stats.motions_sent += 1,
                Err(_) if max_held > 0 => self.stats.send_errors += 1,
                Err(e) => return Err(e),
            }
        }

        let mut answers: [Option<StrutForce>; S] = [None; S];
        while answers.iter().any(Option::is_none) {
            let Some(received) = self.transport.receive_until(answer_deadline)? else {
                break;
            };
            let Some((i, force)) = self.dispatch(&received.frame) else {
                continue;
            };
            // A Force that arrived after the answer deadline is late even when the loop,
            // itself behind schedule, only picks it up now.
            if force.counter != counter || answers[i].is_some() || received.at > answer_deadline {
                self.stats.stale_discarded += 1;
                continue;
            }
            answers[i] = Some(self.strut_force(i, &force, sent_velocity[i]));
            self.stats
                .latency
                .record(received.at.saturating_duration_since(sent_at[i]));
            self.stats.forces_used += 1;
        }

        let mut forces = [StrutForce::default(); S];
        for i in 0..S {
            forces[i] = match (answers[i], self.pacing) {
                (Some(force), _) => {
                    self.held_in_a_row[i] = 0;
                    force
                }
                (None, pacing) => {
                    let max_held = match pacing {
                        Pacing::Lockstep { max_held_steps, .. }
                        | Pacing::RealTime { max_held_steps, .. } => max_held_steps,
                    };
                    self.stats.late += 1;
                    self.held_in_a_row[i] += 1;
                    if self.held_in_a_row[i] > max_held {
                        // Formatted only here: holding a force allocates nothing.
                        let what = match pacing {
                            Pacing::Lockstep { timeout, .. } => format!(
                                "no Force frame for exchange {step} within {} ms",
                                timeout.as_millis()
                            ),
                            Pacing::RealTime { .. } => {
                                format!("Force frame for exchange {step} late")
                            }
                        };
                        return Err(LinkError::Transport(format!(
                            "node {}: {what} ({} in a row; {} Force frames used so far, {} stale, {} corrupt)",
                            self.nodes[i].value(),
                            self.held_in_a_row[i],
                            self.stats.forces_used,
                            self.stats.stale_discarded,
                            self.stats.corrupt
                        )));
                    }
                    self.last[i].unwrap_or_default()
                }
            };
            self.last[i] = Some(forces[i]);
        }
        self.stats.exchanges += 1;
        Ok(forces)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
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
                let frame = BusFrame::new_standard(FrameId::Force(node).raw(), &bytes)
                    .expect("8 bytes fit");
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
    }

    fn link(delay: Duration) -> BusLink<AnswersStampedLate, 1> {
        let transport = AnswersStampedLate {
            delay,
            queue: Vec::new(),
        };
        // A 20 ms period: the on-time answers stay on time however loaded the machine is.
        let pacing = Pacing::RealTime {
            period: Duration::from_millis(20),
            max_held_steps: 100,
        };
        let strut = StrutConfig::constant_orifice();
        BusLink::new(transport, [NodeId::FRONT], [strut], [1.0e5], pacing).expect("valid strut")
    }

    #[test]
    fn a_force_that_arrived_after_the_late_threshold_is_late_however_soon_it_is_read() {
        let mut late = link(Duration::from_millis(100));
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
}
