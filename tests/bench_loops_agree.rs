//! On the benchmark loops, the generated solver and the generic reference command the same
//! inputs (< 1e-6) at every step: the speed comparison compares equals.
use mpc_generated::{NX, Params, Solver};
use windmpc::reference::{OcpSpec, ReferenceSqp};
use windmpc::sim::nominal::{Preview, gusts_around, run_with};
use windmpc_model::Model;

fn both_loops(x0: [f64; NX], mean_wind: f64, duration: f64) -> f64 {
    let model = Model::load(mpc_generated::generated::MODEL_PATH).unwrap();
    let params = Params::default();
    let mut solver = Solver::new(params);
    let ours = run_with(params, duration, x0, gusts_around(mean_wind), Preview::Perfect, |x, w| {
        let report = solver.rti_step(x, w, &[0.0; NX]);
        assert!(report.status.is_usable(), "{report:?}");
        (solver.u0(), false)
    });
    let mut reference = ReferenceSqp::new(OcpSpec::from_model(&model));
    let theirs = run_with(params, duration, x0, gusts_around(mean_wind), Preview::Perfect, |x, w| {
        (reference.rti_step(x, w, &[0.0; NX]).unwrap().u0, false)
    });
    ours.inputs
        .iter()
        .zip(&theirs.inputs)
        .flat_map(|(a, b)| a.iter().zip(b).map(|(p, q)| (p - q).abs()))
        .fold(0.0, f64::max)
}

#[test]
fn acados_comparable_loop_inputs_agree() {
    let diff = both_loops([0.0; NX], 4.0, 4.0);
    assert!(diff < 1e-6, "max |u0 difference| = {diff:e}");
}

#[test]
fn constrained_loop_inputs_agree() {
    let diff = both_loops([-2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], 10.0, 4.0);
    assert!(diff < 1e-6, "max |u0 difference| = {diff:e}");
}
