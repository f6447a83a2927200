//! The benchmark's own loops (`windmpc_baselines::bench::loops`) compare equals: on both loops, at every
//! step, the generated solver and its baselines command the same inputs, and the bench's
//! reading of a constrained step (an input or a bounded state at its bound) is the QP's working
//! set being non-empty.
use mpc_generated::Params;
use windmpc_baselines::bench::loops::{self, SolverRun, max_input_difference};
use windmpc_baselines::bench::{SCENARIOS, Scenario};
use windmpc_baselines::reference::OcpSpec;
use windmpc_model::Model;

/// The model the solver was built from (`WINDMPC_MODEL`).
fn spec(sc: &Scenario) -> OcpSpec {
    sc.spec(&OcpSpec::from_model(&Model::load(mpc_generated::generated::MODEL_PATH).unwrap()))
}

type Loop = fn(Params, &OcpSpec, &Scenario, f64) -> SolverRun;

/// Largest |u0 difference| between the generated solver and `baseline` over `duration` s of
/// loop `k`, both without a failure.
fn agreement(k: usize, baseline: Loop, duration: f64) -> f64 {
    let sc = &SCENARIOS[k];
    let spec = spec(sc);
    let generated = loops::generated(spec.params, &spec, sc, duration);
    let other = baseline(spec.params, &spec, sc, duration);
    assert_eq!((generated.result.failures, other.result.failures), (0, 0), "{}", sc.name);
    max_input_difference(&generated.result, &other.result)
}

#[test]
fn generic_reference_agrees_on_both_loops() {
    for k in 0..SCENARIOS.len() {
        let diff = agreement(k, loops::generic, 4.0);
        assert!(diff < 1e-6, "{}: max |u0 difference| = {diff:e}", SCENARIOS[k].name);
    }
}

/// Same algorithm, same operations up to the order of sums: agreement to rounding.
#[test]
fn interpreted_baseline_agrees_on_both_loops() {
    for k in 0..SCENARIOS.len() {
        let diff = agreement(k, loops::interpreted, 20.0);
        assert!(diff < 1e-9, "{}: max |u0 difference| = {diff:e}", SCENARIOS[k].name);
    }
}

/// clarabel at its default tolerances (1e-8): over these 4 s the inputs agree to 1e-6 (measured
/// ~2e-8; over the whole 70 s constrained loop `windmpc bench` measures ~5e-6).
#[test]
fn sparse_clarabel_baseline_agrees_on_both_loops() {
    for k in 0..SCENARIOS.len() {
        let diff = agreement(k, loops::sparse_clarabel, 4.0);
        assert!(diff < 1e-6, "{}: max |u0 difference| = {diff:e}", SCENARIOS[k].name);
    }
}

/// The constrained-step count of `windmpc bench`: the generated solver's `StepReport` and the
/// interpreted solver's QP report a non-empty working set at the same steps of both 70 s loops;
/// and where the model bounds the tilt, the constrained loop is constrained throughout (in each
/// quarter of the run).
#[test]
fn constrained_steps_are_the_steps_with_a_working_set() {
    for sc in &SCENARIOS {
        let spec = spec(sc);
        let generated = loops::generated(spec.params, &spec, sc, 70.0);
        let interpreted = loops::interpreted(spec.params, &spec, sc, 70.0);
        assert_eq!(generated.active.len(), interpreted.active.len());
        for (step, (g, i)) in generated.active.iter().zip(&interpreted.active).enumerate() {
            assert_eq!(g, i, "{}: step {step}: generated working set non-empty {g}, interpreted {i}", sc.name);
        }
        let tilt_bounded = spec.x_upper[6].is_finite() && spec.x_upper[7].is_finite();
        let generated_bounds = [6, 7].iter().all(|s| mpc_generated::generated::BOUNDED_STATES.contains(s));
        assert_eq!(tilt_bounded, generated_bounds, "the model file's tilt bounds and the solver's differ");
        if sc.tilt_bound.is_some() && !tilt_bounded {
            windmpc_suite::not_applicable(
                &format!("{}: constrained throughout", sc.name),
                "the model does not bound the tilt",
            );
        }
        if sc.tilt_bound.is_some() && tilt_bounded {
            let quarters: Vec<usize> = generated
                .active
                .chunks(generated.active.len().div_ceil(4))
                .map(|q| q.iter().filter(|a| **a).count())
                .collect();
            assert!(quarters.iter().all(|&c| c > 0), "{}: constrained steps per quarter {quarters:?}", sc.name);
        }
    }
}
