//! Physical values to fixed-point integers and back. Out-of-range values saturate and say so;
//! NaN is never encoded (it becomes 0 and is reported as invalid).

/// How a value fared on its way to the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantised {
    /// In range.
    Exact,
    /// Clamped to the field's range.
    Saturated,
    /// NaN: encoded as 0.
    Invalid,
}

impl Quantised {
    /// Combines two outcomes, keeping the worse.
    pub fn worst(self, other: Self) -> Self {
        match (self, other) {
            (Self::Invalid, _) | (_, Self::Invalid) => Self::Invalid,
            (Self::Saturated, _) | (_, Self::Saturated) => Self::Saturated,
            _ => Self::Exact,
        }
    }
}

/// A signed fixed-point field of `bits` bits (<= 32) with resolution `scale` per count.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SignedField {
    /// Width in bits.
    pub bits: u32,
    /// Physical value of one count.
    pub scale: f32,
}

impl SignedField {
    /// Largest count.
    pub fn max_raw(&self) -> i32 {
        ((1i64 << (self.bits - 1)) - 1) as i32
    }

    /// Smallest count.
    pub fn min_raw(&self) -> i32 {
        (-(1i64 << (self.bits - 1))) as i32
    }

    /// Nearest count to `value`, saturated.
    pub fn encode(&self, value: f32) -> (i32, Quantised) {
        if value.is_nan() {
            return (0, Quantised::Invalid);
        }
        let counts = libm_round(value / self.scale);
        let (max, min) = (self.max_raw() as f32, self.min_raw() as f32);
        if counts > max {
            (self.max_raw(), Quantised::Saturated)
        } else if counts < min {
            (self.min_raw(), Quantised::Saturated)
        } else {
            (counts as i32, Quantised::Exact)
        }
    }

    /// Physical value of a count.
    pub fn decode(&self, raw: i32) -> f32 {
        raw as f32 * self.scale
    }
}

/// An unsigned fixed-point field of `bits` bits (<= 32) with resolution `scale` per count.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnsignedField {
    /// Width in bits.
    pub bits: u32,
    /// Physical value of one count.
    pub scale: f32,
}

impl UnsignedField {
    /// Largest count.
    pub fn max_raw(&self) -> u32 {
        ((1u64 << self.bits) - 1) as u32
    }

    /// Nearest count to `value`, saturated at 0 and the maximum.
    pub fn encode(&self, value: f32) -> (u32, Quantised) {
        if value.is_nan() {
            return (0, Quantised::Invalid);
        }
        let counts = libm_round(value / self.scale);
        if counts > self.max_raw() as f32 {
            (self.max_raw(), Quantised::Saturated)
        } else if counts < 0.0 {
            (0, Quantised::Saturated)
        } else {
            (counts as u32, Quantised::Exact)
        }
    }

    /// Physical value of a count.
    pub fn decode(&self, raw: u32) -> f32 {
        raw as f32 * self.scale
    }
}

/// Round half away from zero, without `std` (f32 in core has no `round`).
fn libm_round(value: f32) -> f32 {
    // Values beyond 2^23 are already integers; the cast saturates anyway.
    if value.abs() >= 8_388_608.0 {
        value
    } else if value >= 0.0 {
        ((value + 0.5) as i32) as f32
    } else {
        ((value - 0.5) as i32) as f32
    }
}

/// Sign-extends the low `bits` bits of `raw`.
pub fn sign_extend(raw: u32, bits: u32) -> i32 {
    let shift = 32 - bits;
    ((raw << shift) as i32) >> shift
}

/// Reads a little-endian 24-bit signed integer at `offset`.
pub fn read_i24(payload: &[u8; 8], offset: usize) -> i32 {
    let b = |i: usize| u32::from(payload.get(offset + i).copied().unwrap_or(0));
    sign_extend(b(0) | (b(1) << 8) | (b(2) << 16), 24)
}

/// Writes a little-endian 24-bit signed integer at `offset`.
pub fn write_i24(payload: &mut [u8; 8], offset: usize, value: i32) {
    for (i, byte) in value.to_le_bytes().iter().take(3).enumerate() {
        if let Some(slot) = payload.get_mut(offset + i) {
            *slot = *byte;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FORCE: SignedField = SignedField {
        bits: 24,
        scale: 0.01,
    };

    #[test]
    fn values_round_to_the_nearest_count() {
        assert_eq!(FORCE.encode(1.234), (123, Quantised::Exact));
        assert_eq!(FORCE.encode(-1.235), (-124, Quantised::Exact));
    }

    #[test]
    fn out_of_range_values_saturate() {
        assert_eq!(FORCE.encode(1.0e6), (8_388_607, Quantised::Saturated));
        assert_eq!(
            FORCE.encode(f32::NEG_INFINITY),
            (-8_388_608, Quantised::Saturated)
        );
    }

    #[test]
    fn nan_is_never_encoded() {
        assert_eq!(FORCE.encode(f32::NAN), (0, Quantised::Invalid));
    }

    #[test]
    fn i24_round_trips_through_bytes() {
        let mut payload = [0u8; 8];
        for value in [0, 1, -1, 8_388_607, -8_388_608, 123_456] {
            write_i24(&mut payload, 2, value);
            assert_eq!(read_i24(&payload, 2), value);
        }
    }
}
