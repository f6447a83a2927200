//! The estimate's latency jitter and the offboard link's jitter against their definitions
//! (`Physics::jitter`): a standard deviation of the model file's sigma, a clip at
//! +-3 sigma, never negative, the link keeping order.
//! `cargo test --release -p windmpc-sim --test jitter`.
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};
use windmpc_model::EstimateNoise;
use windmpc_sim::RigidBodyState;
use windmpc_sim::closed_loop::command_due;
use windmpc_sim::estimate::StateEstimator;

/// Standard deviation of a standard normal clipped at +-3 (the tails moved onto +-3):
/// `sqrt(1 - 2 Q(3) - 6 phi(3) + 18 Q(3))` = 0.99750.
const CLIPPED_SD: f64 = 0.99750;

fn sd(v: &[f64]) -> f64 {
    let m = v.iter().sum::<f64>() / v.len() as f64;
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
}

#[test]
fn estimate_latency_jitter_has_its_sigma_and_clip() {
    let dt = 1.0 / 1200.0;
    let (latency, jitter) = (0.01, 0.002);
    let noise = EstimateNoise {
        position_noise: 0.0,
        position_drift: 0.0,
        drift_time: 10.0,
        velocity_noise: 0.0,
        attitude_noise: 0.0,
        latency,
    };
    let mut est = StateEstimator::with_jitter(&noise, dt, 3, jitter);
    // The state's x position is the time it was recorded, so an estimate's age is readable.
    let mut now = 0.0;
    for k in 0..2400 {
        now = k as f64 * dt;
        let mut s = RigidBodyState::at_rest([now, 0.0, 0.0], 5.0);
        s.velocity = [0.0; 3];
        est.record(now, &s);
    }
    let ages: Vec<f64> = (0..20_000).map(|_| now - est.estimate().unwrap().position[0]).collect();
    let mean = ages.iter().sum::<f64>() / ages.len() as f64;
    let s = sd(&ages);
    // Rounding to whole steps adds dt^2 / 12 of variance.
    let expected = ((jitter * CLIPPED_SD).powi(2) + dt * dt / 12.0).sqrt();
    eprintln!("age mean {mean:.5} s, sd {s:.5} s (expected {expected:.5})");
    // 20000 draws: the sd's relative standard error is 0.5 %.
    assert!((s / expected - 1.0).abs() < 0.03, "{s} against {expected}");
    assert!((mean - latency).abs() < 1e-4, "{mean}");
    let (lo, hi) = ages.iter().fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
    assert!(hi <= latency + 3.0 * jitter + dt / 2.0 + 1e-12 && lo >= latency - 3.0 * jitter - dt / 2.0 - 1e-12);
    // The clip is reached (a 3-sigma draw in 20000 happens ~50 times).
    assert!(hi > latency + 3.0 * jitter - dt, "{hi}");
    // Without jitter every estimate is exactly the latency old (to a step).
    let mut fixed = StateEstimator::with_jitter(&noise, dt, 3, 0.0);
    for k in 0..100 {
        fixed.record(k as f64 * dt, &RigidBodyState::at_rest([k as f64 * dt, 0.0, 0.0], 5.0));
    }
    let age = 99.0 * dt - fixed.estimate().unwrap().position[0];
    assert!((age - (latency / dt).round() * dt).abs() < 1e-12, "{age}");
}

#[test]
fn link_jitter_has_its_sigma_clip_and_keeps_order() {
    let dt = 1.0 / 1200.0;
    let (latency_steps, jitter) = (18u64, 0.003);
    let mut rng = StdRng::seed_from_u64(9);
    let mut extra = Vec::new();
    for k in 0..20_000u64 {
        let n: f64 = StandardNormal.sample(&mut rng);
        let due = command_due(k * 40, latency_steps, jitter, n, dt, 0);
        extra.push((due as f64 - (k * 40 + latency_steps) as f64) * dt);
        assert!(due >= k * 40, "never before it was sent");
    }
    let expected = ((jitter * CLIPPED_SD).powi(2) + dt * dt / 12.0).sqrt();
    let s = sd(&extra);
    eprintln!("link extra delay sd {s:.5} s (expected {expected:.5})");
    assert!((s / expected - 1.0).abs() < 0.03, "{s} against {expected}");
    let max = extra.iter().fold(0.0f64, |a, &x| a.max(x.abs()));
    assert!(max <= (3.0 * jitter / dt).round() * dt + 1e-12, "{max}");
    // Clipped: an absurd draw moves the command by 3 sigma only.
    assert_eq!(
        command_due(1000, latency_steps, jitter, 50.0, dt, 0),
        1000 + latency_steps + (3.0 * jitter / dt).round() as u64
    );
    // Order: a command never arrives before the previous one.
    assert_eq!(command_due(1000, latency_steps, jitter, -3.0, dt, 1020), 1020);
    // No jitter: exactly the latency.
    assert_eq!(command_due(1000, latency_steps, 0.0, 2.0, dt, 0), 1000 + latency_steps);
}
