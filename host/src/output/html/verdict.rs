//! The banner at the top of the page: how the run ended, in one word and its reason.

use super::escape_html;
use crate::output::output_dir::Manifest;

/// How a run ended, as the page says it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Verdict {
    /// Everything asked for was done and written.
    Complete,
    /// Done and written, but degraded (late Force frames held): the reason.
    Degraded(String),
    /// Stopped before its end; what it finished is shown: the reason.
    StoppedEarly(String),
    /// Failed, or never finished: the reason.
    Failed(String),
}

/// The verdict on a run from its manifest, and for manifests of older builds (which did not
/// record degradation) from the `degraded` flags of its `metrics.json`.
pub fn verdict(manifest: Option<&Manifest>, metrics: Option<&serde_json::Value>) -> Verdict {
    let Some(manifest) = manifest else {
        return Verdict::Failed("no readable manifest.json: how the run ended is unknown".into());
    };
    if let Some(error) = &manifest.error {
        return Verdict::Failed(error.clone());
    }
    if let Some(reason) = &manifest.stopped_early {
        return Verdict::StoppedEarly(reason.clone());
    }
    if !manifest.complete {
        return Verdict::Failed("the run did not finish (no completion marker)".into());
    }
    if let Some(reason) = &manifest.degraded {
        return Verdict::Degraded(reason.clone());
    }
    let degraded_runs: Vec<&str> = metrics
        .and_then(|m| m.get("runs"))
        .and_then(|r| r.as_array())
        .into_iter()
        .flatten()
        .filter(|r| r["bus"]["degraded"] == serde_json::Value::Bool(true))
        .map(|r| r["damper"].as_str().unwrap_or("?"))
        .collect();
    if degraded_runs.is_empty() {
        Verdict::Complete
    } else {
        Verdict::Degraded(format!(
            "late Force frames held in the {} run(s)",
            degraded_runs.join(", ")
        ))
    }
}

/// The banner of [`verdict`].
pub fn banner(manifest: Option<&Manifest>, metrics: Option<&serde_json::Value>) -> String {
    let (class, word, reason) = match verdict(manifest, metrics) {
        Verdict::Complete => ("complete", "Complete", String::new()),
        Verdict::Degraded(reason) => ("degraded", "Degraded", reason),
        Verdict::StoppedEarly(reason) => ("stopped", "Stopped early", reason),
        Verdict::Failed(reason) => ("failed", "Failed", reason),
    };
    let reason = if reason.is_empty() {
        ": every output written".to_string()
    } else {
        format!(": {}", escape_html(&reason))
    };
    format!("<div class=\"verdict {class}\" id=\"verdict\">{word}{reason}</div>")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn manifest() -> Manifest {
        Manifest {
            command: "run".into(),
            arguments: vec![],
            started_unix_s: 0,
            tool: None,
            machine: None,
            coupling: None,
            complete: true,
            degraded: None,
            stopped_early: None,
            error: None,
            files: vec![],
        }
    }

    #[test]
    fn each_end_has_its_verdict() {
        let mut m = manifest();
        assert_eq!(verdict(Some(&m), None), Verdict::Complete);
        m.degraded = Some("34 late".into());
        assert_eq!(verdict(Some(&m), None), Verdict::Degraded("34 late".into()));
        m.stopped_early = Some("SIGINT".into());
        assert_eq!(
            verdict(Some(&m), None),
            Verdict::StoppedEarly("SIGINT".into())
        );
        m.error = Some("bottomed out".into());
        assert_eq!(
            verdict(Some(&m), None),
            Verdict::Failed("bottomed out".into())
        );
    }

    #[test]
    fn an_older_manifest_is_degraded_by_its_metrics() {
        let metrics = serde_json::json!({"runs": [
            {"damper": "constant", "bus": {"degraded": false}},
            {"damper": "sequential", "bus": {"degraded": true}},
        ]});
        let v = verdict(Some(&manifest()), Some(&metrics));
        assert!(matches!(v, Verdict::Degraded(r) if r.contains("sequential")));
    }
}
