//! The in-process damper links: the firmware's damper cores called directly, and a linear
//! viscous reference damper.

use damper_firmware::{DamperCore, MotionSample, StrutConfig, StrutStatus};

use super::{DamperLink, LinkError, StrutForce, StrutMotion};

/// The damper cores called in-process, without any codec: the fastest path, for `simulate`
/// and sweeps. Bit-for-bit the f32 code a node runs.
#[derive(Debug, Clone)]
pub struct DirectLink<const S: usize> {
    cores: [DamperCore; S],
}

impl<const S: usize> DirectLink<S> {
    /// One core per strut, each stepping every `exchange_period_s`.
    pub fn new(
        configs: &[StrutConfig; S],
        exchange_period_s: f64,
    ) -> Result<Self, damper_firmware::ConfigError> {
        let mut cores = [DamperCore::new(&StrutConfig::constant_orifice(), 1.0)?; S];
        for (core, config) in cores.iter_mut().zip(configs) {
            *core = DamperCore::new(config, exchange_period_s as f32)?;
        }
        Ok(Self { cores })
    }
}

impl<const S: usize> DamperLink<S> for DirectLink<S> {
    fn exchange(
        &mut self,
        _step: u64,
        motions: &[StrutMotion; S],
    ) -> Result<[StrutForce; S], LinkError> {
        let mut forces = [StrutForce::default(); S];
        for ((core, motion), force) in self.cores.iter_mut().zip(motions).zip(forces.iter_mut()) {
            let velocity = motion.relative_velocity_m_s as f32;
            let (output, _) = core.step(Some(MotionSample {
                relative_velocity_m_s: velocity,
                relative_displacement_m: Some(motion.relative_displacement_m as f32),
            }));
            *force = StrutForce {
                force_n: f64::from(output.force_n),
                slope_n_s_per_m: f64::from(output.slope_n_s_per_m),
                gas_force_n: f64::from(output.gas_force_n),
                orifice_force_limit_n: f64::from(output.orifice_force_limit_n),
                linearised_at_m_s: f64::from(velocity),
                status: output.status,
            };
        }
        Ok(forces)
    }
}

/// A linear viscous damper F = c dZ, with no gas column: a reference for validating the
/// plants and the integrator against closed-form results.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearDamperLink {
    /// Damping coefficient c [N s/m].
    pub damping_n_s_per_m: f64,
}

impl<const S: usize> DamperLink<S> for LinearDamperLink {
    fn exchange(
        &mut self,
        _step: u64,
        motions: &[StrutMotion; S],
    ) -> Result<[StrutForce; S], LinkError> {
        Ok(motions.map(|m| StrutForce {
            force_n: self.damping_n_s_per_m * m.relative_velocity_m_s,
            slope_n_s_per_m: self.damping_n_s_per_m,
            gas_force_n: 0.0,
            orifice_force_limit_n: f64::INFINITY,
            linearised_at_m_s: m.relative_velocity_m_s,
            status: StrutStatus::default(),
        }))
    }
}
