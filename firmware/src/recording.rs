//! Peripherals that only remember what they were told: a valve actuator and a status pin for
//! nodes that have no hardware (the Linux runner, the loopback test double, tests).

use core::convert::Infallible;

/// A valve actuator that remembers its duty cycle (out of [`RecordingValve::MAX_DUTY`]).
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct RecordingValve {
    /// Last duty cycle set.
    pub duty: u16,
}

impl RecordingValve {
    /// Full-scale duty cycle.
    pub const MAX_DUTY: u16 = 1000;
}

impl embedded_hal::pwm::ErrorType for RecordingValve {
    type Error = Infallible;
}

impl embedded_hal::pwm::SetDutyCycle for RecordingValve {
    fn max_duty_cycle(&self) -> u16 {
        Self::MAX_DUTY
    }

    fn set_duty_cycle(&mut self, duty: u16) -> Result<(), Infallible> {
        self.duty = duty;
        Ok(())
    }
}

/// A status pin that remembers its level.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct RecordingPin {
    /// Whether the pin is high.
    pub high: bool,
}

impl embedded_hal::digital::ErrorType for RecordingPin {
    type Error = Infallible;
}

impl embedded_hal::digital::OutputPin for RecordingPin {
    fn set_low(&mut self) -> Result<(), Infallible> {
        self.high = false;
        Ok(())
    }

    fn set_high(&mut self) -> Result<(), Infallible> {
        self.high = true;
        Ok(())
    }
}
