//! Offset-free MPC: the plant's forces beyond the MPC's eq. (2) (rotor drag, blade
//! flapping, the motors) leave the paper's MPC a steady offset downwind; the disturbance
//! observer's `unaware+i` and `aware+i` remove it, and on a plant that is the MPC's own model
//! (nothing to remove) they cost little.
use windmpc_model::Model;
use windmpc_sim::closed_loop::{ControllerKind, RunConfig, RunResult, Site, run};
use windmpc_sim::experiments::fields::{FieldSpec, build};
use windmpc_sim::plant::Physics;
use windmpc_sim::vehicle::BoomConfig;
use windmpc_sim::wind_field::{Coherence, Steady, WindField};

fn model() -> Model {
    Model::load(mpc_generated::generated::MODEL_PATH).unwrap()
}

fn hover(model: &Model, field: &dyn WindField, c: ControllerKind, physics: Physics) -> RunResult {
    let mut cfg = RunConfig::new(c, BoomConfig::from_model(model), 15.0, 1, Site::Simulation);
    // The observer's time constant is 1 s: five of them before the window opens.
    cfg.settle = 5.0;
    cfg.physics = physics;
    let r = run(model, field, &cfg).unwrap();
    assert!(r.lost.is_none(), "{c} lost: {:?}", r.lost);
    r
}

#[test]
fn in_a_steady_wind_integral_action_removes_the_offset_the_unmodelled_forces_leave() {
    let m = model();
    let wind = Steady::headwind(4.0);
    for (paper, offset_free) in
        [(ControllerKind::Unaware, ControllerKind::UnawareI), (ControllerKind::Aware, ControllerKind::AwareI)]
    {
        let (a, b) = (hover(&m, &wind, paper, Physics::full()), hover(&m, &wind, offset_free, Physics::full()));
        println!(
            "steady 4 m/s: {paper} mean (x, z) ({:.4}, {:.4}) m, {offset_free} ({:.4}, {:.4}) m",
            a.mean[0], a.mean[2], b.mean[0], b.mean[2]
        );
        // Measured on the S500: unaware -0.25 m, aware -0.14 m downwind; a quarter of the
        // smaller would be 0.035 m. Require the offset to exist (else this test proves nothing)
        // and the integral controller to leave at most a fifth of it.
        assert!(a.mean[0] < -0.03, "{paper}: no offset to remove ({:.4} m)", a.mean[0]);
        assert!(b.mean[0].abs() < 0.2 * a.mean[0].abs(), "{offset_free} {:.4} vs {paper} {:.4}", b.mean[0], a.mean[0]);
        assert!(b.rmse[0] < a.rmse[0], "{offset_free} RMSE {:.4} vs {paper} {:.4}", b.rmse[0], a.rmse[0]);
        // Vertically the motors' and rotors' thrust differs from the model's T: also removed
        // (within 1 cm, or a fifth of the paper's controller's).
        assert!(b.mean[2].abs() < (0.2 * a.mean[2].abs()).max(0.01), "z: {:.4} vs {:.4}", b.mean[2], a.mean[2]);
    }
}

#[test]
fn on_the_mpcs_own_model_in_turbulence_integral_action_costs_little() {
    // The plant is eq. (2) alone: `aware+i` flies the model file's rotor drag, so it is taken
    // out here to make the plant `aware+i`'s own model too.
    let mut m = model();
    m.vehicle.rotor_drag = [0.0; 3];
    let field = build(&FieldSpec::Iec {
        mean: 4.0,
        coherence: Coherence::Kristensen,
        seed: 1,
        duration: 25.0,
        height: 2.0,
        uw: false,
        local: false,
    })
    .unwrap();
    let (a, b) = (
        hover(&m, &*field.field, ControllerKind::Aware, Physics::paper()),
        hover(&m, &*field.field, ControllerKind::AwareI, Physics::paper()),
    );
    println!("eq. (2) plant, IEC 4 m/s: aware x RMSE {:.4} m, aware+i {:.4} m", a.rmse[0], b.rmse[0]);
    // Nothing steady to remove; the estimate chases what the preview already explains. Allow
    // 50 % (measured well within) plus 5 mm.
    assert!(b.rmse[0] < 1.5 * a.rmse[0] + 0.005, "aware+i {:.4} vs aware {:.4}", b.rmse[0], a.rmse[0]);
}
