//! ISO 8608 random road profiles, classes A-H, generated deterministically from a seed.
//!
//! Displacement PSD G_d(n) = G_d(n0) (n / n0)^-2, n0 = 0.1 cycles/m, with the class's
//! geometric-mean G_d(n0). The profile is a sum of sinusoids at n_i = i dn over the standard's
//! band 0.011-2.83 cycles/m, amplitudes sqrt(2 G_d(n_i) dn) and phases from a ChaCha8 stream
//! seeded by the seed, evaluated at every sample by one inverse FFT of that spectrum over a
//! period (`rustfft`'s scalar planner: O(n log n), 0.1 ms for 250 m). The phases' sines and
//! cosines come from `libm`, the transform has no SIMD paths and its twiddle factors come from
//! the platform's `sin`/`cos`: the same seed gives the same road, bit for bit, wherever the same
//! binary runs on the same C library.

use std::sync::{Arc, LazyLock, Mutex, PoisonError};

use rand_chacha::ChaCha8Rng;
use rand_core::{RngCore, SeedableRng};
use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlannerScalar};
use serde::{Deserialize, Serialize};

use crate::cancel::CancelToken;

/// Reference spatial frequency n0 [cycles/m].
pub const REFERENCE_FREQUENCY: f64 = 0.1;
/// Lowest spatial frequency generated [cycles/m].
pub const LOWEST_FREQUENCY: f64 = 0.011;
/// Highest spatial frequency generated [cycles/m].
pub const HIGHEST_FREQUENCY: f64 = 2.83;

/// ISO 8608 road class.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum)]
pub enum RoadClass {
    /// Very good.
    A,
    /// Good.
    B,
    /// Average.
    C,
    /// Poor.
    D,
    /// Very poor.
    E,
    /// F.
    F,
    /// G.
    G,
    /// H.
    H,
}

impl RoadClass {
    /// Geometric-mean G_d(n0) of the class [m^3].
    pub fn reference_psd_m3(self) -> f64 {
        let exponent = match self {
            Self::A => 0,
            Self::B => 1,
            Self::C => 2,
            Self::D => 3,
            Self::E => 4,
            Self::F => 5,
            Self::G => 6,
            Self::H => 7,
        };
        16.0e-6 * 4f64.powi(exponent)
    }

    /// Displacement PSD G_d(n) [m^3] at spatial frequency `n` [cycles/m].
    pub fn psd_m3(self, n: f64) -> f64 {
        self.reference_psd_m3() * (n / REFERENCE_FREQUENCY).powi(-2)
    }

    /// The class letter.
    pub fn name(self) -> &'static str {
        match self {
            Self::A => "A",
            Self::B => "B",
            Self::C => "C",
            Self::D => "D",
            Self::E => "E",
            Self::F => "F",
            Self::G => "G",
            Self::H => "H",
        }
    }
}

/// A generated profile, sampled every `step_m`, linearly interpolated between samples.
#[derive(Debug, Clone, PartialEq)]
pub struct RandomRoad {
    /// Class it was generated for.
    pub class: RoadClass,
    /// Seed.
    pub seed: u64,
    /// Sample spacing [m].
    pub step_m: f64,
    /// Spatial-frequency spacing dn [cycles/m]; the profile repeats every 1/dn metres.
    pub frequency_step: f64,
    heights_m: Vec<f64>,
}

impl RandomRoad {
    /// Generates `length_m` of road of `class` from `seed` with spatial-frequency spacing
    /// 1/`period_m`, sampled every `step_m` or a little less: the spacing is `period_m` over
    /// the whole number of samples that spans one period ([`samples_per_period`]), so that
    /// the profile is one inverse FFT of its spectrum, repeated. None if `cancel` was
    /// cancelled first (checked before and after the transform).
    ///
    /// The caller bounds the length (`Config::validate`: at most 100 km, 5 million samples
    /// at 2 cm; the transform takes memory for one period, 16 bytes a sample).
    pub fn generate(
        class: RoadClass,
        seed: u64,
        length_m: f64,
        step_m: f64,
        period_m: f64,
        cancel: &CancelToken,
    ) -> Option<Self> {
        let per_period = samples_per_period(period_m, step_m);
        let step_m = period_m / per_period as f64;
        let dn = 1.0 / period_m;
        let mut profile = spectrum(class, seed, dn, per_period);
        if cancel.is_cancelled() {
            return None;
        }
        inverse_fft(per_period).process(&mut profile);
        if cancel.is_cancelled() {
            return None;
        }
        let samples = (length_m / step_m).ceil() as usize + 2;
        let heights_m = (0..samples).map(|k| profile[k % per_period].re).collect();
        Some(Self {
            class,
            seed,
            step_m,
            frequency_step: dn,
            heights_m,
        })
    }

    /// The stand-in for a road whose generation a signal stopped: flat, never cached; the run
    /// it was for stops at its first step on the same signal.
    fn unfinished(class: RoadClass, seed: u64) -> Self {
        Self {
            class,
            seed,
            step_m: 1.0,
            frequency_step: 1.0,
            heights_m: Vec::new(),
        }
    }

    /// The samples [m].
    pub fn heights_m(&self) -> &[f64] {
        &self.heights_m
    }

    /// Height at distance `s_m` [m] (0 before the start, the last sample past the end).
    pub fn height_m(&self, s_m: f64) -> f64 {
        if s_m <= 0.0 {
            return self.heights_m.first().copied().unwrap_or(0.0);
        }
        let x = s_m / self.step_m;
        // x > 0 here: truncation is the floor (and cheaper than `floor`, a library call
        // without SSE4.1).
        let i = x as usize;
        match (self.heights_m.get(i), self.heights_m.get(i + 1)) {
            (Some(a), Some(b)) => a + (b - a) * (x - i as f64),
            _ => self.heights_m.last().copied().unwrap_or(0.0),
        }
    }

    /// Slope dy/ds [-] at distance `s_m`: the piece of the linear interpolation it is on (0
    /// before the start and past the end).
    pub fn slope(&self, s_m: f64) -> f64 {
        if s_m <= 0.0 {
            return 0.0;
        }
        let i = (s_m / self.step_m).floor() as usize;
        match (self.heights_m.get(i), self.heights_m.get(i + 1)) {
            (Some(a), Some(b)) => (b - a) / self.step_m,
            _ => 0.0,
        }
    }
}

/// How many samples span one `period_m` at a spacing of at most `step_m`: period / step
/// rounded up, or rounded to the nearest when within 1e-9 of a whole number (250 m at 2 cm:
/// 12,500, not 12,501 from the rounding of 0.02). At least 1.
pub fn samples_per_period(period_m: f64, step_m: f64) -> usize {
    let ratio = period_m / step_m;
    let nearest = ratio.round();
    let samples = if (ratio - nearest).abs() <= 1e-9 * nearest {
        nearest
    } else {
        ratio.ceil()
    };
    samples.max(1.0) as usize
}

/// The profile's spectrum over one period of `per_period` samples: bin i, for every n_i =
/// i `dn` in the standard's band below the sampling's Nyquist frequency, holds
/// sqrt(2 G_d(n_i) dn) e^(j phase_i), the phases drawn in order of i from a ChaCha8 stream
/// seeded by `seed`; every other bin is 0. The real part of its inverse DFT is the sum of the
/// sinusoids at the samples.
fn spectrum(class: RoadClass, seed: u64, dn: f64, per_period: usize) -> Vec<Complex<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let first = (LOWEST_FREQUENCY / dn).ceil() as usize;
    let last = ((HIGHEST_FREQUENCY / dn).floor() as usize).min(per_period.saturating_sub(1) / 2);
    let mut bins = vec![Complex::new(0.0, 0.0); per_period];
    for (i, bin) in bins.iter_mut().enumerate().take(last + 1).skip(first) {
        let n = i as f64 * dn;
        let amplitude = (2.0 * class.psd_m3(n) * dn).sqrt();
        let phase = (rng.next_u64() >> 11) as f64
            * (1.0 / (1u64 << 53) as f64)
            * 2.0
            * std::f64::consts::PI;
        *bin = Complex::new(amplitude * libm::cos(phase), amplitude * libm::sin(phase));
    }
    bins
}

/// Shortest random road [m]: one wavelength of the standard's lowest frequency (a shorter one
/// leaves out the bottom of the band: its spectrum starts at 1 / its length).
pub const MIN_ROAD_LENGTH_M: f64 = 1.0 / LOWEST_FREQUENCY;

/// A run that drives past the end of its random road, where the road is flat: its metrics
/// would mix the class's road with a flat one.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error(
    "{duration_s} s at {speed_m_s} m/s covers {travelled_m:.2} m, more than the generated road \
     (road.random_length_m = {length_m} m): lengthen it in --config"
)]
pub struct RoadTooShort {
    /// The run's duration [s].
    pub duration_s: f64,
    /// Its speed [m/s].
    pub speed_m_s: f64,
    /// How far the front wheel drives [m].
    pub travelled_m: f64,
    /// The road's length [m].
    pub length_m: f64,
}

/// The one check that a run of `duration_s` at `speed_m_s` stays on a random road of
/// `length_m` (campaigns call it per speed; `simulate`, `run` and `tune` through
/// `half_car_run::check_on_the_road`).
pub fn check_road_covers(
    length_m: f64,
    speed_m_s: f64,
    duration_s: f64,
) -> Result<(), RoadTooShort> {
    let travelled_m = speed_m_s * duration_s;
    if travelled_m > length_m {
        return Err(RoadTooShort {
            duration_s,
            speed_m_s,
            travelled_m,
            length_m,
        });
    }
    Ok(())
}

/// A shared random road (cheap to clone into plants).
pub type SharedRoad = Arc<RandomRoad>;

/// Most roads [`RandomRoad::shared`] keeps (100 KB each at the default 250 m and 2 cm: at most
/// 26 MB); past that the oldest is dropped.
pub const MAX_CACHED_ROADS: usize = 256;

/// What a generated road depends on: class, seed, and the bits of length, step and period.
type RoadKey = (RoadClass, u64, u64, u64, u64);

/// The roads generated so far in this process, oldest first.
static CACHED_ROADS: Mutex<Vec<(RoadKey, SharedRoad)>> = Mutex::new(Vec::new());

/// One planner for every road of the process: it keeps the plans it made, so a road of a
/// length seen before reuses its plan and twiddle factors (planning was two fifths of a 250 m
/// road's generation). The scalar planner: no SIMD, so the road does not depend on the CPU's
/// vector units.
static FFT_PLANNER: LazyLock<Mutex<FftPlannerScalar<f64>>> =
    LazyLock::new(|| Mutex::new(FftPlannerScalar::new()));

/// The inverse FFT of `length` points, planned once per length (a poisoned planner is still
/// a planner: a plan is only ever added whole).
fn inverse_fft(length: usize) -> Arc<dyn Fft<f64>> {
    let mut planner = FFT_PLANNER.lock().unwrap_or_else(PoisonError::into_inner);
    planner.plan_fft_inverse(length)
}

impl RandomRoad {
    /// As [`RandomRoad::generate`], but a road this process already generated with the same
    /// arguments is shared rather than generated again (a sweep or campaign runs many settings
    /// over the same class and seed). A generation `cancel` stopped gives a flat stand-in
    /// (no samples), which is not kept.
    pub fn shared(
        class: RoadClass,
        seed: u64,
        length_m: f64,
        step_m: f64,
        period_m: f64,
        cancel: &CancelToken,
    ) -> SharedRoad {
        let key = (
            class,
            seed,
            length_m.to_bits(),
            step_m.to_bits(),
            period_m.to_bits(),
        );
        let cached = |roads: &Vec<(RoadKey, SharedRoad)>| {
            roads
                .iter()
                .find(|(k, _)| *k == key)
                .map(|(_, road)| Arc::clone(road))
        };
        // A poisoned lock only means another thread panicked while holding it; the list is
        // still a list of finished roads.
        let lock = || CACHED_ROADS.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(road) = cached(&lock()) {
            return road;
        }
        let Some(road) = Self::generate(class, seed, length_m, step_m, period_m, cancel) else {
            return Arc::new(Self::unfinished(class, seed));
        };
        let road = Arc::new(road);
        let mut roads = lock();
        if let Some(existing) = cached(&roads) {
            return existing;
        }
        if roads.len() >= MAX_CACHED_ROADS {
            roads.remove(0);
        }
        roads.push((key, Arc::clone(&road)));
        road
    }
}

/// One-sided displacement PSD estimate [m^3] of a profile at spatial frequency `n`, from its
/// Fourier coefficient over the whole length (exact for n on the profile's frequency grid).
pub fn psd_estimate_m3(heights_m: &[f64], step_m: f64, n: f64) -> f64 {
    let length = heights_m.len() as f64 * step_m;
    let (mut re, mut im) = (0.0, 0.0);
    for (k, h) in heights_m.iter().enumerate() {
        let angle = 2.0 * std::f64::consts::PI * n * k as f64 * step_m;
        re += h * angle.cos();
        im -= h * angle.sin();
    }
    let (re, im) = (re * step_m, im * step_m);
    2.0 * (re * re + im * im) / length
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cancel::Interruption;

    fn generate(
        class: RoadClass,
        seed: u64,
        length_m: f64,
        step_m: f64,
        period_m: f64,
    ) -> RandomRoad {
        RandomRoad::generate(class, seed, length_m, step_m, period_m, &CancelToken::new())
            .expect("not cancelled")
    }

    fn shared(seed: u64, length_m: f64, cancel: &CancelToken) -> SharedRoad {
        RandomRoad::shared(RoadClass::C, seed, length_m, 0.05, length_m, cancel)
    }

    #[test]
    fn a_shared_road_is_the_generated_one_and_generated_once() {
        let running = CancelToken::new();
        let first = shared(77, 20.0, &running);
        let again = shared(77, 20.0, &running);
        assert!(Arc::ptr_eq(&first, &again));
        assert_eq!(*first, generate(RoadClass::C, 77, 20.0, 0.05, 20.0));
        let other = shared(78, 20.0, &running);
        assert!(!Arc::ptr_eq(&first, &other));
        for seed in 0..(MAX_CACHED_ROADS as u64 + 5) {
            RandomRoad::shared(RoadClass::A, seed, 1.0, 0.05, 1.0, &running);
        }
        assert!(CACHED_ROADS.lock().unwrap().len() <= MAX_CACHED_ROADS);
    }

    #[test]
    fn a_cancelled_generation_stops_and_is_not_kept() {
        let cancelled = CancelToken::new();
        cancelled.cancel(Interruption::by_signal(signal_hook::consts::SIGTERM));
        assert_eq!(
            RandomRoad::generate(RoadClass::C, 5, 100_000.0, 0.02, 100_000.0, &cancelled),
            None
        );
        let stand_in = shared(9_999_999, 30.0, &cancelled);
        assert!(stand_in.heights_m().is_empty());
        assert_eq!(stand_in.height_m(12.0), 0.0);
        let road = shared(9_999_999, 30.0, &CancelToken::new());
        assert_eq!(road.heights_m().len(), 602);
    }

    #[test]
    fn class_reference_values_follow_the_standard() {
        assert_eq!(RoadClass::A.reference_psd_m3(), 16e-6);
        assert_eq!(RoadClass::C.reference_psd_m3(), 256e-6);
        assert_eq!(RoadClass::H.reference_psd_m3(), 262_144e-6);
    }

    #[test]
    fn same_seed_same_road_other_seed_other_road() {
        let a = generate(RoadClass::C, 7, 100.0, 0.05, 250.0);
        let b = generate(RoadClass::C, 7, 100.0, 0.05, 250.0);
        let c = generate(RoadClass::C, 8, 100.0, 0.05, 250.0);
        assert_eq!(a.heights_m(), b.heights_m());
        assert_ne!(a.heights_m(), c.heights_m());
    }

    #[test]
    fn the_samples_are_the_sum_of_the_standards_sinusoids() {
        // The definition, term by term: n_i = i dn over the band, amplitude sqrt(2 G_d dn),
        // phases drawn in order from the seed's ChaCha8 stream.
        let (period, step, seed) = (50.0, 0.05, 3);
        let road = generate(RoadClass::D, seed, 120.0, step, period);
        let dn = 1.0 / period;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let terms: Vec<(f64, f64, f64)> = ((LOWEST_FREQUENCY / dn).ceil() as u64
            ..=(HIGHEST_FREQUENCY / dn).floor() as u64)
            .map(|i| {
                let n = i as f64 * dn;
                let phase = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64
                    * 2.0
                    * std::f64::consts::PI;
                (n, (2.0 * RoadClass::D.psd_m3(n) * dn).sqrt(), phase)
            })
            .collect();
        let scale = road.heights_m().iter().fold(0.0f64, |m, h| m.max(h.abs()));
        for k in (0..road.heights_m().len()).step_by(97) {
            let s = k as f64 * step;
            let sum: f64 = terms
                .iter()
                .map(|(n, a, phase)| a * (2.0 * std::f64::consts::PI * n * s + phase).cos())
                .sum();
            let error = (road.heights_m()[k] - sum).abs();
            assert!(
                error < 1e-10 * scale,
                "sample {k}: {} against {sum}",
                road.heights_m()[k]
            );
        }
    }

    #[test]
    fn a_spacing_that_does_not_divide_the_period_is_shortened_until_it_does() {
        assert_eq!(samples_per_period(250.0, 0.02), 12_500);
        assert_eq!(samples_per_period(100_000.0, 0.02), 5_000_000);
        assert_eq!(samples_per_period(10.01, 0.02), 501);
        let road = generate(RoadClass::C, 1, 20.02, 0.02, 10.01);
        assert!((road.step_m - 10.01 / 501.0).abs() < 1e-15);
        let heights = road.heights_m();
        assert!(heights.len() as f64 * road.step_m >= 20.02);
        assert_eq!(heights[..501], heights[501..1002]);
    }

    #[test]
    fn generated_psd_is_the_class_at_every_frequency_of_the_band_and_zero_outside() {
        // One full period of the profile, so that every generated frequency is a DFT bin.
        let period = 200.0;
        let step = 0.05;
        let road = generate(RoadClass::D, 42, period - step, step, period);
        let heights = &road.heights_m()[..(period / step) as usize];
        let dn = 1.0 / period;
        let mut band_low = 0.0125;
        while band_low * 2.0 <= HIGHEST_FREQUENCY {
            let band_high = band_low * 2.0;
            let (mut estimate, mut reference) = (0.0, 0.0);
            let mut i = (band_low / dn).ceil() as u64;
            while (i as f64 * dn) < band_high {
                let n = i as f64 * dn;
                let bin = psd_estimate_m3(heights, step, n);
                let expected = RoadClass::D.psd_m3(n);
                assert!(
                    (bin / expected - 1.0).abs() < 1e-9,
                    "n = {n}: {bin} against {expected}"
                );
                estimate += bin;
                reference += expected;
                i += 1;
            }
            let ratio = estimate / reference;
            assert!(
                (ratio - 1.0).abs() < 0.02,
                "octave {band_low}-{band_high}: ratio {ratio}"
            );
            band_low = band_high;
        }
        let in_band = RoadClass::D.psd_m3(HIGHEST_FREQUENCY);
        for n in [0.005, 2.9, 5.0, 9.0] {
            let outside = psd_estimate_m3(heights, step, n);
            assert!(outside < 1e-20 * in_band, "n = {n}: {outside}");
        }
    }
}
