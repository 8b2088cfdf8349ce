//! The runs behind the CLI's commands. Each study takes a typed spec (never the CLI's
//! arguments), the [`Config`](crate::config::Config) in effect and a
//! [`CancelToken`](crate::cancel::CancelToken), runs, and writes its files into an
//! [`OutputDir`](crate::output::output_dir::OutputDir) and its table to a `Write`.

pub mod bench;
pub mod bus_runs;
pub mod campaign;
pub mod closed_loop;
pub mod dyno;
pub mod half_car_outputs;
pub mod half_car_run;
pub mod latency_plot;
pub mod live_tuning;
pub mod one_dof_run;
pub mod simulate;
pub mod solver_bench;
pub mod timing;
pub mod transmissibility;
pub mod tune;

use crate::config::ConfigFileError;
use crate::coupling::bus::choice::OpenBusError;
use crate::coupling::bus::param_client::ParamError;
use crate::coupling::integrator::SimError;
use crate::coupling::LinkError;
use crate::output::output_dir::WriteError;

/// Why a study failed. Each variant prints as its cause alone: one line for the user.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// The configuration, with the study's settings laid over it, is out of range.
    #[error("{0}")]
    Config(#[from] ConfigFileError),
    /// The damper core rejected a strut configuration.
    #[error("{0}")]
    Damper(#[from] damper_firmware::ConfigError),
    /// An output file could not be written.
    #[error("{0}")]
    Write(#[from] WriteError),
    /// The table could not be printed (e.g. the reader of stdout went away).
    #[error("{0}")]
    Print(#[from] std::io::Error),
    /// A run stopped with an error that ends the study.
    #[error("{0}")]
    Simulation(#[from] SimError),
    /// An exchange with the dampers failed.
    #[error("{0}")]
    Link(#[from] LinkError),
    /// The bus could not be opened or closed.
    #[error("{0}")]
    Bus(#[from] OpenBusError),
    /// A half-car run could not be made.
    #[error("{0}")]
    Run(#[from] half_car_run::RunError),
    /// A tuning campaign could not be read, run or merged.
    #[error("{0}")]
    Campaign(#[from] campaign::CampaignError),
    /// A closed-loop run could not set up its nodes.
    #[error("{0}")]
    ClosedLoop(#[from] closed_loop::ClosedLoopError),
    /// A node could not be set up.
    #[error("{0}")]
    Param(#[from] ParamError),
    /// `run` refuses to start: the nodes carry another geometry, or the bus cannot carry the
    /// exchanges at the rate asked for.
    #[error("{0}")]
    Schedule(#[from] bus_runs::ScheduleError),
    /// The exchange period is not one the nodes can step at.
    #[error("{0}")]
    Period(#[from] crate::coupling::bus::exchange_period::PeriodError),
    /// The frame set could not be analysed.
    #[error("{0}")]
    FrameSet(#[from] crate::coupling::bus::response_time::SetError),
    /// A frame from a node could not be read.
    #[error("{0}")]
    Frame(#[from] damper_protocol::frame::FrameError),
    /// The thread pool of a timed sweep could not be built.
    #[error("{0}")]
    ThreadPool(#[from] rayon::ThreadPoolBuildError),
    /// A run would drive past the end of its random road.
    #[error("--duration {0}")]
    RoadTooShort(#[from] crate::model::iso8608::RoadTooShort),
    /// A road input reaches the front wheel only after the run ends: nothing to measure.
    #[error(
        "--duration {duration_s}: the {input} input reaches the front wheel only at \
         t = {reached_at_s:.4} s (l_i / V); a shorter run measures nothing"
    )]
    InputNotReached {
        /// Simulated duration of each input [s].
        duration_s: f64,
        /// The road input.
        input: &'static str,
        /// When it reaches the front wheel [s].
        reached_at_s: f64,
    },
    /// A dyno drive the Motion frame cannot carry (the message names the options to change).
    #[error("{0}")]
    DriveOutOfRange(#[from] dyno::rig::DriveError),
    /// The frame set does not fit the bus, or its exchange bound passes 0.8 T.
    #[error("{0}")]
    Unschedulable(#[from] timing::TimingError),
    /// The bench was cancelled: a partial set of figures is not comparable, none is written.
    #[error("bench stopped early ({0}): no figures written (a partial set is not comparable)")]
    BenchStopped(crate::cancel::Interruption),
    /// A timed half-car run of the bench failed.
    #[error("bench: a half-car run failed")]
    BenchRunFailed,
    /// A tolerance to sweep outside
    /// [`SWEPT_RELATIVE_TOLERANCE_RANGE`](crate::config::SWEPT_RELATIVE_TOLERANCE_RANGE).
    #[error("solver-bench: relative tolerance {0:e} is outside 1e-12 to 1e-2")]
    BenchTolerance(f64),
    /// The bench's output directory could not be created.
    #[error("bench: cannot create {}: {source}", path.display())]
    BenchDirectory {
        /// The directory.
        path: std::path::PathBuf,
        /// What failed.
        source: std::io::Error,
    },
    /// The node sent no heartbeat in time.
    #[error("node {node}: no heartbeat within {timeout_ms} ms")]
    NoHeartbeat {
        /// Node id.
        node: u8,
        /// How long was waited [ms].
        timeout_ms: u128,
    },
}
