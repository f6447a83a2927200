//! Arbitrary input to the onboard wind path: the DLVR decoder exhaustively over every 2-byte
//! frame (the status and pressure word; the temperature bytes under proptest), and the pipeline
//! on arbitrary push / preview sequences. Nothing may panic; a usable reading is finite and in
//! range; a preview is finite, and all zeros when degraded; the filter outputs stay finite.
//!
//! The pipeline's push / preview path is also counted by a global allocator: no case may
//! allocate in it (the pipeline's claim, on arbitrary sequences rather than `tests/wind_no_alloc.rs`'s
//! fixed one).
//!
//! Each run draws a new seed and prints it (`tests/support/fuzz_seed.rs`): `PROPTEST_RNG_SEED`
//! replays a run, `PROPTEST_CASES` is the long budget: `PROPTEST_CASES=100000 cargo test
//! --release -p windmpc-runtime --test fuzz_wind`.
use proptest::prelude::*;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use windmpc_model::{Model, WindEstimator};
use windmpc_runtime::wind::dlvr::{COUNT_MAX, Dlvr, DlvrError, ZERO_COUNT};
use windmpc_runtime::wind::{Attitude, Motion, Pipeline, PipelineConfig};

#[path = "../../tests/support/fuzz_seed.rs"]
mod fuzz_seed;

fn config() -> ProptestConfig {
    fuzz_seed::config("fuzz_wind", None)
}

// ---- the counting allocator: this thread's allocations while `COUNTING` is set --------------

struct Counting;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static COUNTED: Cell<u64> = const { Cell::new(0) };
}

fn note_alloc() {
    let _ = COUNTING.try_with(|c| {
        if c.get() {
            let _ = COUNTED.try_with(|n| n.set(n.get() + 1));
        }
    });
}

// SAFETY: every call is forwarded to the system allocator unchanged; the counting touches only
// const-initialized thread-locals, which never allocate.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note_alloc();
        // SAFETY: the caller's layout, as GlobalAlloc::alloc requires.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note_alloc();
        // SAFETY: as above.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note_alloc();
        // SAFETY: ptr was allocated by System with layout (every allocation goes through here).
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

/// `f`'s result and the allocations this thread made in it.
fn counted<T>(f: impl FnOnce() -> T) -> (T, u64) {
    let before = COUNTED.with(Cell::get);
    COUNTING.with(|c| c.set(true));
    let r = f();
    COUNTING.with(|c| c.set(false));
    (r, COUNTED.with(Cell::get) - before)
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
    let mut allocations = 0u64;
    for op in ops {
        match op {
            Op::Dp { dt, dp } => {
                t += dt;
                let (r, n) = counted(|| p.push_dp(t, *dp));
                allocations += n;
                if let Ok(e) = r {
                    prop_assert!(
                        e.v_raw.is_finite() && e.v_filtered.is_finite() && e.tau.is_finite() && e.tau > 0.0,
                        "{:?}",
                        e
                    );
                }
            }
            Op::Frame { dt, bytes } => {
                t += dt;
                let (r, n) = counted(|| p.push_frame(t, bytes));
                allocations += n;
                if let Ok(e) = r {
                    prop_assert!(e.v_filtered.is_finite(), "{:?}", e);
                }
            }
            Op::Attitude { phi, theta, psi } => {
                allocations += counted(|| p.set_attitude(Attitude { phi: *phi, theta: *theta, psi: *psi })).1;
            }
            Op::Motion { v, w } => {
                allocations += counted(|| p.set_motion(Motion { velocity_ned: *v, body_rates: *w })).1
            }
            Op::Preview { ahead, ts } => {
                let (status, n) = counted(|| p.preview(t + ahead, *ts, &mut out));
                allocations += n;
                prop_assert!(out.iter().all(|w| w.is_finite()), "{:?}", out);
                if !status.is_good() {
                    prop_assert!(out.iter().all(|w| *w == 0.0), "degraded but not zero: {:?}", out);
                }
            }
            Op::Reset => allocations += counted(|| p.reset()).1,
        }
        if !t.is_finite() {
            t = 0.0;
        }
        prop_assert!(p.tau().is_finite() && p.tau() > 0.0, "tau {}", p.tau());
    }
    prop_assert_eq!(allocations, 0, "the pipeline allocated on its push / preview path");
    Ok(())
}

#[test]
fn the_counting_allocator_counts() {
    let (v, n) = counted(|| std::hint::black_box(vec![1u8; 16]));
    assert_eq!(v.len(), 16);
    assert!(n >= 1, "the counting allocator counted nothing");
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
