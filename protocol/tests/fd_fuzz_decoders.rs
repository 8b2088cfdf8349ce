//! Property tests of the FD frames (in the manner of `fuzz_decoders.rs`): the decoders take
//! any payload and answer with a value or an error, never a panic; encoding and decoding is the
//! identity on what the encoder says it sent; and the corruptions the CRC-16 is guaranteed to
//! catch (polynomial 0x1021 = (x + 1) times a primitive degree-15 polynomial: every odd number
//! of flipped bits, every two flipped bits, every burst of up to 16 bits), a wrong length, a
//! wrong Data ID and a counter out of sequence are all reported. Longer runs:
//! `PROPTEST_CASES=1000000 cargo test --release -p damper-protocol --test fd_fuzz_decoders`.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use damper_protocol::e2e::{E2eCheck, E2eReceiver};
use damper_protocol::fd::any::FrameFormat;
use damper_protocol::fd::e2e::protect;
use damper_protocol::fd::force::{self, ForceFd};
use damper_protocol::fd::motion::{self, MotionFd};
use damper_protocol::fd::FdFrameError;
use damper_protocol::{FrameId, NodeId};
use proptest::prelude::*;

fn node(n: u8) -> NodeId {
    NodeId::new(n).unwrap()
}

/// Whether the frame still reads as its kind: `true` if it parses.
fn parses(kind: usize, n: NodeId, payload: &[u8]) -> bool {
    match kind {
        0 => MotionFd::parse(n, payload).is_ok(),
        _ => ForceFd::parse(n, payload).is_ok(),
    }
}

/// A valid frame of `kind` (0 Motion, 1 Force) from arbitrary values.
fn encoded(kind: usize, n: NodeId, counter: u8, values: [f32; 5], flags: u8) -> Vec<u8> {
    match kind {
        0 => MotionFd::new(counter, values[0], values[1])
            .emit(n)
            .0
            .to_vec(),
        _ => ForceFd {
            counter,
            force_n: values[0],
            slope_n_s_per_m: values[1],
            gas_force_n: values[2],
            valve_opening: values[3],
            force_cap_n: values[4],
            relief_open: flags & 1 != 0,
            failsafe: flags & 2 != 0,
            fault: flags & 4 != 0,
        }
        .emit(n)
        .0
        .to_vec(),
    }
}

/// Flips bit `k` counted most significant bit first, as the CRC reads the bytes.
fn flip(payload: &mut [u8], k: usize) {
    payload[k / 8] ^= 0x80 >> (k % 8);
}

fn frame_strategy() -> impl Strategy<Value = (usize, NodeId, Vec<u8>)> {
    (0usize..2, 0u8..=63, any::<u8>(), any::<[f32; 5]>(), 0u8..8).prop_map(
        |(kind, n, counter, values, flags)| {
            (
                kind,
                node(n),
                encoded(kind, node(n), counter, values, flags),
            )
        },
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn any_payload_decodes_or_errs(n in 0u8..=63, payload in proptest::collection::vec(any::<u8>(), 0..80)) {
        let _ = MotionFd::parse(node(n), &payload);
        let _ = ForceFd::parse(node(n), &payload);
    }

    #[test]
    fn any_payload_with_a_valid_crc_decodes_or_errs(n in 0u8..=63, kind in 0usize..2, counter in any::<u8>(),
                                                    mut body in proptest::collection::vec(any::<u8>(), 24)) {
        let n = node(n);
        let (id, len) = if kind == 0 { (FrameId::Motion(n), motion::LEN) } else { (FrameId::Force(n), force::LEN) };
        body.truncate(len);
        protect(id.raw(), &mut body, counter);
        let reserved_clear = body[3] & if kind == 0 { 0xfe } else { 0xf8 } == 0;
        prop_assert_eq!(parses(kind, n, &body), reserved_clear);
    }

    #[test]
    fn motion_round_trips(n in 0u8..=63, counter in any::<u8>(), dz in any::<f32>(), z in any::<f32>()) {
        let (bytes, sent) = MotionFd::new(counter, dz, z).emit(node(n));
        let read = MotionFd::parse(node(n), &bytes).unwrap();
        prop_assert_eq!(read, sent);
        prop_assert_eq!(sent.invalid, !(dz.is_finite() && z.is_finite()));
        if !sent.invalid {
            prop_assert_eq!((read.relative_velocity_m_s, read.relative_displacement_m), (dz, z));
        }
    }

    #[test]
    fn force_round_trips(n in 0u8..=63, counter in any::<u8>(), values in any::<[f32; 5]>(), flags in 0u8..8) {
        let sent = ForceFd {
            counter,
            force_n: values[0],
            slope_n_s_per_m: values[1],
            gas_force_n: values[2],
            valve_opening: values[3],
            force_cap_n: values[4],
            relief_open: flags & 1 != 0,
            failsafe: flags & 2 != 0,
            fault: flags & 4 != 0,
        };
        let (bytes, said) = sent.emit(node(n));
        let read = ForceFd::parse(node(n), &bytes).unwrap();
        prop_assert_eq!(read, said);
        let finite = values[..4].iter().all(|v| v.is_finite())
            && (values[4].is_finite() || values[4] == f32::INFINITY);
        if finite && !sent.fault {
            prop_assert_eq!(read, sent);
        } else {
            prop_assert!(read.fault);
        }
    }

    #[test]
    fn every_odd_number_of_flipped_bits_is_detected(
            (kind, n, frame, bits) in frame_strategy().prop_flat_map(|(kind, n, frame)| {
                let positions: Vec<usize> = (0..frame.len() * 8).collect();
                let bits = (0usize..4).prop_flat_map(move |h| {
                    proptest::sample::subsequence(positions.clone(), 2 * h + 1)
                });
                (Just(kind), Just(n), Just(frame), bits)
            })) {
        let mut corrupt = frame.clone();
        for &k in &bits {
            flip(&mut corrupt, k);
        }
        prop_assert!(!parses(kind, n, &corrupt));
    }

    #[test]
    fn every_two_flipped_bits_are_detected((kind, n, frame) in frame_strategy(), a in 0usize..192, b in 0usize..192) {
        let (a, b) = (a % (frame.len() * 8), b % (frame.len() * 8));
        prop_assume!(a != b);
        let mut corrupt = frame.clone();
        flip(&mut corrupt, a);
        flip(&mut corrupt, b);
        prop_assert!(!parses(kind, n, &corrupt));
    }

    #[test]
    fn every_burst_of_up_to_16_bits_in_the_protected_bytes_is_detected(
            (kind, n, frame) in frame_strategy(), start in 0usize..192, len in 1usize..=16, pattern in any::<u16>()) {
        // The CRC reads bytes 2.. in order, so a burst there is a burst of the codeword.
        let protected_bits = (frame.len() - 2) * 8;
        let start = 16 + start % (protected_bits - len + 1);
        let mut corrupt = frame.clone();
        flip(&mut corrupt, start);
        flip(&mut corrupt, start + len - 1);
        for i in 1..len.saturating_sub(1) {
            if pattern >> i & 1 == 1 {
                flip(&mut corrupt, start + i);
            }
        }
        prop_assume!(corrupt != frame);
        prop_assert!(!parses(kind, n, &corrupt));
    }

    #[test]
    fn wrong_lengths_are_reported_as_such((kind, n, frame) in frame_strategy(), len in 0usize..=64) {
        prop_assume!(len != frame.len());
        let mut payload = frame.clone();
        payload.resize(len, 0);
        let wrong_length = if kind == 0 {
            matches!(MotionFd::parse(n, &payload), Err(FdFrameError::WrongLength { expected: motion::LEN, .. }))
        } else {
            matches!(ForceFd::parse(n, &payload), Err(FdFrameError::WrongLength { expected: force::LEN, .. }))
        };
        prop_assert!(wrong_length);
    }

    #[test]
    fn a_frame_is_refused_on_any_other_node((kind, n, frame) in frame_strategy(), other in 0u8..=63) {
        prop_assume!(other != n.value());
        prop_assert!(!parses(kind, node(other), &frame));
    }

    #[test]
    fn counters_out_of_sequence_are_reported(first in any::<u8>(), jump in 0u8..=255, max_delta in 1u8..=10) {
        let mut rx = E2eReceiver::for_format(FrameFormat::Fd, max_delta);
        prop_assert_eq!(rx.check(first), E2eCheck::Ok);
        let expected = match jump {
            0 => E2eCheck::Repeated,
            1 => E2eCheck::Ok,
            d if d <= max_delta => E2eCheck::OkSomeLost { lost: d - 1 },
            _ => E2eCheck::WrongSequence,
        };
        prop_assert_eq!(rx.check(first.wrapping_add(jump)), expected);
    }
}
