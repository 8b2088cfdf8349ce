//! The precedence-aware end of each node's DAQ packets of one exchange ([`ExchangeSpec::daq_bound`]).
//!
//! Node n queues its DAQ packets of an exchange right after its Force, on its XCP response id
//! (0x280+n, below every Motion and Force). They must all be on the bus before the next
//! exchange starts (`t0 + T`): a packet still queued then sits in the node's transmit queue
//! ahead of its next Force (a Linux socket's queue and the bxCAN mailboxes are FIFO, not by
//! id), and the next exchange's frames would find the bus still busy with this one's.
//!
//! Argument. Between `t0` and the end of node n's last DAQ packet the bus carries: this
//! exchange's Motions and Forces, with the lower frames that may block them (all of them end
//! by the exchange bound, `worst_ns`, which counts a blocking lower frame of at most `B` at
//! each instant the bus may go idle before a Force is queued; `B` is at least a DAQ packet,
//! so a DAQ packet sent in such a gap is counted there); the DAQ packets of nodes 0..=n (ids
//! up to 0x280+n, node n's own in its FIFO); and the poll frames that outrank them or share
//! node n's FIFO. Once Force n is queued, node n's DAQ packets are pending, so no lower frame
//! can start until they are sent. In a window of length W at most `⌈W / P⌉` polls start per
//! node (poll period P) and each holds a command and a response: counted for every node, both
//! frames (pessimistic for the nodes above n). Hence
//! `W_n = worst_ns + (n + 1) k C_DAQ + 2 N C_poll ⌈W_n / P⌉`, iterated from below, with k
//! DAQ packets per node and exchange; on time if every `W_n ≤ T`. It assumes the previous
//! exchange's DAQ ended before `t0`, which the verdict checks (induction over exchanges).

use super::analysis::{SetError, BUSY_PERIOD_LIMIT_NS, MAX_ITERATIONS};
use super::frame_set::{format_us, highest_rate_hz, ExchangeSpec, ExchangeVerdict};

/// The DAQ bound of one exchange.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DaqBound {
    /// Latest end of each node's last DAQ packet, from the exchange start [ns]; `None` if
    /// the iteration did not settle below the busy-period limit.
    pub ends_ns: Vec<Option<u64>>,
    /// Exchange period T, the deadline [ns].
    pub period_ns: u64,
}

impl DaqBound {
    /// Whether every node's DAQ packets end within the period.
    pub fn on_time(&self) -> bool {
        self.ends_ns
            .iter()
            .all(|end| end.is_some_and(|e| e <= self.period_ns))
    }

    /// The latest end over the nodes (`None` if one is unbounded).
    pub fn worst_ns(&self) -> Option<u64> {
        self.ends_ns
            .iter()
            .try_fold(0, |worst, end| end.map(|e| e.max(worst)))
    }

    /// "node 0 815 us, node 1 1,025 us".
    pub fn per_node(&self) -> String {
        self.ends_ns
            .iter()
            .enumerate()
            .map(|(n, end)| format!("node {n} {}", end.map_or("unbounded".into(), format_us)))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

impl ExchangeSpec {
    /// The DAQ bound (module documentation); `None` without DAQ.
    pub fn daq_bound(&self) -> Result<Option<DaqBound>, SetError> {
        let packets = u64::from(self.xcp.daq_packets_per_event(self.format));
        if packets == 0 {
            return Ok(None);
        }
        let exchange = self.exchange_bound()?;
        let c_daq = self.daq_packet_ns();
        let polls_ns = |window: u64| -> u64 {
            if !self.xcp.polls() {
                return 0;
            }
            let per_poll = 2 * u64::from(self.nodes) * self.poll_frame_ns();
            per_poll.saturating_mul(window.div_ceil(self.poll_period_ns()))
        };
        let ends_ns = (0..u64::from(self.nodes))
            .map(|n| {
                let own = exchange.worst_ns.saturating_add((n + 1) * packets * c_daq);
                let mut window = own;
                for _ in 0..MAX_ITERATIONS {
                    let next = own.saturating_add(polls_ns(window));
                    if next > BUSY_PERIOD_LIMIT_NS {
                        return None;
                    }
                    if next == window {
                        return Some(window);
                    }
                    window = next;
                }
                None
            })
            .collect();
        Ok(Some(DaqBound {
            ends_ns,
            period_ns: exchange.period_ns,
        }))
    }
}

/// The highest whole exchange rate [Hz] ([`highest_rate_hz`]) at which the exchange bound is
/// on time and every node's DAQ packets end within the period; `None` if not even 1 Hz (or
/// without DAQ). Monotone in the rate: neither bound grows with it while T shrinks.
pub fn highest_daq_rate_hz(spec: &ExchangeSpec) -> Option<u32> {
    highest_rate_hz(spec, |at| {
        at.exchange_bound()
            .is_ok_and(|b| b.verdict == ExchangeVerdict::OnTime)
            && matches!(at.daq_bound(), Ok(Some(daq)) if daq.on_time())
    })
}

#[cfg(test)]
mod tests {
    use super::super::simulator::{simulate, Job, Rng, MS, US};
    use super::*;
    use crate::coupling::bus::budget::BusFormat;
    use crate::coupling::bus::xcp_traffic::XcpTraffic;

    fn spec(format: BusFormat, rate_hz: f64, xcp: XcpTraffic) -> ExchangeSpec {
        ExchangeSpec {
            format,
            node_cycles_per_exchange: 834,
            xcp,
            ..ExchangeSpec::new(1_000_000, rate_hz, 2)
        }
    }

    const FD: BusFormat = BusFormat::Fd {
        data_bitrate: 5_000_000,
    };

    const DAQ_ONLY: XcpTraffic = XcpTraffic {
        poll_rate_hz: 0.0,
        daq_words_per_node: 2,
    };

    #[test]
    fn no_daq_no_bound() {
        let none = spec(BusFormat::Classic, 1000.0, XcpTraffic::NONE);
        assert_eq!(none.daq_bound(), Ok(None));
        assert_eq!(highest_daq_rate_hz(&none), None);
    }

    /// Classic, 1 Mbit/s: the exchange ends by 675 us (B 135 + 4 x 135), then two 5-byte DAQ
    /// packets of 105 us per node: node 0's by 885 us, node 1's by 1,095 us, past T. Polls at
    /// 10 Hz add a command and a response per node (4 x 135 us).
    #[test]
    fn classic_default_daq_misses_1_khz_by_95_us() {
        let daq = spec(BusFormat::Classic, 1000.0, DAQ_ONLY)
            .daq_bound()
            .unwrap()
            .unwrap();
        assert_eq!(daq.ends_ns, [Some(885 * US), Some(1_095 * US)]);
        assert!(!daq.on_time());
        let polled = spec(BusFormat::Classic, 1000.0, XcpTraffic::DEFAULT)
            .daq_bound()
            .unwrap()
            .unwrap();
        assert_eq!(polled.worst_ns(), Some(1_635 * US));
        // 0.8 T >= 675 us and T >= 1,095 us: 913 Hz; with polls T >= 1,635 us: 611 Hz.
        assert_eq!(
            highest_daq_rate_hz(&spec(BusFormat::Classic, 1.0, DAQ_ONLY)),
            Some(913)
        );
        assert_eq!(
            highest_daq_rate_hz(&spec(BusFormat::Classic, 1.0, XcpTraffic::DEFAULT)),
            Some(611)
        );
    }

    /// FD (1/5 Mbit/s): the longest XCP frame (64 bytes, 169.6 us) blocks the exchange
    /// (ends 388.4 and 478 us), one 9-byte DAQ packet (12 on the wire, 64.6 us) per node,
    /// polls of 8-byte frames (56.6 us): 478 + 2 x 64.6 + 4 x 56.6 = 833.6 us.
    #[test]
    fn fd_default_daq_fits_1_khz() {
        let fd = spec(FD, 1000.0, XcpTraffic::DEFAULT);
        let exchange = fd.exchange_bound().unwrap();
        assert_eq!(exchange.blocking_ns, 169_600);
        assert_eq!(exchange.worst_ns, 478_000);
        let daq = fd.daq_bound().unwrap().unwrap();
        assert_eq!(daq.ends_ns, [Some(769_000), Some(833_600)]);
        assert!(daq.on_time());
    }

    #[test]
    fn an_over_large_daq_list_misses_its_period() {
        // 40 words a node: 3 FD packets of up to 61 bytes (64 on the wire).
        let big = spec(
            FD,
            1000.0,
            XcpTraffic {
                poll_rate_hz: 10.0,
                daq_words_per_node: 40,
            },
        );
        assert_eq!(big.xcp.daq_packets_per_event(FD), 3);
        assert!(!big.daq_bound().unwrap().unwrap().on_time());
    }

    /// The bound against the bus simulated frame by frame: Motions at each t0, each Force and
    /// its node's DAQ packets queued C_node after its Motion ends (the packets in FIFO order
    /// behind it: one id), polls of a command and its response per node at random instants,
    /// and lower frames (B) at random instants; the last DAQ packet of each node never ends
    /// later than its bound.
    #[test]
    fn simulated_daq_packets_end_within_the_bound() {
        let mut rng = Rng(0x00da_9b0d_2026);
        for (format, rate, xcp) in [
            (FD, 1000.0, XcpTraffic::DEFAULT),
            (BusFormat::Classic, 600.0, XcpTraffic::DEFAULT),
            (BusFormat::Classic, 900.0, DAQ_ONLY),
            (FD, 1500.0, DAQ_ONLY),
        ] {
            let spec = spec(format, rate, xcp);
            let bound = spec.daq_bound().unwrap().unwrap();
            assert!(bound.on_time(), "{spec:?}");
            let period = bound.period_ns;
            let packets = spec.xcp.daq_packets_per_event(format);
            for _ in 0..20 {
                let worst = simulate_daq(&spec, period, packets, &mut rng);
                for (n, &simulated) in worst.iter().enumerate() {
                    let end = bound.ends_ns[n].unwrap();
                    assert!(simulated <= end, "{spec:?} node {n}: {simulated} > {end}");
                }
            }
        }
    }

    /// Worst end of each node's last DAQ packet, from its exchange start, over 200 exchanges.
    fn simulate_daq(spec: &ExchangeSpec, period: u64, packets: u32, rng: &mut Rng) -> Vec<u64> {
        let exchanges = 200;
        let horizon = exchanges * period + 20 * MS;
        let (c_motion, c_force, c_daq) = (spec.motion_ns(), spec.force_ns(), spec.daq_packet_ns());
        let (c_lower, c_poll) = (spec.lower_ns(), spec.poll_frame_ns());
        let c_node = spec.node_execution_ns();
        let mut jobs = Vec::new();
        let job = |release, id, transmission, origin| Job {
            release,
            id,
            transmission,
            origin,
        };
        let mut at = rng.range(0, 5 * MS);
        while at < horizon {
            jobs.push(job(at, 0x700, c_lower, at));
            at += rng.range(period / 2, 10 * MS);
        }
        if spec.xcp.polls() {
            for n in 0..2u16 {
                let mut at = rng.range(0, spec.poll_period_ns());
                while at < horizon {
                    jobs.push(job(at, 0x200 + n, c_poll, at));
                    at += spec.poll_period_ns();
                }
            }
        }
        for k in 0..exchanges {
            let t0 = 10 * MS + k * period;
            for n in 0..2u16 {
                jobs.push(job(t0, 0x100 + n, c_motion, t0));
            }
        }
        let sent = simulate(jobs, |done| {
            let (id, end, origin) = (done.job.id, done.end, done.job.origin);
            match id {
                0x100..=0x101 => {
                    let queued = end + c_node;
                    let mut answer = vec![job(queued, id + 0x80, c_force, origin)];
                    // The DAQ packets after the Force, in their FIFO's order.
                    for p in 0..u64::from(packets) {
                        answer.push(job(queued + p, id + 0x180, c_daq, origin));
                    }
                    answer
                }
                0x200..=0x201 => vec![job(end, id + 0x80, c_poll, end)],
                _ => Vec::new(),
            }
        });
        let mut worst = vec![0; 2];
        for s in sent.iter().filter(|s| (0x280..=0x281).contains(&s.job.id)) {
            if s.job.origin % period == (10 * MS) % period && s.job.transmission == c_daq {
                let n = usize::from(s.job.id - 0x280);
                worst[n] = worst[n].max(s.end - s.job.origin);
            }
        }
        worst
    }
}
