//! Time series of a run, sampled at every exchange instant, and their CSV form.

use std::io::Write;
use std::thread::JoinHandle;
use std::time::Duration;

use crossbeam_channel::{Receiver, Sender, TryRecvError};
use damper_firmware::StrutStatus;

use crate::coupling::integrator::Observer;
use crate::coupling::{StrutForce, StrutMotion};
use crate::model::BodyMotion;

/// One sample of a run at an exchange instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraceRow<const S: usize> {
    /// Time [s].
    pub time_s: f64,
    /// Heave, pitch and heave acceleration of the body.
    pub body: BodyMotion,
    /// Relative motion of each strut.
    pub motions: [StrutMotion; S],
    /// Strut force F_D applied at this instant [N].
    pub damper_forces_n: [f64; S],
    /// Flags the node reported.
    pub status: [StrutStatus; S],
}

/// Most rows a trace keeps in memory; past that it keeps every other one (and doubles the
/// interval), so memory stays bounded however long a run is. At 1 kHz the limit is 8.2 s;
/// longer runs keep every 2nd, 4th, ... row in memory (the CSV sink still gets every row).
pub const MAX_TRACE_ROWS: usize = 1 << 13;

/// Where a streaming trace writes its CSV (buffered by the caller, e.g. a `BufWriter`).
pub type CsvSink = Box<dyn Write + Send>;

/// Rows the stream to the CSV writer thread holds (16 s at 1 kHz, 1.6 s at 10 kHz); the
/// exchange loop waits for room only if the writer falls this far behind (a stalled disk).
const STREAM_BUFFER_ROWS: usize = 1 << 14;

/// How long the CSV writer thread sleeps between two drains of the stream. It polls rather
/// than waits on the channel, so that handing it a row never wakes a thread (no system call
/// in the exchange loop).
const WRITER_DRAIN_INTERVAL: Duration = Duration::from_millis(10);

/// The scheduling of a streaming trace's CSV writer thread.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WriterPriority {
    /// The ordinary policy and the process's CPUs: for runs that are not paced in real time,
    /// whose loop keeps the CPU busy (a writer at idle priority would starve there, and the
    /// loop wait for room).
    Ordinary,
    /// SCHED_IDLE ([`damper_realtime::become_idle_priority`]): for a real-time loop, which
    /// preempts the writer the moment it wakes; the writer writes in the loop's idle time.
    Idle,
}

/// Name of the thread that writes a streaming trace's CSV (it leaves the loop's real-time
/// settings).
pub const CSV_WRITER_THREAD: &str = "csv-writer";

/// The rows of a streaming trace on their way to the CSV writer thread.
struct CsvStream<const S: usize> {
    rows: Sender<TraceRow<S>>,
    writer: JoinHandle<Result<(), csv::Error>>,
}

impl<const S: usize> CsvStream<S> {
    /// Starts the writer thread on `sink`, which already has the header.
    fn start(sink: CsvSink, priority: WriterPriority) -> std::io::Result<Self> {
        let (rows, from_loop) = crossbeam_channel::bounded(STREAM_BUFFER_ROWS);
        let writer = std::thread::Builder::new()
            .name(CSV_WRITER_THREAD.into())
            .spawn(move || write_stream(sink, &from_loop, priority))?;
        Ok(Self { rows, writer })
    }

    /// Closes the stream and waits for the writer to write the rest and flush.
    fn finish(self) -> Result<(), csv::Error> {
        drop(self.rows);
        self.writer
            .join()
            .unwrap_or_else(|_| Err(std::io::Error::other("the CSV writer thread panicked").into()))
    }
}

/// The CSV writer thread: formats and writes every row until the stream closes, then
/// flushes. After the first write error it keeps draining (so the loop never waits on a dead
/// writer) and reports that error.
fn write_stream<const S: usize>(
    mut sink: CsvSink,
    rows: &Receiver<TraceRow<S>>,
    priority: WriterPriority,
) -> Result<(), csv::Error> {
    // Off the loop's real-time policy and CPU (and, for a real-time loop, below every other
    // thread); if that is refused the writer still works, at the loop's priority.
    let _ = match priority {
        WriterPriority::Ordinary => damper_realtime::leave_real_time(),
        WriterPriority::Idle => damper_realtime::become_idle_priority(),
    };
    let mut line = String::with_capacity(64 * (4 + 4 * S));
    let mut first_error: Option<std::io::Error> = None;
    loop {
        match rows.try_recv() {
            Ok(row) => {
                if first_error.is_none() {
                    line.clear();
                    write_row(&mut line, &row);
                    first_error = sink.write_all(line.as_bytes()).err();
                }
            }
            Err(TryRecvError::Empty) => std::thread::sleep(WRITER_DRAIN_INTERVAL),
            Err(TryRecvError::Disconnected) => break,
        }
    }
    match first_error {
        Some(e) => Err(e.into()),
        None => sink.flush().map_err(csv::Error::from),
    }
}

/// One row as a CSV line (the fields of [`Trace::write_csv`], comma-separated,
/// newline-terminated), appended to `line` without allocating once `line` is long enough.
fn write_row<const S: usize>(line: &mut String, row: &TraceRow<S>) {
    use std::fmt::Write as _;
    let _ = write!(
        line,
        "{:.6},{:e},{:e},{:e}",
        row.time_s, row.body.heave_m, row.body.pitch_rad, row.body.heave_accel_m_s2
    );
    for i in 0..S {
        let motion = row.motions.get(i).copied().unwrap_or_default();
        let force = row.damper_forces_n.get(i).copied().unwrap_or(0.0);
        let open = row.status.get(i).is_some_and(|s| s.relief_open);
        let _ = write!(
            line,
            ",{:e},{:e},{:e},{}",
            motion.relative_displacement_m,
            motion.relative_velocity_m_s,
            force,
            u8::from(open)
        );
    }
    line.push('\n');
}

/// Records a [`TraceRow`] at every exchange instant: all of them to a CSV sink if it has one
/// (streamed as the run goes, by a writer thread), and in memory at most [`MAX_TRACE_ROWS`] of them, evenly
/// spaced (every one for runs up to that length), for metrics and plots.
pub struct Trace<const S: usize> {
    rows: Vec<TraceRow<S>>,
    keep_every: u64,
    recorded: u64,
    strut_names: [&'static str; S],
    last_status: [StrutStatus; S],
    awaiting_first_substep: bool,
    stream: Option<CsvStream<S>>,
}

impl<const S: usize> std::fmt::Debug for Trace<S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Trace")
            .field("rows_kept", &self.rows.len())
            .field("keep_every", &self.keep_every)
            .field("recorded", &self.recorded)
            .field("streaming", &self.stream.is_some())
            .finish()
    }
}

impl<const S: usize> Trace<S> {
    /// An empty in-memory trace for struts with these names.
    pub fn new(strut_names: [&'static str; S]) -> Self {
        Self {
            rows: Vec::new(),
            keep_every: 1,
            recorded: 0,
            strut_names,
            last_status: [StrutStatus::default(); S],
            awaiting_first_substep: false,
            stream: None,
        }
    }

    /// A trace that also streams every row as CSV into `writer`: the header at once, the rows
    /// through a bounded channel to a writer thread that formats and writes them, so that
    /// recording a row in the exchange loop is a copy into memory allocated up front (no
    /// formatting, no system call, no allocation).
    pub fn streaming(
        strut_names: [&'static str; S],
        mut writer: Box<dyn Write + Send>,
        priority: WriterPriority,
    ) -> Result<Self, csv::Error> {
        let mut trace = Self::new(strut_names);
        let mut header = trace.header().join(",");
        header.push('\n');
        writer.write_all(header.as_bytes())?;
        trace.rows.reserve_exact(MAX_TRACE_ROWS + 1);
        trace.stream = Some(CsvStream::start(writer, priority)?);
        Ok(trace)
    }

    /// The struts' names, in column order.
    pub fn strut_names(&self) -> &[&'static str; S] {
        &self.strut_names
    }

    /// The rows kept in memory, in time order (every row unless the run passed
    /// [`MAX_TRACE_ROWS`]; see [`Trace::keep_every`]).
    pub fn rows(&self) -> &[TraceRow<S>] {
        &self.rows
    }

    /// Interval, in exchanges, of the rows kept in memory.
    pub fn keep_every(&self) -> u64 {
        self.keep_every
    }

    /// Waits for the CSV writer, if any, to write every row and flush; reports the first
    /// write error of the run.
    pub fn finish(&mut self) -> Result<(), csv::Error> {
        match self.stream.take() {
            Some(stream) => stream.finish(),
            None => Ok(()),
        }
    }

    /// The CSV's column names, each ending in its unit (`heave_accel_m_s2`).
    pub fn header(&self) -> Vec<String> {
        let mut header = vec![
            "time_s".to_string(),
            "heave_m".to_string(),
            "pitch_rad".to_string(),
            "heave_accel_m_s2".to_string(),
        ];
        for name in self.strut_names {
            header.push(format!("{name}_relative_displacement_m"));
            header.push(format!("{name}_relative_velocity_m_s"));
            header.push(format!("{name}_damper_force_n"));
            header.push(format!("{name}_relief_open"));
        }
        header
    }

    fn record(row: &TraceRow<S>) -> Vec<String> {
        let mut record = Vec::with_capacity(4 + 4 * S);
        record.push(format!("{:.6}", row.time_s));
        record.push(format!("{:e}", row.body.heave_m));
        record.push(format!("{:e}", row.body.pitch_rad));
        record.push(format!("{:e}", row.body.heave_accel_m_s2));
        for i in 0..S {
            let motion = row.motions.get(i).copied().unwrap_or_default();
            record.push(format!("{:e}", motion.relative_displacement_m));
            record.push(format!("{:e}", motion.relative_velocity_m_s));
            record.push(format!("{:e}", row.damper_forces_n.get(i).unwrap_or(&0.0)));
            let open = row.status.get(i).is_some_and(|s| s.relief_open);
            record.push(u8::from(open).to_string());
        }
        record
    }

    /// Writes the rows kept in memory as CSV with a header naming each column and its unit.
    pub fn write_csv<W: Write>(&self, writer: W) -> Result<(), csv::Error> {
        let mut csv = csv::Writer::from_writer(writer);
        csv.write_record(self.header())?;
        for row in &self.rows {
            csv.write_record(Self::record(row))?;
        }
        csv.flush()?;
        Ok(())
    }

    /// Records one row (what the sampled run's observer calls do at each exchange).
    pub fn push(&mut self, row: TraceRow<S>) {
        if let Some(stream) = self.stream.as_ref() {
            // Waits only if the writer is STREAM_BUFFER_ROWS behind; fails only if the writer
            // thread is gone, which finish() reports.
            let _ = stream.rows.send(row);
        }
        if self.recorded % self.keep_every == 0 {
            self.rows.push(row);
            if self.rows.len() > MAX_TRACE_ROWS {
                let mut index = 0;
                self.rows.retain(|_| {
                    index += 1;
                    index % 2 == 1
                });
                self.keep_every *= 2;
            }
        }
        self.recorded += 1;
    }
}

impl<const S: usize> Observer<S> for Trace<S> {
    fn exchange(&mut self, _time_s: f64, _motions: &[StrutMotion; S], forces: &[StrutForce; S]) {
        self.last_status = forces.map(|f| f.status);
        self.awaiting_first_substep = true;
    }

    fn substep(
        &mut self,
        time_s: f64,
        body: &BodyMotion,
        motions: &[StrutMotion; S],
        damper_forces_n: &[f64; S],
    ) {
        if self.awaiting_first_substep {
            self.awaiting_first_substep = false;
            self.push(TraceRow {
                time_s,
                body: *body,
                motions: *motions,
                damper_forces_n: *damper_forces_n,
                status: self.last_status,
            });
        }
    }
}

/// Feeds two observers at once.
impl<const S: usize, A: Observer<S>, B: Observer<S>> Observer<S> for (A, B) {
    fn exchange(&mut self, time_s: f64, motions: &[StrutMotion; S], forces: &[StrutForce; S]) {
        self.0.exchange(time_s, motions, forces);
        self.1.exchange(time_s, motions, forces);
    }

    fn substep(
        &mut self,
        time_s: f64,
        body: &BodyMotion,
        motions: &[StrutMotion; S],
        damper_forces_n: &[f64; S],
    ) {
        self.0.substep(time_s, body, motions, damper_forces_n);
        self.1.substep(time_s, body, motions, damper_forces_n);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};

    /// A writer that appends to a shared buffer, so the test can read what was streamed.
    #[derive(Clone, Default)]
    struct Shared(Arc<Mutex<Vec<u8>>>);

    impl Write for Shared {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    fn feed(trace: &mut Trace<1>, rows: usize) {
        for i in 0..rows {
            trace.exchange(
                i as f64,
                &[StrutMotion::default()],
                &[StrutForce::default()],
            );
            let body = BodyMotion {
                heave_m: i as f64,
                ..BodyMotion::default()
            };
            trace.substep(i as f64 * 1e-3, &body, &[StrutMotion::default()], &[0.0]);
            trace.substep(
                i as f64 * 1e-3 + 1e-4,
                &body,
                &[StrutMotion::default()],
                &[0.0],
            );
        }
    }

    #[test]
    fn a_long_trace_stays_bounded_but_streams_every_row() {
        let buffer = Shared::default();
        let mut trace = Trace::streaming(
            ["strut"],
            Box::new(buffer.clone()),
            WriterPriority::Ordinary,
        )
        .unwrap();
        let rows = MAX_TRACE_ROWS * 3;
        feed(&mut trace, rows);
        trace.finish().unwrap();
        assert!(trace.rows().len() <= MAX_TRACE_ROWS);
        assert_eq!(trace.keep_every(), 4);
        assert!(trace
            .rows()
            .windows(2)
            .all(|w| w[1].body.heave_m - w[0].body.heave_m == 4.0));
        let text = String::from_utf8(buffer.0.lock().unwrap().clone()).unwrap();
        assert_eq!(
            text.lines().count(),
            rows + 1,
            "header and every row streamed"
        );
    }

    /// A sink whose every write fails.
    struct Broken;

    impl Write for Broken {
        fn write(&mut self, _: &[u8]) -> std::io::Result<usize> {
            Err(std::io::Error::other("disk full"))
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    /// A sink that accepts the header, then fails.
    struct FailsAfterHeader(bool);

    impl Write for FailsAfterHeader {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            if std::mem::replace(&mut self.0, true) {
                Err(std::io::Error::other("disk full"))
            } else {
                Ok(buf.len())
            }
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn a_write_error_is_reported_and_the_loop_never_waits_on_a_dead_writer() {
        assert!(
            Trace::<1>::streaming(["strut"], Box::new(Broken), WriterPriority::Ordinary).is_err()
        );
        let mut trace = Trace::streaming(
            ["strut"],
            Box::new(FailsAfterHeader(false)),
            WriterPriority::Ordinary,
        )
        .unwrap();
        // More rows than the stream holds: returns only if the writer keeps draining.
        feed(&mut trace, STREAM_BUFFER_ROWS * 2);
        let e = trace.finish().unwrap_err();
        assert!(e.to_string().contains("disk full"), "{e}");
    }

    #[test]
    fn a_short_trace_keeps_every_row_and_streams_what_write_csv_writes() {
        let buffer = Shared::default();
        let mut trace = Trace::streaming(
            ["strut"],
            Box::new(buffer.clone()),
            WriterPriority::Ordinary,
        )
        .unwrap();
        feed(&mut trace, 1000);
        trace.finish().unwrap();
        assert_eq!(trace.rows().len(), 1000);
        let mut written = Vec::new();
        trace.write_csv(&mut written).unwrap();
        assert_eq!(*buffer.0.lock().unwrap(), written);
    }
}
