//! Closed loop on the nominal model (70 s, 4 m/s wind with sinusoidal gusts, perfect preview):
//! the wind-aware MPC holds position better than the same MPC with zero preview, and no step fails.
use windmpc_baselines::nominal::{Preview, gusty_wind, run};

#[test]
fn wind_preview_lowers_the_x_error_and_no_step_fails() {
    let aware = run(mpc_generated::DEFAULT_PARAMS, 70.0, gusty_wind, Preview::Perfect);
    let unaware = run(mpc_generated::DEFAULT_PARAMS, 70.0, gusty_wind, Preview::None);
    assert_eq!(aware.failures, 0);
    assert_eq!(unaware.failures, 0);
    let ratio = aware.rmse[0] / unaware.rmse[0];
    println!("x RMSE: preview {:.4} m, none {:.4} m, ratio {ratio:.3}", aware.rmse[0], unaware.rmse[0]);
    // With the perfect preview of the nominal model the feed-forward is all but exact: measured
    // ratio 0.053 on s500 and 0.051 on hexa, asserted < 0.075. A preview 0.1 s late (three stages
    // of s500) gives 0.094 and fails; so does one that helps only a little.
    assert!(ratio < 0.075, "preview {:?} vs none {:?}: ratio {ratio}", aware.rmse, unaware.rmse);
    // The unaware loop must really be disturbed (otherwise the comparison says nothing).
    assert!(unaware.rmse[0] > 0.01, "{:?}", unaware.rmse);
}
