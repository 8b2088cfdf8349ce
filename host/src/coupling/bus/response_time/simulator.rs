//! A non-preemptive fixed-priority CAN bus simulated frame by frame (tests only): whenever
//! the bus is free, the lowest id among the frames queued by then starts. The analyses' tests
//! check their bounds against it over random sets and phasings.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use super::analysis::Message;

/// One millisecond [ns].
pub(super) const MS: u64 = 1_000_000;
/// One microsecond [ns].
pub(super) const US: u64 = 1_000;

/// A small xorshift generator: deterministic phasings without a dependency.
pub(super) struct Rng(pub(super) u64);

impl Rng {
    pub(super) fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    /// Uniform in `lo..=hi`.
    pub(super) fn range(&mut self, lo: u64, hi: u64) -> u64 {
        lo + self.next() % (hi - lo + 1)
    }
}

/// One frame instance in the simulation.
#[derive(Debug, Clone, Copy)]
pub(super) struct Job {
    /// Instant it is queued [ns].
    pub(super) release: u64,
    pub(super) id: u16,
    pub(super) transmission: u64,
    /// Instant its response time is measured from [ns].
    pub(super) origin: u64,
}

/// A transmitted instance.
#[derive(Debug, Clone, Copy)]
pub(super) struct Sent {
    pub(super) job: Job,
    pub(super) end: u64,
}

/// Non-preemptive fixed-priority CAN bus: whenever the bus is free, the lowest id among the
/// frames queued by then (inclusive) starts; an idle bus starts the next frame at its
/// release. `on_end` may queue new frames (a node answering a Motion).
pub(super) fn simulate(initial: Vec<Job>, mut on_end: impl FnMut(&Sent) -> Vec<Job>) -> Vec<Sent> {
    let mut jobs: Vec<Job> = Vec::new();
    let mut future: BinaryHeap<Reverse<(u64, usize)>> = BinaryHeap::new();
    let mut ready: BinaryHeap<Reverse<(u16, u64, usize)>> = BinaryHeap::new();
    let add = |jobs: &mut Vec<Job>, future: &mut BinaryHeap<_>, job: Job| {
        future.push(Reverse((job.release, jobs.len())));
        jobs.push(job);
    };
    for job in initial {
        add(&mut jobs, &mut future, job);
    }
    let mut free = 0u64;
    let mut sent = Vec::new();
    loop {
        while let Some(&Reverse((release, index))) = future.peek() {
            if release > free {
                break;
            }
            future.pop();
            ready.push(Reverse((jobs[index].id, release, index)));
        }
        let Some(Reverse((_, _, index))) = ready.pop() else {
            match future.peek() {
                Some(&Reverse((release, _))) => {
                    free = release;
                    continue;
                }
                None => break,
            }
        };
        let job = jobs[index];
        let end = free + job.transmission;
        free = end;
        let done = Sent { job, end };
        for new in on_end(&done) {
            add(&mut jobs, &mut future, new);
        }
        sent.push(done);
    }
    sent
}

/// Worst simulated response (end − origin) per id.
pub(super) fn worst_by_id(sent: &[Sent]) -> std::collections::HashMap<u16, u64> {
    let mut worst = std::collections::HashMap::new();
    for s in sent {
        let r = s.end - s.job.origin;
        let entry = worst.entry(s.job.id).or_insert(0);
        *entry = (*entry).max(r);
    }
    worst
}

/// Periodic releases of `messages` over `horizon` ns, each with an offset and a release
/// jitter drawn in `0..=J` (kept below T so a message's instances stay in order).
pub(super) fn periodic_jobs(
    messages: &[Message],
    offsets: &[u64],
    horizon: u64,
    rng: &mut Rng,
) -> Vec<Job> {
    let mut jobs = Vec::new();
    for (m, &offset) in messages.iter().zip(offsets) {
        let mut origin = offset;
        while origin < horizon {
            let jitter = rng.range(0, m.jitter_ns.min(m.period_ns - 1));
            jobs.push(Job {
                release: origin + jitter,
                id: m.id,
                transmission: m.transmission_ns,
                origin,
            });
            origin += m.period_ns;
        }
    }
    jobs
}
