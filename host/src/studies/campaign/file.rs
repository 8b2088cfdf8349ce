//! The campaign file: TOML naming the grid, checked value by value against the model.

use std::collections::HashSet;
use std::hash::Hash;
use std::path::Path;

use clap::ValueEnum;
use serde::{Deserialize, Serialize};

use super::CampaignError;
use crate::config::{Config, ReliefSetting};
use crate::files::input::{read_input_text, InputKind, Links};
use crate::model::iso8608::{check_road_covers, RoadClass};
use crate::studies::tune::Criterion;

/// Most runs one campaign may expand to.
pub const MAX_RUNS: usize = 10_000_000;

/// Largest campaign file read [bytes]: a million seeds and more.
pub const MAX_CAMPAIGN_BYTES: u64 = 16 << 20;

/// A campaign file, as [`read_input_text`] opens it (a link to one is followed).
const CAMPAIGN_FILE: InputKind = InputKind {
    what: "a campaign file",
    max_bytes: MAX_CAMPAIGN_BYTES,
    links: Links::Follow,
};

/// The file as written: every list of the grid; speeds, masses and valve time constants
/// default to the configuration's single value.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CampaignToml {
    tuning_factors: Option<Vec<f64>>,
    relief_pressures_pa: Option<Vec<f64>>,
    road_classes: Vec<RoadClass>,
    seeds: Vec<u64>,
    speeds_m_s: Option<Vec<f64>>,
    sprung_masses_kg: Option<Vec<f64>>,
    valve_time_constants_s: Option<Vec<f64>>,
    durations_s: Vec<f64>,
    criterion: Option<String>,
}

/// A checked campaign: the axes of its grid, each in the file's order.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Campaign {
    /// Relief settings (all tuning factors, or all relief pressures).
    pub settings: Vec<ReliefSetting>,
    /// ISO 8608 classes of the random roads.
    pub road_classes: Vec<RoadClass>,
    /// Seeds of the random roads.
    pub seeds: Vec<u64>,
    /// Forward speeds [m/s].
    pub speeds_m_s: Vec<f64>,
    /// Sprung masses of the half-car [kg].
    pub sprung_masses_kg: Vec<f64>,
    /// Relief-valve time constants [s] (0: the ideal valve).
    pub valve_time_constants_s: Vec<f64>,
    /// Simulated durations of a run [s].
    pub durations_s: Vec<f64>,
    /// What the recommendation minimises (a road metric).
    pub criterion: Criterion,
}

impl Campaign {
    /// Reads and checks a campaign file against the configuration `base` it will run on.
    pub fn load(path: &Path, base: &Config) -> Result<Self, CampaignError> {
        let text = read_input_text(path, CAMPAIGN_FILE).map_err(|source| CampaignError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, &path.display().to_string(), base)
    }

    /// Parses and checks campaign TOML; `source_name` names it in errors.
    pub fn parse(text: &str, source_name: &str, base: &Config) -> Result<Self, CampaignError> {
        let raw: CampaignToml = toml::from_str(text).map_err(|e| CampaignError::Parse {
            source_name: source_name.to_string(),
            message: e.message().to_string() + &line_of(text, e.span()),
        })?;
        let check = Check { source_name, base };
        let settings = check.settings(raw.tuning_factors, raw.relief_pressures_pa)?;
        let speeds_m_s = raw.speeds_m_s.unwrap_or(vec![base.road.speed_m_s]);
        let masses = raw
            .sprung_masses_kg
            .unwrap_or(vec![base.half_car.sprung_mass_kg]);
        let taus = raw
            .valve_time_constants_s
            .unwrap_or(vec![base.relief.valve_time_constant_s]);
        let campaign = Self {
            settings,
            road_classes: check.distinct("road_classes", raw.road_classes, |&c| Some(c))?,
            seeds: check.distinct("seeds", raw.seeds, |&seed| Some(seed))?,
            speeds_m_s: check.numbers("speeds_m_s", speeds_m_s, |c, v| c.road.speed_m_s = v)?,
            sprung_masses_kg: check.numbers("sprung_masses_kg", masses, |c, v| {
                c.half_car.sprung_mass_kg = v
            })?,
            valve_time_constants_s: check.numbers("valve_time_constants_s", taus, |c, v| {
                c.relief.valve_time_constant_s = v
            })?,
            durations_s: check.numbers("durations_s", raw.durations_s, |_, _| {})?,
            criterion: check.criterion(raw.criterion.as_deref())?,
        };
        // The size first: it bounds the durations x speeds pairs the next check walks.
        check.size(&campaign)?;
        check.durations(&campaign)?;
        Ok(campaign)
    }

    /// Number of runs of the grid (the product of the list lengths).
    pub fn run_count(&self) -> usize {
        [
            self.settings.len(),
            self.sprung_masses_kg.len(),
            self.valve_time_constants_s.len(),
            self.speeds_m_s.len(),
            self.road_classes.len(),
            self.seeds.len(),
            self.durations_s.len(),
        ]
        .iter()
        .try_fold(1usize, |n, &len| n.checked_mul(len))
        .unwrap_or(usize::MAX)
    }
}

/// What makes two numbers of a list the same value: their bits, with -0 as 0 (they compare
/// equal); NaN has none (it equals nothing, and is refused as not finite).
fn number_key(value: f64) -> Option<u64> {
    (!value.is_nan()).then(|| (value + 0.0).to_bits())
}

/// " (line N)" for a parser error's span.
fn line_of(text: &str, span: Option<std::ops::Range<usize>>) -> String {
    span.map(|s| {
        let line = text[..s.start.min(text.len())].matches('\n').count() + 1;
        format!(" (line {line})")
    })
    .unwrap_or_default()
}

/// The checks of one file, naming it in errors.
struct Check<'a> {
    source_name: &'a str,
    base: &'a Config,
}

impl Check<'_> {
    fn invalid(&self, key: impl Into<String>, reason: impl Into<String>) -> CampaignError {
        CampaignError::Invalid {
            source_name: self.source_name.to_string(),
            key: key.into(),
            reason: reason.into(),
        }
    }

    /// A list must not be empty nor name a value twice. Values are compared by `key` (equal
    /// keys, equal values; a value without a key equals nothing), in one pass over a hash set:
    /// a list of 400,000 seeds is checked in milliseconds.
    fn distinct<T: std::fmt::Debug, K: Hash + Eq>(
        &self,
        list: &str,
        values: Vec<T>,
        key: impl Fn(&T) -> Option<K>,
    ) -> Result<Vec<T>, CampaignError> {
        if values.is_empty() {
            return Err(self.invalid(list, "must not be empty"));
        }
        let mut seen = HashSet::with_capacity(values.len());
        for (i, v) in values.iter().enumerate() {
            if key(v).is_some_and(|k| !seen.insert(k)) {
                return Err(self.invalid(format!("{list}[{i}]"), format!("repeats {v:?}")));
            }
        }
        Ok(values)
    }

    /// Finite, distinct values (durations, speeds and masses > 0, time constants >= 0),
    /// each accepted by the model when laid over the configuration by `apply`.
    fn numbers(
        &self,
        key: &str,
        values: Vec<f64>,
        apply: impl Fn(&mut Config, f64),
    ) -> Result<Vec<f64>, CampaignError> {
        let values = self.distinct(key, values, |&v| number_key(v))?;
        let zero_allowed = key == "valve_time_constants_s";
        for (i, &v) in values.iter().enumerate() {
            let in_range = if zero_allowed { v >= 0.0 } else { v > 0.0 };
            if !v.is_finite() || !in_range {
                let bound = if zero_allowed { ">= 0" } else { "> 0" };
                let reason = format!("must be finite and {bound}, got {v}");
                return Err(self.invalid(format!("{key}[{i}]"), reason));
            }
            let mut config = *self.base;
            apply(&mut config, v);
            config.validate(&format!("campaign {} ({key}[{i}])", self.source_name))?;
        }
        Ok(values)
    }

    /// Exactly one of the two setting lists.
    fn settings(
        &self,
        factors: Option<Vec<f64>>,
        pressures: Option<Vec<f64>>,
    ) -> Result<Vec<ReliefSetting>, CampaignError> {
        match (factors, pressures) {
            (Some(tf), None) => {
                let tf = self.numbers("tuning_factors", tf, |c, v| {
                    *c = c.with_relief(ReliefSetting::TuningFactor(v))
                })?;
                Ok(tf.into_iter().map(ReliefSetting::TuningFactor).collect())
            }
            (None, Some(pa)) => {
                let pa = self.numbers("relief_pressures_pa", pa, |c, v| {
                    *c = c.with_relief(ReliefSetting::ReliefPressure(v))
                })?;
                Ok(pa.into_iter().map(ReliefSetting::ReliefPressure).collect())
            }
            (Some(_), Some(_)) => Err(self.invalid(
                "tuning_factors",
                "and relief_pressures_pa are both given: a campaign sweeps one of them",
            )),
            (None, None) => Err(self.invalid(
                "tuning_factors",
                "missing: give tuning_factors or relief_pressures_pa",
            )),
        }
    }

    /// A road metric of the tune criteria (default: W_k RMS).
    fn criterion(&self, text: Option<&str>) -> Result<Criterion, CampaignError> {
        let Some(text) = text else {
            return Ok(Criterion::WkRms);
        };
        let road = "wk-rms, rms-accel, peak-accel or peak-heave";
        match Criterion::from_str(text, false) {
            Ok(Criterion::PeakTransmissibility | Criterion::HfTransmissibility) => Err(self
                .invalid(
                    "criterion",
                    format!(
                        "'{text}' needs the harmonic input; a campaign runs random roads: {road}"
                    ),
                )),
            Ok(c) => Ok(c),
            Err(_) => Err(self.invalid("criterion", format!("'{text}' is not one of {road}"))),
        }
    }

    /// Every run must reach the road input, stay within the run-size limit and within the
    /// generated road.
    fn durations(&self, campaign: &Campaign) -> Result<(), CampaignError> {
        let road = &self.base.road;
        for (i, &duration_s) in campaign.durations_s.iter().enumerate() {
            let key = format!("durations_s[{i}]");
            self.base.check_run_size(
                duration_s,
                &format!("campaign {} ({key})", self.source_name),
            )?;
            for &speed_m_s in &campaign.speeds_m_s {
                let reached_at_s = road.initial_distance_m / speed_m_s;
                if duration_s <= reached_at_s {
                    let reason = format!(
                        "= {duration_s} s ends before the road reaches the front wheel at \
                         {speed_m_s} m/s (t = {reached_at_s:.4} s)"
                    );
                    return Err(self.invalid(key, reason));
                }
                check_road_covers(road.random_length_m, speed_m_s, duration_s)
                    .map_err(|e| self.invalid(&key, format!("= {e}")))?;
            }
        }
        Ok(())
    }

    fn size(&self, campaign: &Campaign) -> Result<(), CampaignError> {
        let runs = campaign.run_count();
        if runs > MAX_RUNS {
            let reason = format!("make {runs} runs with the other lists, more than {MAX_RUNS}");
            return Err(self.invalid("the lists", reason));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
tuning_factors = [1.0, 1.5]
road_classes = ["B", "C"]
seeds = [1, 2]
durations_s = [2.0]
"#;

    fn error(text: &str) -> String {
        Campaign::parse(text, "c.toml", &Config::default())
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn a_good_file_takes_the_configuration_for_what_it_leaves_out() {
        let c = Campaign::parse(GOOD, "c.toml", &Config::default()).unwrap();
        assert_eq!(c.run_count(), 8);
        assert_eq!(
            c.sprung_masses_kg,
            [Config::default().half_car.sprung_mass_kg]
        );
        assert_eq!(c.criterion, Criterion::WkRms);
    }

    #[test]
    fn an_unknown_key_is_named() {
        let e = error(&format!("{GOOD}\nspeed = 3\n"));
        assert!(
            e.starts_with("campaign c.toml: unknown field `speed`"),
            "{e}"
        );
        assert!(e.contains("line 7"), "{e}");
    }

    #[test]
    fn an_empty_list_is_refused() {
        let e = error(&GOOD.replace("seeds = [1, 2]", "seeds = []"));
        assert_eq!(e, "campaign c.toml: seeds must not be empty");
    }

    #[test]
    fn a_negative_duration_is_refused() {
        let e = error(&GOOD.replace("[2.0]", "[2.0, -1.0]"));
        assert_eq!(
            e,
            "campaign c.toml: durations_s[1] must be finite and > 0, got -1"
        );
    }

    #[test]
    fn nan_is_refused() {
        let e = error(&format!("{GOOD}sprung_masses_kg = [240.0, nan]\n"));
        assert_eq!(
            e,
            "campaign c.toml: sprung_masses_kg[1] must be finite and > 0, got NaN"
        );
    }

    #[test]
    fn a_repeated_value_is_refused() {
        let e = error(&GOOD.replace("[1, 2]", "[1, 1]"));
        assert_eq!(e, "campaign c.toml: seeds[1] repeats 1");
    }

    #[test]
    fn the_first_repeat_of_a_long_list_is_named_by_its_index() {
        let seeds: Vec<String> = (0..50_000).chain([17, 3]).map(|s| s.to_string()).collect();
        let e = error(&GOOD.replace("[1, 2]", &format!("[{}]", seeds.join(", "))));
        assert_eq!(e, "campaign c.toml: seeds[50000] repeats 17");
        let classes = error(&GOOD.replace(r#"["B", "C"]"#, r#"["B", "C", "D", "C"]"#));
        assert_eq!(classes, "campaign c.toml: road_classes[3] repeats C");
    }

    #[test]
    fn minus_zero_repeats_zero_and_nan_repeats_nothing() {
        let e = error(&format!(
            "{GOOD}valve_time_constants_s = [0.0, 0.001, -0.0]\n"
        ));
        assert_eq!(e, "campaign c.toml: valve_time_constants_s[2] repeats -0.0");
        let e = error(&format!("{GOOD}sprung_masses_kg = [nan, nan]\n"));
        assert!(e.contains("sprung_masses_kg[0] must be finite"), "{e}");
    }

    #[test]
    fn both_or_neither_setting_list_is_refused() {
        let both = error(&format!("{GOOD}relief_pressures_pa = [5e5]\n"));
        assert!(both.contains("both given"), "{both}");
        let neither = error(&GOOD.replace("tuning_factors = [1.0, 1.5]", ""));
        assert!(neither.contains("missing"), "{neither}");
    }

    #[test]
    fn a_harmonic_criterion_is_refused() {
        let e = error(&format!("{GOOD}criterion = \"peak-transmissibility\"\n"));
        assert!(e.contains("needs the harmonic input"), "{e}");
        let e = error(&format!("{GOOD}criterion = \"comfort\"\n"));
        assert!(e.contains("'comfort' is not one of"), "{e}");
    }

    #[test]
    fn a_value_the_model_refuses_is_named_with_its_position() {
        let pressures = "relief_pressures_pa = [5e5, 1e39]";
        let e = error(&GOOD.replace("tuning_factors = [1.0, 1.5]", pressures));
        assert!(
            e.starts_with("config campaign c.toml (relief_pressures_pa[1]): "),
            "{e}"
        );
        assert!(e.contains("too large for the node's f32"), "{e}");
    }

    #[test]
    fn a_run_longer_than_the_road_is_refused() {
        let e = error(&GOOD.replace("[2.0]", "[60.0]"));
        assert!(e.contains("more than the generated road"), "{e}");
    }
}
