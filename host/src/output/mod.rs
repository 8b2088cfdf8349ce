//! What a run leaves behind: the time series, the metrics, plots, and the output directory.

pub mod comfort;
pub mod coupling_record;
pub mod html;
pub mod mdf4;
pub mod metrics;
pub mod output_dir;
pub mod plot;
pub mod run_check;
pub mod run_mdf4;
pub mod run_record;
pub mod segment_metrics;
pub mod segment_peaks;
pub mod tables;
pub mod trace;
pub mod trace_grid;
