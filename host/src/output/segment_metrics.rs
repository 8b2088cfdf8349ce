//! The metrics of docs/design.md §3.5 from a continuous run's segments: every peak read off
//! each step's interpolant where it is, not on a grid (`output::segment_peaks`), the RMS
//! acceleration integrated exactly over the interpolant, and the W_k-weighted RMS and settling
//! times from samples of the interpolant at the exchange period (as the sampled-data run takes
//! them).

use crate::coupling::continuous::adaptive::Interpolant;
use crate::coupling::continuous::{Point, Segment, SegmentObserver};
use crate::model::{BodyStateIndices, LinearStrutMotions};
use crate::output::metrics::{settling_time_s, Metrics, WeightedRms};
use crate::output::segment_peaks::SegmentPeaks;
use crate::output::trace::MAX_TRACE_ROWS;

/// Gauss-Legendre nodes and weights on [0, 1], four points (exact for degree 7: the squared
/// acceleration of a quartic interpolant has degree 6).
const GAUSS_NODES: [f64; 4] = [
    0.069_431_844_202_973_71,
    0.330_009_478_207_571_9,
    0.669_990_521_792_428_1,
    0.930_568_155_797_026_3,
];
const GAUSS_WEIGHTS: [f64; 4] = [
    0.173_927_422_568_726_93,
    0.326_072_577_431_273_07,
    0.326_072_577_431_273_07,
    0.173_927_422_568_726_93,
];

/// Collects the metrics of a continuous run of plant `P`: its peaks, and the RMS, W_k and
/// settling figures.
#[derive(Debug, Clone)]
pub struct SegmentMetrics<'a, P, const D: usize, const S: usize> {
    peaks: SegmentPeaks<'a, P, D, S>,
    sample_period_s: f64,
    next_sample: u64,
    /// Every how many samples one is kept for the settling times.
    keep_every: u64,
    accel_square_integral: f64,
    integrated_s: f64,
    weighted: WeightedRms,
    sample_times_s: Vec<f64>,
    heave_samples_m: Vec<f64>,
    pitch_samples_rad: Vec<f64>,
}

impl<'a, P: LinearStrutMotions<D, S>, const D: usize, const S: usize> SegmentMetrics<'a, P, D, S> {
    /// Metrics of a run of `plant` with the W_k filter and the settling times sampled every
    /// `sample_period_s`.
    pub fn new(plant: &'a P, sample_period_s: f64) -> Self {
        Self {
            peaks: SegmentPeaks::new(plant),
            sample_period_s,
            next_sample: 0,
            keep_every: 1,
            accel_square_integral: 0.0,
            integrated_s: 0.0,
            weighted: WeightedRms::default(),
            sample_times_s: Vec::new(),
            heave_samples_m: Vec::new(),
            pitch_samples_rad: Vec::new(),
        }
    }

    /// The metrics of the run so far; settling towards `final_heave_m`.
    pub fn metrics(&self, final_heave_m: f64) -> Metrics {
        let rms = if self.integrated_s > 0.0 {
            (self.accel_square_integral / self.integrated_s).sqrt()
        } else {
            0.0
        };
        let peaks = self.peaks.peaks();
        let struts = peaks.strut_metrics(P::STRUT_NAMES);
        Metrics {
            peak_heave_m: peaks.heave_m,
            peak_pitch_rad: peaks.pitch_rad,
            peak_heave_accel_m_s2: peaks.heave_accel_m_s2,
            rms_heave_accel_m_s2: rms,
            wk_rms_heave_accel_m_s2: self.weighted.rms(),
            heave_settling_time_s: settling_time_s(
                &self.sample_times_s,
                &self.heave_samples_m,
                final_heave_m,
            ),
            pitch_settling_time_s: settling_time_s(
                &self.sample_times_s,
                &self.pitch_samples_rad,
                0.0,
            ),
            struts,
        }
    }

    fn samples(&mut self, dense: &Interpolant<D>, end_s: f64, indices: BodyStateIndices) {
        loop {
            let t = self.next_sample as f64 * self.sample_period_s;
            if t > end_s {
                break;
            }
            let theta = (t - dense.t0_s) / dense.h_s;
            let accel = dense.component_rate(indices.heave_velocity, theta);
            self.weighted.push(t, accel);
            if self.next_sample % self.keep_every == 0 {
                self.sample_times_s.push(t);
                self.heave_samples_m
                    .push(dense.component(indices.heave, theta));
                let pitch = indices.pitch.map_or(0.0, |i| dense.component(i, theta));
                self.pitch_samples_rad.push(pitch);
                self.thin_settling_samples();
            }
            self.next_sample += 1;
        }
    }

    /// Keeps the settling samples bounded as the trace keeps its rows: past
    /// [`MAX_TRACE_ROWS`] every other one is dropped and the interval doubled.
    fn thin_settling_samples(&mut self) {
        if self.sample_times_s.len() <= MAX_TRACE_ROWS {
            return;
        }
        for samples in [
            &mut self.sample_times_s,
            &mut self.heave_samples_m,
            &mut self.pitch_samples_rad,
        ] {
            let mut index = 0;
            samples.retain(|_| {
                index += 1;
                index % 2 == 1
            });
        }
        self.keep_every *= 2;
    }
}

impl<P: LinearStrutMotions<D, S>, const D: usize, const S: usize> SegmentObserver<D, S>
    for SegmentMetrics<'_, P, D, S>
{
    fn start(&mut self, start: &Point<D, S>) {
        self.peaks.start(start);
    }

    fn segment(&mut self, segment: &Segment<'_, D, S>, sample: &dyn Fn(f64) -> Point<D, S>) {
        self.peaks.segment(segment, sample);
        let dense = segment.interpolant;
        let theta_end = segment.theta_end;
        let indices = P::BODY_STATES;
        let velocity = indices.heave_velocity;
        let mean_square: f64 = GAUSS_NODES
            .iter()
            .zip(GAUSS_WEIGHTS)
            .map(|(node, weight)| weight * dense.component_rate(velocity, node * theta_end).powi(2))
            .sum();
        let length_s = dense.h_s * theta_end;
        self.accel_square_integral += mean_square * length_s;
        self.integrated_s += length_s;
        self.samples(dense, segment.end.time_s, indices);
    }
}
