//! `tune`'s recommendation and its table of settings, from its metrics.json.

use std::fmt::Write as _;

use super::{escape_html, significant};

/// A relief setting as metrics.json records it (`{"tuning-factor": 2.0}`), in words.
fn setting_words(setting: &serde_json::Value) -> String {
    let Some((key, value)) = setting.as_object().and_then(|o| o.iter().next()) else {
        return setting.to_string();
    };
    let value = value.as_f64().map_or(value.to_string(), significant);
    match key.as_str() {
        "tuning-factor" => format!("tuning factor tf = {value}"),
        "relief-pressure" => format!("relief pressure (P12)_0 = {value} Pa"),
        other => format!("{other} = {value}"),
    }
}

/// The section, if `metrics` is a `tune` run's (it has a `criterion`); nothing otherwise.
pub fn tune_section(metrics: &serde_json::Value) -> String {
    let Some(criterion) = metrics["criterion"].as_str() else {
        return String::new();
    };
    let ranking = &metrics["ranking"];
    let words = ranking["criterion"].as_str().unwrap_or(criterion);
    let mut html = String::from("<h2>Tuning</h2>");
    let recommended = &metrics["recommended"];
    let _ = write!(
        html,
        "<p id=\"recommendation\"><b>Recommended: {}</b>, the lowest mean of {} ({}) over the \
         inputs.</p>",
        if recommended.is_null() {
            "nothing (a setting failed every time, or the sweep stopped early)".to_string()
        } else {
            escape_html(&setting_words(recommended))
        },
        escape_html(words),
        escape_html(criterion)
    );
    let Some(rows) = ranking["rows"].as_array() else {
        return html;
    };
    let inputs: Vec<&str> = ranking["inputs"]
        .as_array()
        .map(|i| i.iter().filter_map(|v| v.as_str()).collect())
        .unwrap_or_default();
    html.push_str(
        "<div class=\"scroll\"><table id=\"tune\"><tr><th class=\"l\">setting</th>\
         <th>(P12)_0 front [Pa]</th><th>(P12)_0 rear [Pa]</th><th>mean of the criterion</th>",
    );
    for input in &inputs {
        let _ = write!(html, "<th>{}</th>", escape_html(input));
    }
    html.push_str("</tr>");
    let number = |v: &serde_json::Value| v.as_f64().map_or("-".to_string(), significant);
    for row in rows {
        let best = row["recommended"].as_bool() == Some(true);
        let _ = write!(
            html,
            "<tr{}><td class=\"l\">{}{}</td><td>{}</td><td>{}</td><td>{}</td>",
            if best {
                " style=\"font-weight:bold\""
            } else {
                ""
            },
            escape_html(row["setting"].as_str().unwrap_or("?")),
            if best { " (recommended)" } else { "" },
            number(&row["relief_pressure_pa"][0]),
            number(&row["relief_pressure_pa"][1]),
            number(&row["score"])
        );
        let failed: Vec<&str> = row["failed_inputs"]
            .as_array()
            .map(|f| f.iter().filter_map(|v| v.as_str()).collect())
            .unwrap_or_default();
        for (i, input) in inputs.iter().enumerate() {
            let cell = if failed.contains(input) {
                "failed".to_string()
            } else {
                number(&row["by_input"][i])
            };
            let _ = write!(html, "<td>{cell}</td>");
        }
        html.push_str("</tr>");
    }
    html.push_str("</table></div>");
    html
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_recommendation_and_table_are_shown() {
        let metrics = serde_json::json!({
            "criterion": "wk-rms",
            "recommended": {"tuning-factor": 2.0},
            "ranking": {"criterion": "ISO 2631-1 W_k", "inputs": ["half-round", "harmonic"],
                "rows": [
                    {"setting": "constant orifice", "relief_pressure_pa": [6.0e5, 5.3e5],
                     "score": 13.9, "by_input": [13.9, null], "failed_inputs": [],
                     "recommended": false},
                    {"setting": "tf = 2.000", "relief_pressure_pa": [1.2e6, 1.06e6],
                     "score": 6.05, "by_input": [null, null], "failed_inputs": ["half-round"],
                     "recommended": true}]}
        });
        let html = tune_section(&metrics);
        assert!(
            html.contains("Recommended: tuning factor tf = 2.000"),
            "{html}"
        );
        assert!(html.contains("tf = 2.000 (recommended)"), "{html}");
        assert!(html.contains("<td>failed</td>"), "{html}");
        assert!(html.contains("<td>13.90</td><td>-</td>"), "{html}");
    }
}
