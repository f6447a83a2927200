//! Arbitrary input to the onboard wind path: the DLVR decoder exhaustively over every 2-byte
//! frame (the status and pressure word; the temperature bytes under proptest), and the pipeline
//! on arbitrary push / preview sequences. Nothing may panic; a usable reading is finite and in
//! range; a preview is finite, and all zeros when degraded; the filter outputs stay finite.
//!
//! The budget is proptest's default case count (`PROPTEST_CASES` raises it for a long run:
//! `PROPTEST_CASES=100000 PROPTEST_RNG_SEED=7 cargo test --release -p windmpc-runtime --test
//! fuzz_wind`; without a seed the cases are the same every run).
use proptest::prelude::*;
use proptest::test_runner::RngSeed;
use windmpc_model::{Model, WindEstimator};
use windmpc_runtime::wind::dlvr::{COUNT_MAX, Dlvr, DlvrError, ZERO_COUNT};
use windmpc_runtime::wind::{Attitude, Motion, Pipeline, PipelineConfig};

/// proptest's configuration from the environment (PROPTEST_CASES, PROPTEST_RNG_SEED), with a
/// fixed seed when none is given: CI runs the same cases every time.
fn config() -> ProptestConfig {
    let mut c = ProptestConfig::default();
    if c.rng_seed == RngSeed::Random {
        c.rng_seed = RngSeed::Fixed(0x5eed_3157);
    }
    c
}

#[test]
fn every_two_byte_frame_decodes_to_a_reading_in_range_or_a_named_rejection() {
    let dlvr = Dlvr::L10D;
    let (mut ok, mut rejected) = (0u32, 0u32);
    for word in 0..=u16::MAX {
        let frame = word.to_be_bytes();
        match dlvr.decode(&frame) {
            Ok(r) => {
                assert_eq!(word >> 14, 0, "status bits {:02b} accepted", word >> 14);
                assert!(r.pressure_count <= COUNT_MAX);
                assert!(r.dp_pa.is_finite() && r.dp_pa.abs() <= dlvr.full_scale_pa() * (1.0 + 1e-12), "{r:?}");
                assert_eq!(r.temperature_c, None);
                // The count is the frame's 14 bits, and encoding it gives the frame back.
                assert_eq!(r.pressure_count, word & 0x3FFF);
                assert_eq!(
                    &dlvr.encode(windmpc_runtime::wind::dlvr::DlvrStatus::Ok, r.pressure_count, 0.0)[..2],
                    &frame
                );
                ok += 1;
            }
            Err(e) => {
                let expected = match word >> 14 {
                    0b01 => DlvrError::Reserved,
                    0b10 => DlvrError::Stale,
                    0b11 => DlvrError::Fault,
                    _ => DlvrError::OutOfRange,
                };
                assert_eq!(e, expected, "frame {word:#06x}");
                rejected += 1;
            }
        }
    }
    // Status 00 and counts 10 %..90 % of the 14-bit range (1639..=14745): 13107 usable frames.
    assert_eq!(ok, 13107, "usable frames");
    assert_eq!(ok + rejected, 65536);
    assert_eq!(dlvr.decode(&[0x00]), Err(DlvrError::ShortFrame));
    assert_eq!(dlvr.decode(&[]), Err(DlvrError::ShortFrame));
    assert!((dlvr.count_to_pa(ZERO_COUNT)).abs() < 1e-12);
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn longer_frames_decode_the_same_pressure_and_a_temperature_in_range(bytes in proptest::collection::vec(any::<u8>(), 2..8)) {
        let dlvr = Dlvr::L10D;
        let short = dlvr.decode(&bytes[..2]);
        match dlvr.decode(&bytes) {
            Ok(r) => {
                prop_assert_eq!(short.map(|s| s.pressure_count), Ok(r.pressure_count));
                match r.temperature_c {
                    Some(t) => prop_assert!(bytes.len() >= 3 && (-50.0..=150.0).contains(&t), "temperature {}", t),
                    None => prop_assert_eq!(bytes.len(), 2, "3 bytes or more carry the temperature"),
                }
            }
            Err(e) => prop_assert_eq!(short.map(|_| ()), Err(e)),
        }
    }
}

/// One thing done to the pipeline.
#[derive(Debug, Clone)]
enum Op {
    /// A reading `dt` s after the last time (possibly negative, zero, NaN), in Pa.
    Dp {
        dt: f64,
        dp: f64,
    },
    /// A raw frame `dt` s after the last time.
    Frame {
        dt: f64,
        bytes: Vec<u8>,
    },
    Attitude {
        phi: f64,
        theta: f64,
        psi: f64,
    },
    Motion {
        v: [f64; 3],
        w: [f64; 3],
    },
    /// A preview `ahead` s after the last time, stage interval `ts`.
    Preview {
        ahead: f64,
        ts: f64,
    },
    Reset,
}

fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => -2000.0..2000.0f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(0.0),
        1 => any::<f64>(),
    ]
}

fn small_dt() -> impl Strategy<Value = f64> {
    prop_oneof![8 => 0.0..0.05f64, 1 => -1.0..0.0f64, 1 => 0.0..200.0f64, 1 => Just(f64::NAN)]
}

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        10 => (small_dt(), any_f64()).prop_map(|(dt, dp)| Op::Dp { dt, dp }),
        3 => (small_dt(), proptest::collection::vec(any::<u8>(), 0..6)).prop_map(|(dt, bytes)| Op::Frame { dt, bytes }),
        2 => (any_f64(), any_f64(), any_f64()).prop_map(|(phi, theta, psi)| Op::Attitude { phi: phi / 1000.0, theta: theta / 1000.0, psi }),
        1 => (any::<[f64; 3]>(), any::<[f64; 3]>()).prop_map(|(v, w)| Op::Motion { v, w }),
        4 => (0.0..0.2f64, prop_oneof![9 => 0.001..0.1f64, 1 => any_f64()]).prop_map(|(ahead, ts)| Op::Preview { ahead, ts }),
        1 => Just(Op::Reset),
    ]
}

fn check_sequence(ops: &[Op], estimator: WindEstimator, compensate: bool) -> Result<(), TestCaseError> {
    let model = Model::load(mpc_generated::generated::MODEL_PATH).unwrap();
    let mut cfg = PipelineConfig::from_model(&model);
    cfg.pitot.estimator = estimator;
    cfg.pitot.motion_compensation = compensate;
    cfg.pitot.delay_compensation = compensate;
    let mut p = Pipeline::new(cfg).unwrap();
    let mut out = vec![0.0; model.horizon.steps + 1];
    let mut t = 0.0f64;
    for op in ops {
        match op {
            Op::Dp { dt, dp } => {
                t += dt;
                if let Ok(e) = p.push_dp(t, *dp) {
                    prop_assert!(
                        e.v_raw.is_finite() && e.v_filtered.is_finite() && e.tau.is_finite() && e.tau > 0.0,
                        "{:?}",
                        e
                    );
                }
            }
            Op::Frame { dt, bytes } => {
                t += dt;
                if let Ok(e) = p.push_frame(t, bytes) {
                    prop_assert!(e.v_filtered.is_finite(), "{:?}", e);
                }
            }
            Op::Attitude { phi, theta, psi } => p.set_attitude(Attitude { phi: *phi, theta: *theta, psi: *psi }),
            Op::Motion { v, w } => p.set_motion(Motion { velocity_ned: *v, body_rates: *w }),
            Op::Preview { ahead, ts } => {
                let status = p.preview(t + ahead, *ts, &mut out);
                prop_assert!(out.iter().all(|w| w.is_finite()), "{:?}", out);
                if !status.is_good() {
                    prop_assert!(out.iter().all(|w| *w == 0.0), "degraded but not zero: {:?}", out);
                }
            }
            Op::Reset => p.reset(),
        }
        if !t.is_finite() {
            t = 0.0;
        }
        prop_assert!(p.tau().is_finite() && p.tau() > 0.0, "tau {}", p.tau());
    }
    Ok(())
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn the_pipeline_survives_any_sequence_with_the_ema(ops in proptest::collection::vec(op(), 1..400), compensate in any::<bool>()) {
        check_sequence(&ops, WindEstimator::Ema, compensate)?;
    }

    #[test]
    fn the_pipeline_survives_any_sequence_with_the_kalman_estimator(ops in proptest::collection::vec(op(), 1..400), compensate in any::<bool>()) {
        check_sequence(&ops, WindEstimator::Kalman, compensate)?;
    }
}
