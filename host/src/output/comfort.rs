//! ISO 2631-1 frequency weighting W_k (vertical whole-body vibration): the standard's
//! band-limiting, acceleration-velocity transition and upward-step filters, as an analog
//! transfer function and as a digital filter (bilinear transform) for time series.

use std::f64::consts::{PI, SQRT_2};

/// Parameters of W_k (ISO 2631-1 Table A.2).
pub mod wk {
    /// High-pass corner f1 [Hz].
    pub const F1: f64 = 0.4;
    /// Low-pass corner f2 [Hz].
    pub const F2: f64 = 100.0;
    /// Acceleration-velocity transition f3 [Hz].
    pub const F3: f64 = 12.5;
    /// Acceleration-velocity transition f4 [Hz].
    pub const F4: f64 = 12.5;
    /// Quality factor Q4.
    pub const Q4: f64 = 0.63;
    /// Upward step f5 [Hz].
    pub const F5: f64 = 2.37;
    /// Quality factor Q5.
    pub const Q5: f64 = 0.91;
    /// Upward step f6 [Hz].
    pub const F6: f64 = 3.35;
    /// Quality factor Q6.
    pub const Q6: f64 = 0.91;
}

/// An s-domain section (b2 s^2 + b1 s + b0) / (a2 s^2 + a1 s + a0).
#[derive(Debug, Clone, Copy, PartialEq)]
struct AnalogSection {
    b: [f64; 3],
    a: [f64; 3],
}

fn w(f_hz: f64) -> f64 {
    2.0 * PI * f_hz
}

/// The four sections of W_k.
fn wk_sections() -> [AnalogSection; 4] {
    let (w1, w2, w3, w4, w5, w6) = (
        w(wk::F1),
        w(wk::F2),
        w(wk::F3),
        w(wk::F4),
        w(wk::F5),
        w(wk::F6),
    );
    [
        // High-pass: s^2 / (s^2 + sqrt2 w1 s + w1^2).
        AnalogSection {
            b: [0.0, 0.0, 1.0],
            a: [w1 * w1, SQRT_2 * w1, 1.0],
        },
        // Low-pass: w2^2 / (s^2 + sqrt2 w2 s + w2^2).
        AnalogSection {
            b: [w2 * w2, 0.0, 0.0],
            a: [w2 * w2, SQRT_2 * w2, 1.0],
        },
        // Acceleration-velocity transition: (1 + s/w3) / (1 + s/(Q4 w4) + s^2/w4^2).
        AnalogSection {
            b: [1.0, 1.0 / w3, 0.0],
            a: [1.0, 1.0 / (wk::Q4 * w4), 1.0 / (w4 * w4)],
        },
        // Upward step: (1 + s/(Q5 w5) + s^2/w5^2) / (1 + s/(Q6 w6) + s^2/w6^2) (w5/w6)^2.
        AnalogSection {
            b: [
                (w5 / w6).powi(2),
                (w5 / w6).powi(2) / (wk::Q5 * w5),
                (w5 / w6).powi(2) / (w5 * w5),
            ],
            a: [1.0, 1.0 / (wk::Q6 * w6), 1.0 / (w6 * w6)],
        },
    ]
}

/// |W_k(j 2 pi f)| of the analog weighting.
pub fn wk_gain(frequency_hz: f64) -> f64 {
    let s = (0.0, w(frequency_hz));
    wk_sections().iter().fold(1.0, |gain, section| {
        let eval = |c: &[f64; 3]| {
            // c2 s^2 + c1 s + c0 with s = j w: real c0 - c2 w^2, imaginary c1 w.
            let (re, im) = (c[0] - c[2] * s.1 * s.1, c[1] * s.1);
            (re * re + im * im).sqrt()
        };
        gain * eval(&section.b) / eval(&section.a)
    })
}

/// One digital biquad (direct form II transposed).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
    state: [f64; 2],
}

impl Biquad {
    /// Bilinear transform s = K (1 - z^-1) / (1 + z^-1), K = 2 fs.
    fn from_analog(section: &AnalogSection, sample_rate_hz: f64) -> Self {
        let k = 2.0 * sample_rate_hz;
        let [b0, b1, b2] = section.b;
        let [a0, a1, a2] = section.a;
        let d0 = a0 + a1 * k + a2 * k * k;
        Self {
            b: [
                (b0 + b1 * k + b2 * k * k) / d0,
                (2.0 * b0 - 2.0 * b2 * k * k) / d0,
                (b0 - b1 * k + b2 * k * k) / d0,
            ],
            a: [
                (2.0 * a0 - 2.0 * a2 * k * k) / d0,
                (a0 - a1 * k + a2 * k * k) / d0,
            ],
            state: [0.0; 2],
        }
    }

    fn process(&mut self, x: f64) -> f64 {
        let y = self.b[0] * x + self.state[0];
        self.state[0] = self.b[1] * x - self.a[0] * y + self.state[1];
        self.state[1] = self.b[2] * x - self.a[1] * y;
        y
    }
}

/// The W_k weighting as a digital filter at a fixed sample rate.
#[derive(Debug, Clone, PartialEq)]
pub struct WkFilter {
    sections: [Biquad; 4],
}

impl WkFilter {
    /// A filter for samples taken at `sample_rate_hz` (well above 2 x 100 Hz for accuracy
    /// near the low-pass corner; the 1 kHz exchange rate is enough up to about 50 Hz).
    pub fn new(sample_rate_hz: f64) -> Self {
        Self {
            sections: wk_sections().map(|s| Biquad::from_analog(&s, sample_rate_hz)),
        }
    }

    /// Filters one sample.
    pub fn process(&mut self, x: f64) -> f64 {
        self.sections.iter_mut().fold(x, |v, s| s.process(v))
    }
}

/// W_k-weighted RMS of an acceleration series sampled at `sample_rate_hz` [same unit].
pub fn wk_weighted_rms(samples: &[f64], sample_rate_hz: f64) -> f64 {
    if samples.is_empty() {
        return 0.0;
    }
    let mut filter = WkFilter::new(sample_rate_hz);
    let sum: f64 = samples.iter().map(|&a| filter.process(a).powi(2)).sum();
    (sum / samples.len() as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ISO 2631-1 Table 3, W_k (factor x 1000) at the one-third-octave mid-frequencies.
    const TABLE: [(f64, f64); 16] = [
        (0.1, 31.2),
        (0.25, 182.0),
        (0.5, 418.0),
        (1.0, 482.0),
        (1.6, 494.0),
        (2.0, 531.0),
        (3.15, 804.0),
        (4.0, 967.0),
        (5.0, 1039.0),
        (6.3, 1054.0),
        (8.0, 1036.0),
        (12.5, 902.0),
        (16.0, 768.0),
        (31.5, 405.0),
        (63.0, 186.0),
        (80.0, 132.0),
    ];

    #[test]
    fn analog_weighting_matches_the_standards_table() {
        for (f, factor) in TABLE {
            let gain = wk_gain(f) * 1000.0;
            assert!(
                (gain - factor).abs() / factor < 0.01,
                "{f} Hz: {gain} vs {factor}"
            );
        }
    }

    #[test]
    fn digital_filter_matches_the_table_at_10_khz() {
        let rate = 10_000.0;
        for (f, factor) in TABLE.iter().filter(|(f, _)| *f >= 0.5) {
            let mut filter = WkFilter::new(rate);
            let periods = (20.0 * f).max(20.0);
            let n = (periods / f * rate) as usize;
            let mut peak: f64 = 0.0;
            for i in 0..n {
                let y = filter.process((2.0 * PI * f * i as f64 / rate).sin());
                if i > n / 2 {
                    peak = peak.max(y.abs());
                }
            }
            let gain = peak * 1000.0;
            assert!(
                (gain - factor).abs() / factor < 0.02,
                "{f} Hz: {gain} vs {factor}"
            );
        }
    }

    #[test]
    fn weighted_rms_of_a_sine_is_gain_over_root_two() {
        let rate = 1000.0;
        let samples: Vec<f64> = (0..20_000)
            .map(|i| (2.0 * PI * 5.0 * i as f64 / rate).sin())
            .collect();
        let rms = wk_weighted_rms(&samples[..], rate);
        let expected = wk_gain(5.0) / SQRT_2;
        assert!(
            (rms - expected).abs() / expected < 0.01,
            "{rms} vs {expected}"
        );
    }
}
