//! What a campaign writes, from its run records in index order: the table of settings, the
//! recommendation, campaign.csv, metrics.json and campaign.png. A whole run and a merge of
//! shards call this with the same records, so their files are byte-identical.

use std::io::Write;
use std::path::Path;

use serde::Serialize;

use super::file::Campaign;
use super::record::{RunRecord, METRIC_NAMES};
use crate::config::{Config, ReliefSetting};
use crate::files::output::create_new;
use crate::model::iso8608::RoadClass;
use crate::output::output_dir::{write_json, OutputDir, WriteError};
use crate::output::plot::{draw_panels, Panel, Series};
use crate::output::tables::number_cell;
use crate::studies::tune::Criterion;
use crate::warning::warn;

/// The mean of the criterion over one road class's runs of a setting.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClassScore {
    /// The class.
    pub road_class: RoadClass,
    /// Mean of the criterion (`None` if no run defines it).
    pub score: Option<f64>,
}

/// One setting over all its runs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SettingSummary {
    /// The setting.
    pub setting: ReliefSetting,
    /// Resulting (P12)_0 front and rear on the configuration [Pa].
    pub relief_pressure_pa: [f64; 2],
    /// Its finished runs.
    pub runs: usize,
    /// Of these, the failed ones.
    pub failed_runs: usize,
    /// Mean of the criterion over the runs that define it.
    pub score: Option<f64>,
    /// The same per road class.
    pub by_road_class: Vec<ClassScore>,
}

#[derive(Default, Clone, Copy)]
struct Mean {
    sum: f64,
    count: usize,
}

impl Mean {
    fn add(&mut self, value: Option<f64>) {
        if let Some(v) = value {
            self.sum += v;
            self.count += 1;
        }
    }

    fn value(self) -> Option<f64> {
        (self.count > 0).then(|| self.sum / self.count as f64)
    }
}

/// Summaries per setting of `records` (ascending by index; the sums run in that order).
pub fn summarize(
    campaign: &Campaign,
    config: &Config,
    records: &[RunRecord],
) -> Vec<SettingSummary> {
    let per_setting = campaign.run_count() / campaign.settings.len();
    let classes = &campaign.road_classes;
    let mut rows: Vec<(usize, usize, Mean, Vec<Mean>)> =
        vec![
            (0, 0, Mean::default(), vec![Mean::default(); classes.len()]);
            campaign.settings.len()
        ];
    for r in records {
        let (runs, failed, all, by_class) = &mut rows[r.index / per_setting];
        *runs += 1;
        *failed += usize::from(r.error.is_some());
        let value = r.metrics.and_then(|m| m.judged_by(campaign.criterion));
        all.add(value);
        if let Some(c) = classes.iter().position(|&c| c == r.inputs.road_class) {
            by_class[c].add(value);
        }
    }
    campaign
        .settings
        .iter()
        .zip(rows)
        .map(|(&setting, (runs, failed_runs, all, by_class))| {
            let c = config.with_relief(setting);
            SettingSummary {
                setting,
                relief_pressure_pa: c.half_car_relief_pressures_pa(),
                runs,
                failed_runs,
                score: all.value(),
                by_road_class: classes
                    .iter()
                    .zip(by_class)
                    .map(|(&road_class, m)| ClassScore {
                        road_class,
                        score: m.value(),
                    })
                    .collect(),
            }
        })
        .collect()
}

/// The rule of `tune`: the lowest score among settings with every run finished and none
/// failed; ties go to the lower setting.
pub fn recommend(summaries: &[SettingSummary], per_setting: usize) -> Option<usize> {
    summaries
        .iter()
        .enumerate()
        .filter(|(_, s)| s.failed_runs == 0 && s.runs == per_setting)
        .filter_map(|(i, s)| s.score.map(|v| (i, v, s.setting.value())))
        .min_by(|a, b| a.1.total_cmp(&b.1).then(a.2.total_cmp(&b.2)))
        .map(|(i, _, _)| i)
}

/// metrics.json of a campaign.
#[derive(Serialize)]
struct CampaignJson<'a> {
    campaign_hash: &'a str,
    code_version: &'a str,
    criterion: Criterion,
    runs_total: usize,
    runs_finished: usize,
    stopped_early: Option<String>,
    recommended: Option<ReliefSetting>,
    settings: &'a [SettingSummary],
    runs: &'a [RunRecord],
}

/// What a campaign's outputs are made from.
#[derive(Debug)]
pub struct Results<'a> {
    /// The campaign.
    pub campaign: &'a Campaign,
    /// Its configuration.
    pub config: &'a Config,
    /// Its content hash.
    pub campaign_hash: &'a str,
    /// The code version of its runs.
    pub code_version: &'a str,
    /// The finished runs, ascending by index.
    pub records: &'a [RunRecord],
    /// Why not every run finished, if so (nothing is then recommended).
    pub stopped_early: Option<String>,
}

/// Prints the table and the verdict to `out` and writes the files into `output`; true if a
/// setting was recommended.
pub fn write_outputs(
    results: &Results<'_>,
    output: &mut OutputDir,
    out: &mut impl Write,
) -> Result<bool, super::CampaignError> {
    let campaign = results.campaign;
    let summaries = summarize(campaign, results.config, results.records);
    let per_setting = campaign.run_count() / campaign.settings.len();
    let best = match results.stopped_early {
        Some(_) => None,
        None => recommend(&summaries, per_setting),
    };
    writeln!(out, "{}", table(campaign, &summaries, best))?;
    match (&results.stopped_early, best) {
        (Some(reason), _) => writeln!(
            out,
            "stopped early: {reason} after {} of {} runs; no setting is recommended",
            results.records.len(),
            campaign.run_count()
        )?,
        (None, Some(i)) => writeln!(
            out,
            "recommended by {}: {} (P12_0 front {:.4e} Pa, rear {:.4e} Pa)",
            campaign.criterion.name(),
            describe(summaries[i].setting),
            summaries[i].relief_pressure_pa[0],
            summaries[i].relief_pressure_pa[1]
        )?,
        (None, None) => writeln!(
            out,
            "no setting can be recommended by {}: every setting failed a run or none defines the metric",
            campaign.criterion.name()
        )?,
    }
    let csv = output.file("campaign.csv")?;
    write_csv(&csv, results.records)?;
    writeln!(out, "wrote {}", csv.display())?;
    let json = output.file("metrics.json")?;
    let file = CampaignJson {
        campaign_hash: results.campaign_hash,
        code_version: results.code_version,
        criterion: campaign.criterion,
        runs_total: campaign.run_count(),
        runs_finished: results.records.len(),
        stopped_early: results.stopped_early.clone(),
        recommended: best.map(|i| summaries[i].setting),
        settings: &summaries,
        runs: results.records,
    };
    write_json(&json, &file)?;
    writeln!(out, "wrote {}", json.display())?;
    let png = output.file("campaign.png")?;
    match draw_panels(
        &png,
        &[panel(campaign, &summaries)],
        sweep_label(campaign),
        false,
    ) {
        Ok(()) => writeln!(out, "wrote {}", png.display())?,
        Err(err) => warn(&format!("warning: no plot: {err}")),
    }
    Ok(results.stopped_early.is_some() || best.is_some())
}

fn describe(setting: ReliefSetting) -> String {
    match setting {
        ReliefSetting::TuningFactor(tf) => format!("tf = {tf:.3}"),
        ReliefSetting::ReliefPressure(p) => format!("P12_0 = {p:.4e} Pa"),
    }
}

fn sweep_label(campaign: &Campaign) -> &'static str {
    match campaign.settings.first() {
        Some(ReliefSetting::ReliefPressure(_)) => "relief pressure P12_0 [Pa]",
        _ => "tuning factor tf [-]",
    }
}

fn cell(value: Option<f64>) -> String {
    value.map_or_else(|| "-".to_string(), number_cell)
}

fn table(campaign: &Campaign, summaries: &[SettingSummary], best: Option<usize>) -> String {
    let criterion = campaign.criterion.name();
    let mut text = format!("{:<22} {:>12} {criterion:>12}", "setting", "P12_0 front");
    for class in &campaign.road_classes {
        text.push_str(&format!(" {:>9}", format!("class {}", class.name())));
    }
    text.push_str(&format!(" {:>8} {:>7}\n", "runs", "failed"));
    for (i, s) in summaries.iter().enumerate() {
        let mark = if Some(i) == best { " <- best" } else { "" };
        let label = format!("{}{mark}", describe(s.setting));
        let score = cell(s.score);
        text.push_str(&format!(
            "{label:<22} {:>12.4e} {score:>12}",
            s.relief_pressure_pa[0]
        ));
        for c in &s.by_road_class {
            text.push_str(&format!(" {:>9}", cell(c.score)));
        }
        text.push_str(&format!(" {:>8} {:>7}\n", s.runs, s.failed_runs));
    }
    text
}

fn panel(campaign: &Campaign, summaries: &[SettingSummary]) -> Panel {
    let points = |pick: &dyn Fn(&SettingSummary) -> Option<f64>| -> Vec<(f64, f64)> {
        summaries
            .iter()
            .filter_map(|s| pick(s).map(|v| (s.setting.value(), v)))
            .collect()
    };
    let mut series = vec![Series {
        label: "all runs".into(),
        points: points(&|s| s.score),
    }];
    for (c, class) in campaign.road_classes.iter().enumerate() {
        series.push(Series {
            label: format!("class {}", class.name()),
            points: points(&|s| s.by_road_class[c].score),
        });
    }
    series.retain(|s| !s.points.is_empty());
    let unit = match campaign.criterion {
        Criterion::PeakHeave => "m",
        _ => "m/s^2",
    };
    Panel {
        title: format!(
            "{}: mean over the runs of each setting",
            campaign.criterion.name()
        ),
        x_label: None,
        y_label: format!("[{unit}]"),
        series,
    }
}

/// campaign.csv: one row per run (metrics as in tune.csv, `{:.6e}`; a value not finite, or
/// of a failed run, is empty).
fn write_csv(path: &Path, records: &[RunRecord]) -> Result<(), WriteError> {
    let err = |e: csv::Error| WriteError::at(path, e);
    let mut csv = csv::Writer::from_writer(create_new(path)?);
    let mut header = vec![
        "index",
        "tuning_factor",
        "p12_0_pa",
        "road_class",
        "seed",
        "speed_m_s",
        "sprung_mass_kg",
        "valve_time_constant_s",
        "duration_s",
    ];
    header.extend(METRIC_NAMES);
    header.push("error");
    csv.write_record(&header).map_err(err)?;
    for r in records {
        let i = &r.inputs;
        let (tf, pa) = match i.setting {
            ReliefSetting::TuningFactor(tf) => (tf.to_string(), String::new()),
            ReliefSetting::ReliefPressure(pa) => (String::new(), pa.to_string()),
        };
        let mut row = vec![
            r.index.to_string(),
            tf,
            pa,
            i.road_class.name().to_string(),
            i.seed.to_string(),
            i.speed_m_s.to_string(),
            i.sprung_mass_kg.to_string(),
            i.valve_time_constant_s.to_string(),
            i.duration_s.to_string(),
        ];
        let values = r.metrics.map(|m| m.values()).unwrap_or_default();
        row.extend(
            values
                .iter()
                .map(|v| v.map_or_else(String::new, |v| format!("{v:.6e}"))),
        );
        row.push(r.error.clone().unwrap_or_default());
        csv.write_record(&row).map_err(err)?;
    }
    csv.flush().map_err(|e| WriteError::at(path, e))
}
