//! Time series of a run, sampled at every exchange instant, and their CSV form.

use std::io::Write;

use damper_firmware::StrutStatus;

use crate::link::{StrutForce, StrutMotion};
use crate::plant::BodyMotion;
use crate::sim::Observer;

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

/// Records a [`TraceRow`] at every exchange instant.
#[derive(Debug, Clone)]
pub struct Trace<const S: usize> {
    rows: Vec<TraceRow<S>>,
    strut_names: [&'static str; S],
    last_status: [StrutStatus; S],
    awaiting_first_substep: bool,
}

impl<const S: usize> Trace<S> {
    /// An empty trace for struts with these names.
    pub fn new(strut_names: [&'static str; S]) -> Self {
        Self {
            rows: Vec::new(),
            strut_names,
            last_status: [StrutStatus::default(); S],
            awaiting_first_substep: false,
        }
    }

    /// The rows, in time order.
    pub fn rows(&self) -> &[TraceRow<S>] {
        &self.rows
    }

    /// Writes the trace as CSV with a header naming each column and its unit.
    pub fn write_csv<W: Write>(&self, writer: W) -> Result<(), csv::Error> {
        let mut csv = csv::Writer::from_writer(writer);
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
        csv.write_record(&header)?;
        let mut record = Vec::with_capacity(header.len());
        for row in &self.rows {
            record.clear();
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
            csv.write_record(&record)?;
        }
        csv.flush()?;
        Ok(())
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
            self.rows.push(TraceRow {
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
