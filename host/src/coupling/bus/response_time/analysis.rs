//! The per-frame response-time analysis of Davis, Burns, Bril and Lukkien (2007), for any CAN
//! message set.
//!
//! [`analyse`] implements the revised analysis of R. I. Davis, A. Burns, R. J. Bril and
//! J. J. Lukkien, "Controller Area Network (CAN) schedulability analysis: refuted, revisited
//! and revised", Real-Time Systems 35 (2007) 239–272, for any message set (id = priority, lower
//! wins arbitration). For message m with worst-case (bit-stuffed) transmission time `C_m`,
//! period or minimum inter-arrival time `T_m` and queuing jitter `J_m`:
//!
//! - blocking `B_m` = the longest `C_k` of a lower-priority message (the bus is non-preemptive);
//! - the priority level-m busy period `t_m = B_m + Σ_{k∈hep(m)} ⌈(t_m + J_k) / T_k⌉ C_k`;
//! - `Q_m = ⌈(t_m + J_m) / T_m⌉` instances of m can be queued inside it; for each `q < Q_m`
//!   the queuing delay `w_m(q) = B_m + q C_m + Σ_{k∈hp(m)} ⌈(w_m(q) + J_k + τ_bit) / T_k⌉ C_k`
//!   and the response time `R_m(q) = J_m + w_m(q) − q T_m + C_m`;
//! - `R_m = max_q R_m(q)`, measured from the initiating event (so it includes `J_m`).
//!
//! Every fixed point is iterated from below a bounded number of times and the busy period is
//! capped ([`BUSY_PERIOD_LIMIT_NS`]); a set whose level-m utilisation is 1 or more, or whose
//! iteration does not settle within the caps, is reported as [`Verdict::Unbounded`] instead of
//! looping. Times are integer nanoseconds: transmission times and jitters are rounded up,
//! periods down, so rounding never makes a bound optimistic.

use crate::coupling::bus::budget::frame_bits;

/// Longest busy period the analysis follows [ns] (60 s); longer counts as unbounded.
pub const BUSY_PERIOD_LIMIT_NS: u64 = 60_000_000_000;

/// Most iterations of one fixed point.
pub const MAX_ITERATIONS: u32 = 100_000;

/// Most instances of one message examined inside its busy period.
pub const MAX_INSTANCES: u64 = 100_000;

/// One message stream of a CAN message set.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Message {
    /// Name for reports.
    pub name: String,
    /// Identifier; also the priority (lower wins arbitration).
    pub id: u16,
    /// Worst-case transmission time, stuff bits included [ns].
    pub transmission_ns: u64,
    /// Period or minimum inter-arrival time [ns].
    pub period_ns: u64,
    /// Queuing jitter [ns].
    pub jitter_ns: u64,
    /// Deadline, from the initiating event [ns].
    pub deadline_ns: u64,
}

impl Message {
    /// A classic-CAN data frame with an 11-bit id and `data_bytes` bytes on a `bitrate` bus.
    pub fn classic(
        name: impl Into<String>,
        id: u16,
        data_bytes: u32,
        bitrate: u32,
        period_ns: u64,
        jitter_ns: u64,
        deadline_ns: u64,
    ) -> Self {
        Self {
            name: name.into(),
            id,
            transmission_ns: transmission_time_ns(data_bytes, bitrate),
            period_ns,
            jitter_ns,
            deadline_ns,
        }
    }
}

/// One bit time of a `bitrate` bus, rounded up [ns] (0 bit/s gives `u64::MAX`).
pub fn bit_time_ns(bitrate: u32) -> u64 {
    if bitrate == 0 {
        return u64::MAX;
    }
    1_000_000_000u64.div_ceil(u64::from(bitrate))
}

/// Worst-case transmission time of a classic data frame with an 11-bit id ([`frame_bits`]),
/// rounded up [ns].
pub fn transmission_time_ns(data_bytes: u32, bitrate: u32) -> u64 {
    if bitrate == 0 {
        return u64::MAX;
    }
    (u64::from(frame_bits(data_bytes)) * 1_000_000_000).div_ceil(u64::from(bitrate))
}

/// Why a message set cannot be analysed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SetError {
    /// Two messages of one name share an identifier.
    #[error("identifier 0x{0:03X} is used twice by one message")]
    DuplicateId(u16),
    /// A message has a zero period or transmission time.
    #[error("message {0}: period and transmission time must be > 0 ns")]
    ZeroTime(String),
    /// The exchange rate gives no usable period.
    #[error("exchange rate {0} Hz gives no period of at least 1 ns")]
    BadRate(f64),
    /// The node clock is not a positive number.
    #[error("node clock {0} Hz must be finite and > 0")]
    BadNodeClock(f64),
    /// The node count does not fit the id plan.
    #[error("{0} nodes: the id plan has room for 1 to 64")]
    BadNodeCount(u32),
}

/// Why a response time has no bound.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Unbounded {
    /// The message and those above it need this share of the bus, 1 or more.
    Overloaded {
        /// Utilisation of the message and all higher-priority ones.
        utilisation: f64,
    },
    /// A fixed point passed [`BUSY_PERIOD_LIMIT_NS`] or [`MAX_ITERATIONS`].
    NoConvergence,
    /// The busy period holds more than [`MAX_INSTANCES`] instances.
    TooManyInstances,
}

/// Outcome for one message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Verdict {
    /// The response time is within the deadline.
    Meets,
    /// The response time is bounded but exceeds the deadline.
    MissesDeadline,
    /// No bound.
    Unbounded(Unbounded),
}

/// The analysis of one message.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameResponse {
    /// The message as analysed.
    pub message: Message,
    /// Blocking by a lower-priority frame [ns].
    pub blocking_ns: u64,
    /// Utilisation of the message and all higher-priority ones.
    pub utilisation: f64,
    /// Length of the level-m busy period [ns], if bounded.
    pub busy_period_ns: Option<u64>,
    /// Instances examined (Q_m), if bounded.
    pub instances: Option<u64>,
    /// Worst-case response time R_m [ns], if bounded.
    pub response_ns: Option<u64>,
    /// The instance q that gives R_m.
    pub worst_instance: Option<u64>,
    /// Response time of the first instance alone, R_m(0) [ns]: what the original 1994 analysis
    /// reports (it can be optimistic, the point of Davis et al.).
    pub first_instance_response_ns: Option<u64>,
    /// Outcome.
    pub verdict: Verdict,
}

/// The least fixed point of the monotone `f` from `start` (with `f(start) ≥ start`), or
/// `None` past the limits.
fn fixed_point(start: u128, f: impl Fn(u128) -> u128) -> Option<u128> {
    let mut x = start;
    for _ in 0..MAX_ITERATIONS {
        let next = f(x);
        if next == x {
            return Some(x);
        }
        if next > u128::from(BUSY_PERIOD_LIMIT_NS) {
            return None;
        }
        x = next;
    }
    None
}

/// Analyses a message set; the result is in priority order (highest first).
///
/// Messages that share an identifier are one sender's FIFO queue (on CAN one id has one
/// sender: a node's XCP responses and its DAQ packets): each of them is analysed with the
/// others of its queue counted as higher priority (any of them may be queued ahead of it) and
/// never as blocking. That is sound and pessimistic (a frame queued after it is counted too).
/// Equal messages (same name and id) are an error.
pub fn analyse(messages: &[Message], bit_time_ns: u64) -> Result<Vec<FrameResponse>, SetError> {
    let mut sorted: Vec<&Message> = messages.iter().collect();
    sorted.sort_by_key(|m| m.id);
    for (i, a) in sorted.iter().enumerate() {
        let same_id = sorted[i + 1..].iter().take_while(|b| b.id == a.id);
        if same_id.into_iter().any(|b| b.name == a.name) {
            return Err(SetError::DuplicateId(a.id));
        }
    }
    if let Some(m) = sorted
        .iter()
        .find(|m| m.period_ns == 0 || m.transmission_ns == 0)
    {
        return Err(SetError::ZeroTime(m.name.clone()));
    }
    let tau = u128::from(bit_time_ns);
    let mut out = Vec::with_capacity(sorted.len());
    for (i, m) in sorted.iter().enumerate() {
        // hp: every higher id and the rest of m's own queue; lower: every higher id number.
        let hp: Vec<&Message> = sorted
            .iter()
            .enumerate()
            .filter(|&(j, k)| j != i && k.id <= m.id)
            .map(|(_, k)| *k)
            .collect();
        let hep: Vec<&Message> = hp.iter().copied().chain([*m]).collect();
        let lower: Vec<&Message> = sorted.iter().filter(|k| k.id > m.id).copied().collect();
        out.push(analyse_one(m, &hp, &hep, &lower, tau));
    }
    Ok(out)
}

fn analyse_one(
    m: &Message,
    hp: &[&Message],
    hep: &[&Message],
    lower: &[&Message],
    tau: u128,
) -> FrameResponse {
    let blocking_ns = lower.iter().map(|k| k.transmission_ns).max().unwrap_or(0);
    let utilisation: f64 = hep
        .iter()
        .map(|k| k.transmission_ns as f64 / k.period_ns as f64)
        .sum();
    let mut result = FrameResponse {
        message: m.clone(),
        blocking_ns,
        utilisation,
        busy_period_ns: None,
        instances: None,
        response_ns: None,
        worst_instance: None,
        first_instance_response_ns: None,
        verdict: Verdict::Unbounded(Unbounded::Overloaded { utilisation }),
    };
    if utilisation >= 1.0 {
        return result;
    }
    let b = u128::from(blocking_ns);
    let c = u128::from(m.transmission_ns);
    let t_m = u128::from(m.period_ns);
    let j_m = u128::from(m.jitter_ns);
    let demand = |set: &[&Message], x: u128, extra: u128| -> u128 {
        set.iter()
            .map(|k| {
                (x + u128::from(k.jitter_ns) + extra).div_ceil(u128::from(k.period_ns))
                    * u128::from(k.transmission_ns)
            })
            .sum()
    };
    let Some(busy) = fixed_point(c, |t| b + demand(hep, t, 0)) else {
        result.verdict = Verdict::Unbounded(Unbounded::NoConvergence);
        return result;
    };
    let instances = (busy + j_m).div_ceil(t_m);
    result.busy_period_ns = u64::try_from(busy).ok();
    result.instances = u64::try_from(instances).ok();
    if instances > u128::from(MAX_INSTANCES) {
        result.verdict = Verdict::Unbounded(Unbounded::TooManyInstances);
        return result;
    }
    let mut worst: Option<(u128, u128)> = None;
    for q in 0..instances {
        let own = b + q * c;
        let Some(w) = fixed_point(own, |w| own + demand(hp, w, tau)) else {
            result.verdict = Verdict::Unbounded(Unbounded::NoConvergence);
            return result;
        };
        // R(q) = J + w − qT + C; w ≥ qC keeps it positive for q < Q in practice, and the
        // saturation only guards the arithmetic.
        let r = (j_m + w + c).saturating_sub(q * t_m).max(c);
        if q == 0 {
            result.first_instance_response_ns = u64::try_from(r).ok();
        }
        if worst.is_none_or(|(_, best)| r > best) {
            worst = Some((q, r));
        }
    }
    let Some((q, r)) = worst else {
        result.verdict = Verdict::Unbounded(Unbounded::NoConvergence);
        return result;
    };
    result.worst_instance = u64::try_from(q).ok();
    result.response_ns = u64::try_from(r).ok();
    result.verdict = match result.response_ns {
        Some(r) if r <= m.deadline_ns => Verdict::Meets,
        Some(_) => Verdict::MissesDeadline,
        None => Verdict::Unbounded(Unbounded::NoConvergence),
    };
    result
}

#[cfg(test)]
mod tests {
    use super::super::simulator::{periodic_jobs, simulate, worst_by_id, Rng, MS, US};
    use super::*;

    /// The three-message example of Davis, Burns, Bril and Lukkien, "Controller Area Network
    /// (CAN) schedulability analysis: refuted, revisited and revised", Real-Time Systems 35
    /// (2007) 239–272, Section 3: messages A, B, C (A highest priority), each taking 1 ms
    /// (125 kbit/s, so τ_bit = 8 µs), with periods 2.5, 3.5 and 3.5 ms. The original analysis
    /// (first instance only) gives 3 ms for C; the second instance of C, queued at 3.5 ms, is
    /// delayed by A's instances at 2.5 ms and 5 ms and by B's at 3.5 ms, and ends at 7 ms: a
    /// response time of 3.5 ms, inside a busy period of 7 ms holding two instances of C.
    /// The worst response per id of `set` simulated over 100 ms: phasing 0 releases every
    /// message at 0 (the critical instant), any other at random offsets.
    fn simulate_phasing(
        set: &[Message],
        phasing: u32,
        rng: &mut Rng,
    ) -> std::collections::HashMap<u16, u64> {
        let offsets: Vec<u64> = set
            .iter()
            .map(|m| {
                if phasing == 0 {
                    0
                } else {
                    rng.range(0, m.period_ns)
                }
            })
            .collect();
        let jobs = periodic_jobs(set, &offsets, 100 * MS, rng);
        worst_by_id(&simulate(jobs, |_| Vec::new()))
    }

    #[test]
    fn davis_example_second_instance_of_c_takes_3_5_ms() {
        let message = |name: &str, id, period_ns| Message {
            name: name.into(),
            id,
            transmission_ns: MS,
            period_ns,
            jitter_ns: 0,
            deadline_ns: period_ns,
        };
        let set = [
            message("C", 3, 3_500 * US),
            message("A", 1, 2_500 * US),
            message("B", 2, 3_500 * US),
        ];
        let result = analyse(&set, 8 * US).unwrap();
        let names: Vec<&str> = result.iter().map(|r| r.message.name.as_str()).collect();
        assert_eq!(names, ["A", "B", "C"]);
        assert_eq!(result[0].response_ns, Some(2 * MS));
        assert_eq!(result[1].response_ns, Some(3 * MS));
        let c = &result[2];
        assert_eq!(c.blocking_ns, 0);
        assert_eq!(
            c.first_instance_response_ns,
            Some(3 * MS),
            "the original analysis"
        );
        assert_eq!(c.busy_period_ns, Some(7 * MS));
        assert_eq!(c.instances, Some(2));
        assert_eq!(c.worst_instance, Some(1));
        assert_eq!(c.response_ns, Some(3_500 * US));
        assert_eq!(c.verdict, Verdict::Meets, "exactly at its 3.5 ms deadline");

        // The simulation from the common release at 0 finds the same 3.5 ms.
        let jobs = periodic_jobs(&set, &[0, 0, 0], 70 * MS, &mut Rng(1));
        let worst = worst_by_id(&simulate(jobs, |_| Vec::new()));
        assert_eq!(worst[&3], 3_500 * US);
        // A is never blocked for a full frame here (C ends 0.5 ms after A's 2.5 ms release).
        assert_eq!(worst[&1], 1_500 * US);
    }

    #[test]
    fn simulated_responses_never_exceed_the_bound_over_random_sets_and_phasings() {
        let mut rng = Rng(0x5eed_cafe_f00d_1234);
        let mut checked = 0;
        let mut tight = 0;
        for _ in 0..300 {
            let count = rng.range(2, 7) as usize;
            let mut ids: Vec<u16> = Vec::new();
            while ids.len() < count {
                let id = rng.range(1, 0x7ff) as u16;
                if !ids.contains(&id) {
                    ids.push(id);
                }
            }
            let set: Vec<Message> = ids
                .iter()
                .map(|&id| {
                    let period_ns = rng.range(1, 20) * MS / 2;
                    Message {
                        name: format!("m{id:03x}"),
                        id,
                        transmission_ns: rng.range(47, 135) * 2 * US,
                        period_ns,
                        jitter_ns: rng.range(0, 1) * rng.range(0, period_ns / 2),
                        deadline_ns: period_ns,
                    }
                })
                .collect();
            let result = analyse(&set, 2 * US).unwrap();
            for phasing in 0..8 {
                let worst = simulate_phasing(&set, phasing, &mut rng);
                for r in &result {
                    let Some(bound) = r.response_ns else { continue };
                    let simulated = worst[&r.message.id];
                    assert!(
                        simulated <= bound,
                        "{:?}: simulated {simulated} ns > bound {bound} ns",
                        r.message
                    );
                    checked += 1;
                    if simulated == bound {
                        tight += 1;
                    }
                }
            }
        }
        assert!(checked > 1000, "{checked} comparisons");
        assert!(tight > 0, "the bound is reached somewhere");
    }

    /// Two messages of one id are one sender's FIFO queue: each waits for the other, which
    /// never blocks it. Here `b1` and `b2` (id 2, 270 us each) queued together behind `a`:
    /// each is bounded by a + both = 810 us, and neither is blocked by the other.
    #[test]
    fn messages_of_one_id_wait_for_each_other_and_never_block() {
        let set = [
            Message::classic("a", 1, 8, 500_000, 10 * MS, 0, 10 * MS),
            Message::classic("b1", 2, 8, 500_000, 10 * MS, 0, 10 * MS),
            Message::classic("b2", 2, 8, 500_000, 10 * MS, 0, 10 * MS),
        ];
        let result = analyse(&set, 2_000).unwrap();
        assert_eq!(result[0].blocking_ns, 270 * US);
        for b in &result[1..] {
            assert_eq!(b.blocking_ns, 0);
            assert_eq!(b.response_ns, Some(810 * US));
        }
    }

    /// Random sets in which some messages share an id (FIFO queues): the worst simulated
    /// response of each id stays within the largest bound of its messages.
    #[test]
    fn simulated_fifo_queues_never_exceed_the_bound() {
        let mut rng = Rng(0xf1f0_0123_4567_89ab);
        let mut checked = 0;
        for _ in 0..200 {
            let count = rng.range(2, 7) as usize;
            let set: Vec<Message> = (0..count)
                .map(|i| {
                    let period_ns = rng.range(2, 20) * MS / 2;
                    Message {
                        name: format!("m{i}"),
                        id: rng.range(1, 4) as u16,
                        transmission_ns: rng.range(47, 135) * 2 * US,
                        period_ns,
                        jitter_ns: rng.range(0, 1) * rng.range(0, period_ns / 2),
                        deadline_ns: period_ns,
                    }
                })
                .collect();
            let result = analyse(&set, 2 * US).unwrap();
            let mut bound_by_id = std::collections::HashMap::new();
            for r in &result {
                let entry = bound_by_id.entry(r.message.id).or_insert(Some(0));
                *entry = entry.zip(r.response_ns).map(|(a, b)| a.max(b));
            }
            for phasing in 0..8 {
                let worst = simulate_phasing(&set, phasing, &mut rng);
                for (id, bound) in &bound_by_id {
                    let Some(bound) = bound else { continue };
                    assert!(
                        worst[id] <= *bound,
                        "{set:?}: id {id}: {} > {bound}",
                        worst[id]
                    );
                    checked += 1;
                }
            }
        }
        assert!(checked > 500, "{checked} comparisons");
    }

    #[test]
    fn an_overloaded_set_is_reported_as_unbounded_not_looped() {
        let set = [
            Message::classic("a", 1, 8, 1_000_000, 200 * US, 0, 300 * US),
            Message::classic("b", 2, 8, 1_000_000, 200 * US, 0, 300 * US),
        ];
        let result = analyse(&set, 1_000).unwrap();
        assert_eq!(result[0].verdict, Verdict::Meets);
        assert!(matches!(
            result[1].verdict,
            Verdict::Unbounded(Unbounded::Overloaded { utilisation }) if utilisation >= 1.0
        ));
        assert_eq!(result[1].response_ns, None);
    }

    #[test]
    fn a_huge_jitter_is_cut_at_the_busy_period_limit() {
        let set = [
            Message::classic("a", 1, 8, 1_000_000, MS, u64::MAX / 2, MS),
            Message::classic("b", 2, 8, 1_000_000, MS, 0, MS),
        ];
        let result = analyse(&set, 1_000).unwrap();
        assert_eq!(
            result[0].verdict,
            Verdict::Unbounded(Unbounded::NoConvergence)
        );
        assert_eq!(
            result[1].verdict,
            Verdict::Unbounded(Unbounded::NoConvergence)
        );
    }

    #[test]
    fn a_deadline_miss_is_a_value() {
        let set = [
            Message::classic("a", 1, 8, 1_000_000, MS, 0, MS),
            Message::classic("b", 2, 8, 1_000_000, MS, 0, 200 * US),
        ];
        let result = analyse(&set, 1_000).unwrap();
        assert_eq!(result[1].response_ns, Some(270 * US));
        assert_eq!(result[1].verdict, Verdict::MissesDeadline);
    }

    #[test]
    fn bad_sets_are_errors() {
        let a = Message::classic("a", 1, 8, 1_000_000, MS, 0, MS);
        assert_eq!(
            analyse(&[a.clone(), a.clone()], 1_000),
            Err(SetError::DuplicateId(1))
        );
        let same_id = Message {
            name: "a2".into(),
            ..a.clone()
        };
        assert!(analyse(&[a.clone(), same_id], 1_000).is_ok());
        let zero = Message { period_ns: 0, ..a };
        assert!(matches!(
            analyse(&[zero], 1_000),
            Err(SetError::ZeroTime(_))
        ));
    }
}
