//! What a result file holds: a header naming the campaign, the build and the shard, then one
//! JSON line per finished run.

use serde::{Deserialize, Serialize};

use super::grid::RunInputs;
use crate::output::metrics::Metrics;
use crate::studies::tune::Criterion;

/// The first line of a result file.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShardHeader {
    /// Content hash of the campaign and its configuration.
    pub campaign_hash: String,
    /// The code version that computed the runs.
    pub code_version: String,
    /// K of `--shard K/N`.
    pub shard: usize,
    /// N.
    pub shards: usize,
    /// Runs in the whole campaign.
    pub runs_total: usize,
}

/// The metrics of one random-road run; a value that came out NaN or infinite is `None`
/// (`null`), as tune.csv leaves such values out.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunMetrics {
    /// Peak |x| of the C.G. [m].
    pub peak_heave_m: Option<f64>,
    /// Peak |theta| [rad].
    pub peak_pitch_rad: Option<f64>,
    /// Peak |x''| of the C.G. [m/s^2].
    pub peak_heave_accel_m_s2: Option<f64>,
    /// RMS of x'' [m/s^2].
    pub rms_heave_accel_m_s2: Option<f64>,
    /// ISO 2631-1 W_k-weighted RMS of x'' [m/s^2].
    pub wk_rms_heave_accel_m_s2: Option<f64>,
    /// Peak |F_D| of the front strut [N].
    pub peak_damper_force_front_n: Option<f64>,
    /// Peak |F_D| of the rear strut [N].
    pub peak_damper_force_rear_n: Option<f64>,
}

/// The metric names, in the order of the CSV's columns.
pub const METRIC_NAMES: [&str; 7] = [
    "peak_heave_m",
    "peak_pitch_rad",
    "peak_heave_accel_m_s2",
    "rms_heave_accel_m_s2",
    "wk_rms_heave_accel_m_s2",
    "peak_damper_force_front_n",
    "peak_damper_force_rear_n",
];

impl RunMetrics {
    /// From a half-car run's metrics.
    pub fn from_metrics(m: &Metrics) -> Self {
        let finite = |v: f64| v.is_finite().then_some(v);
        let force = |i: usize| m.struts.get(i).and_then(|s| finite(s.peak_damper_force_n));
        Self {
            peak_heave_m: finite(m.peak_heave_m),
            peak_pitch_rad: finite(m.peak_pitch_rad),
            peak_heave_accel_m_s2: finite(m.peak_heave_accel_m_s2),
            rms_heave_accel_m_s2: finite(m.rms_heave_accel_m_s2),
            wk_rms_heave_accel_m_s2: finite(m.wk_rms_heave_accel_m_s2),
            peak_damper_force_front_n: force(0),
            peak_damper_force_rear_n: force(1),
        }
    }

    /// The values in the order of [`METRIC_NAMES`].
    pub fn values(&self) -> [Option<f64>; 7] {
        [
            self.peak_heave_m,
            self.peak_pitch_rad,
            self.peak_heave_accel_m_s2,
            self.rms_heave_accel_m_s2,
            self.wk_rms_heave_accel_m_s2,
            self.peak_damper_force_front_n,
            self.peak_damper_force_rear_n,
        ]
    }

    /// The value `criterion` judges by (`None` for the harmonic criteria).
    pub fn judged_by(&self, criterion: Criterion) -> Option<f64> {
        match criterion {
            Criterion::WkRms => self.wk_rms_heave_accel_m_s2,
            Criterion::RmsAccel => self.rms_heave_accel_m_s2,
            Criterion::PeakAccel => self.peak_heave_accel_m_s2,
            Criterion::PeakHeave => self.peak_heave_m,
            Criterion::PeakTransmissibility | Criterion::HfTransmissibility => None,
        }
    }
}

/// One finished run: its index in the run list, what it varied, and its metrics or why it
/// failed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunRecord {
    /// Position in the run list.
    pub index: usize,
    /// The run's values.
    pub inputs: RunInputs,
    /// Its metrics (`None` if it failed).
    pub metrics: Option<RunMetrics>,
    /// Why it failed (bottomed out, say).
    pub error: Option<String>,
}

impl RunRecord {
    /// Why no run could have written this record, if none could: a run gives either metrics
    /// or a non-empty error, never both nor neither, and metrics that are magnitudes (>= 0,
    /// finite; the damper forces within the node's f32).
    pub fn implausibility(&self) -> Option<String> {
        let metrics = match (&self.metrics, &self.error) {
            (Some(metrics), None) => metrics,
            (None, Some(error)) if !error.trim().is_empty() => return None,
            (None, Some(_)) => return Some("an empty error".into()),
            (Some(_), Some(_)) => return Some("both metrics and an error".into()),
            (None, None) => return Some("neither metrics nor an error".into()),
        };
        METRIC_NAMES
            .iter()
            .zip(metrics.values())
            .find_map(|(name, value)| {
                let value = value?;
                let ceiling = if name.starts_with("peak_damper_force") {
                    f64::from(f32::MAX)
                } else {
                    f64::MAX
                };
                (!(0.0..=ceiling).contains(&value)).then(|| {
                    format!("{name} is {value:e}, not a value a run gives (finite and >= 0)")
                })
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ReliefSetting;
    use crate::model::iso8608::RoadClass;

    #[test]
    fn a_record_reads_back_bit_for_bit() {
        let m = 0.1f64 + 0.2;
        let record = RunRecord {
            index: 3,
            inputs: RunInputs {
                setting: ReliefSetting::TuningFactor(1.0 / 3.0),
                road_class: RoadClass::C,
                seed: u64::MAX,
                speed_m_s: 11.11,
                sprung_mass_kg: 240.0,
                valve_time_constant_s: 0.0,
                duration_s: 2.0,
            },
            metrics: Some(RunMetrics {
                peak_heave_m: Some(m),
                peak_pitch_rad: Some(f64::MIN_POSITIVE),
                peak_heave_accel_m_s2: Some(1e300 / 7.0),
                rms_heave_accel_m_s2: None,
                wk_rms_heave_accel_m_s2: Some(2.0f64.sqrt()),
                peak_damper_force_front_n: Some(5e-324),
                peak_damper_force_rear_n: Some(123_456.789 + 1e-9),
            }),
            error: None,
        };
        let line = serde_json::to_string(&record).unwrap();
        let back: RunRecord = serde_json::from_str(&line).unwrap();
        assert_eq!(back, record);
        let bits = |r: &RunRecord| r.metrics.unwrap().values().map(|v| v.map(f64::to_bits));
        assert_eq!(bits(&back), bits(&record));
    }

    #[test]
    fn only_records_a_run_can_write_are_plausible() {
        let good = RunRecord {
            index: 0,
            inputs: RunInputs {
                setting: ReliefSetting::TuningFactor(1.0),
                road_class: RoadClass::C,
                seed: 1,
                speed_m_s: 11.11,
                sprung_mass_kg: 240.0,
                valve_time_constant_s: 0.0,
                duration_s: 2.0,
            },
            metrics: Some(RunMetrics {
                peak_heave_m: Some(0.02),
                peak_pitch_rad: Some(0.01),
                peak_heave_accel_m_s2: Some(3.0),
                rms_heave_accel_m_s2: None,
                wk_rms_heave_accel_m_s2: Some(1.2),
                peak_damper_force_front_n: Some(0.0),
                peak_damper_force_rear_n: Some(900.0),
            }),
            error: None,
        };
        assert_eq!(good.implausibility(), None);
        let failed = RunRecord {
            metrics: None,
            error: Some("bottomed out".into()),
            ..good.clone()
        };
        assert_eq!(failed.implausibility(), None);
        let with = |change: &dyn Fn(&mut RunRecord)| {
            let mut record = good.clone();
            change(&mut record);
            record.implausibility().unwrap_or_default()
        };
        let metric = |change: &dyn Fn(&mut RunMetrics)| {
            with(&|r: &mut RunRecord| change(r.metrics.as_mut().unwrap()))
        };
        assert_eq!(
            metric(&|m| m.wk_rms_heave_accel_m_s2 = Some(-1e300)),
            "wk_rms_heave_accel_m_s2 is -1e300, not a value a run gives (finite and >= 0)"
        );
        assert!(metric(&|m| m.peak_damper_force_rear_n = Some(1e39)).contains("rear_n is 1e39"));
        assert_eq!(with(&|r| r.metrics = None), "neither metrics nor an error");
        assert_eq!(
            with(&|r| r.error = Some("x".into())),
            "both metrics and an error"
        );
        assert_eq!(
            with(&|r| {
                r.metrics = None;
                r.error = Some(" ".into());
            }),
            "an empty error"
        );
    }
}
