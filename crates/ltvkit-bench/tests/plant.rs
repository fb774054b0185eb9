//! The ground-truth plants against independent computations: exact ZOH solutions, analytic
//! discretizations, Taylor series, and the disturbance-free plants.

use std::f64::consts::PI;

use ltvkit::discretize::zoh;
use ltvkit::metrics::prediction_loss;
use ltvkit_bench::baseline::{baseline, BaselineKind};
use ltvkit_bench::config::{Config, Frame, PlantConfig};
use ltvkit_bench::experiment::{self, Split};
use ltvkit_bench::plant::{Plant, Scenario};
use nalgebra::{DMatrix, DVector, Dyn, Matrix, Storage};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// `exp(M)` by its Taylor series, for `‖M‖` well below 1.
fn exp_series(m: &DMatrix<f64>) -> DMatrix<f64> {
    let n = m.nrows();
    let mut sum = DMatrix::identity(n, n);
    let mut term = DMatrix::identity(n, n);
    for i in 1..40 {
        term = &term * m / i as f64;
        sum += &term;
    }
    sum
}

/// The ZOH of `ẋ = A_c x + B_c u` by the Taylor series of the augmented matrix.
fn zoh_series(a_c: &DMatrix<f64>, b_c: &DMatrix<f64>, dt: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let (n, m) = (a_c.nrows(), b_c.ncols());
    let mut aug = DMatrix::zeros(n + m, n + m);
    aug.view_mut((0, 0), (n, n)).copy_from(&(a_c * dt));
    aug.view_mut((0, n), (n, m)).copy_from(&(b_c * dt));
    let e = exp_series(&aug);
    (
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
    )
}

fn max_abs_diff<S: Storage<f64, Dyn, Dyn>>(a: &Matrix<f64, Dyn, Dyn, S>, b: &DMatrix<f64>) -> f64 {
    (a - b).abs().max()
}

/// RK4 trajectory vs the exact ZOH recursion; returns max error relative to max state norm.
fn rk4_vs_zoh(scenario: Scenario, config: &PlantConfig, u: &[f64], x0: [f64; 2]) -> f64 {
    let plant = Plant::new(scenario, config).unwrap();
    let p = plant.parameters_at_step(0);
    let (a_c, b_c) = Plant::continuous(p);
    let (a, b) = zoh(&a_c, &b_c, config.dt).unwrap();
    let states = plant.simulate(x0, u, &mut rng(0));
    let mut x = DVector::from_column_slice(&x0);
    let (mut err, mut scale) = (0.0f64, 0.0f64);
    for (k, s) in states.iter().enumerate() {
        let sim = DVector::from_column_slice(s);
        err = err.max((&sim - &x).norm());
        scale = scale.max(x.norm());
        if k < u.len() {
            x = &a * &x + &b * u[k];
        }
    }
    err / scale
}

fn frozen_config() -> PlantConfig {
    PlantConfig {
        omega_p: 0.0,
        ..PlantConfig::default()
    }
}

#[test]
fn rk4_with_frozen_parameters_matches_exact_zoh_over_1000_steps() {
    let config = frozen_config();
    let plant = Plant::new(Scenario::Ltv, &config).unwrap();
    // ω_p = 0 freezes C_s cos²(π/4) and C_d (1.5 + 1).
    assert_eq!(plant.parameters(0, 0.0), plant.parameters(999, 9.995));
    let u = ltvkit_bench::excite::chirp(
        &Config::default().excitation,
        0.1,
        3.0,
        config.dt,
        1000,
        &mut rng(3),
    );
    let rel = rk4_vs_zoh(Scenario::Ltv, &config, &u, [0.3, -0.2]);
    eprintln!("RK4 vs exact ZOH, 1000 steps: relative error {rel:.2e}");
    assert!(rel < 1e-9, "{rel}");
}

#[test]
fn rk4_with_one_frame_and_no_jumps_matches_exact_zoh() {
    let config = PlantConfig {
        frames: vec![Frame {
            mass: 0.7,
            spring: 4.0,
            damping: 0.2,
        }],
        velocity_jump_std: 0.0,
        ..PlantConfig::default()
    };
    let u: Vec<f64> = (0..1000).map(|k| (0.37 * k as f64).sin()).collect();
    let rel = rk4_vs_zoh(Scenario::InstReconfig, &config, &u, [1.0, 0.5]);
    assert!(rel < 1e-9, "{rel}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    #[test]
    fn rk4_matches_zoh_for_random_constant_parameters(
        mass in 0.3f64..3.0,
        spring in 0.0f64..8.0,
        damping in -0.2f64..2.0,
        // h = dt / 20 <= 1 ms keeps the RK4 truncation error (≈ N (ω h)^5 / 120 for the
        // fastest ω ≈ 5.2 rad/s of this range) well below the 1e-9 tolerance.
        dt_ms in 1u32..=20,
        x0 in prop::array::uniform2(-2.0f64..2.0),
        seed in 0u64..1000,
    ) {
        let dt = dt_ms as f64 * 1e-3;
        let config = PlantConfig {
            dt,
            horizon: 200.0 * dt,
            frame_length: 200.0 * dt,
            frames: vec![Frame { mass, spring, damping }],
            velocity_jump_std: 0.0,
            substeps: 20,
            ..PlantConfig::default()
        };
        let u = ltvkit_bench::excite::chirp(
            &Config::default().excitation, 0.5, 2.0, dt, 200, &mut rng(seed),
        );
        let rel = rk4_vs_zoh(Scenario::InstReconfig, &config, &u, x0);
        prop_assert!(rel < 1e-9, "relative error {}", rel);
    }

    #[test]
    fn zoh_matches_taylor_series_on_random_systems(
        n in 1usize..5,
        m in 1usize..3,
        entries in prop::collection::vec(-3.0f64..3.0, 25 + 10),
        dt in 0.001f64..0.1,
    ) {
        let a_c = DMatrix::from_fn(n, n, |i, j| entries[i * 5 + j]);
        let b_c = DMatrix::from_fn(n, m, |i, j| entries[25 + i * 2 + j]);
        let (a, b) = zoh(&a_c, &b_c, dt).unwrap();
        let (a_ref, b_ref) = zoh_series(&a_c, &b_c, dt);
        prop_assert!(max_abs_diff(&a, &a_ref) < 1e-12);
        prop_assert!(max_abs_diff(&b, &b_ref) < 1e-12);
    }
}

/// Closed-form ZOH of `ż = v, v̇ = -c v + g u` (no spring): the case where `A_c` is singular.
fn zoh_without_spring(c: f64, g: f64, dt: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let e = (-c * dt).exp();
    let phi = (1.0 - e) / c; // ∫_0^dt e^{-c s} ds
    let a = DMatrix::from_row_slice(2, 2, &[1.0, phi, 0.0, e]);
    let b = DMatrix::from_row_slice(2, 1, &[g * (dt - phi) / c, g * phi]);
    (a, b)
}

#[test]
fn zoh_where_the_spring_vanishes_is_finite_and_matches_closed_form_and_series() {
    // 1.5 ω_p t + π/4 = π/2 at t = 1 s = step 100.
    let config = PlantConfig {
        omega_p: PI / 6.0,
        ..PlantConfig::default()
    };
    let plant = Plant::new(Scenario::Ltv, &config).unwrap();
    let p = plant.parameters_at_step(100);
    assert!(p.spring.abs() < 1e-30, "C_s(t_100) = {}", p.spring);
    let model = plant.linearization().unwrap();
    let (a, b) = (model.a(100), model.b(100));
    assert!(a.iter().chain(b.iter()).all(|v| v.is_finite()));
    let (a_ref, b_ref) = zoh_without_spring(p.damping / p.mass, 1.0 / p.mass, config.dt);
    assert!(max_abs_diff(&a, &a_ref) < 1e-12, "{a} vs {a_ref}");
    assert!(max_abs_diff(&b, &b_ref) < 1e-12, "{b} vs {b_ref}");

    // And with an exactly singular A_c.
    let a_c = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, -1.25]);
    let b_c = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
    let (a, b) = zoh(&a_c, &b_c, 0.01).unwrap();
    let (a_ref, b_ref) = zoh_without_spring(1.25, 1.0, 0.01);
    let (a_ser, b_ser) = zoh_series(&a_c, &b_c, 0.01);
    assert!(max_abs_diff(&a, &a_ref) < 1e-12 && max_abs_diff(&b, &b_ref) < 1e-12);
    assert!(max_abs_diff(&a, &a_ser) < 1e-12 && max_abs_diff(&b, &b_ser) < 1e-12);
}

#[test]
fn linearization_predicts_the_ltv_test_split_and_nominal_lti_does_worse() {
    let config = Config::default();
    let test = experiment::generate(&config, Scenario::Ltv, Split::Test).unwrap();
    let plant = Plant::new(Scenario::Ltv, &config.plant).unwrap();
    let lin = prediction_loss(
        &baseline(&plant, BaselineKind::Linearization).unwrap(),
        &test.view(),
    )
    .unwrap();
    let lti = prediction_loss(
        &baseline(&plant, BaselineKind::NominalLti).unwrap(),
        &test.view(),
    )
    .unwrap();
    eprintln!(
        "ltv test split: linearization loss {:.4e} ± {:.2e}, nominal-lti loss {:.4e} ± {:.2e}",
        lin.mean, lin.std, lti.mean, lti.std
    );
    assert!(lin.mean <= 0.05, "{}", lin.mean);
    assert!(lti.mean > 5.0 * lin.mean, "{} vs {}", lti.mean, lin.mean);
}

#[test]
fn baseline_losses_of_every_scenario_are_finite() {
    let config = Config::default();
    for scenario in Scenario::ALL {
        let test = experiment::generate(&config, scenario, Split::Test).unwrap();
        let plant = Plant::new(scenario, &config.plant).unwrap();
        for kind in BaselineKind::ALL {
            let loss = prediction_loss(&baseline(&plant, kind).unwrap(), &test.view()).unwrap();
            eprintln!("{scenario:>13} {kind:>13}: test loss {:.4e}", loss.mean);
            assert!(loss.mean.is_finite() && loss.diverged == 0);
        }
    }
}

#[test]
fn linearization_is_the_zoh_of_the_frozen_parameters_and_one_step_accurate() {
    let plant = Plant::new(Scenario::Ltv, &PlantConfig::default()).unwrap();
    let model = plant.linearization().unwrap();
    assert_eq!(model.horizon(), 1000);
    let mut r = rng(5);
    for k in [0, 1, 333, 999] {
        let (a_c, b_c) = Plant::continuous(plant.parameters_at_step(k));
        let (a_ref, b_ref) = zoh_series(&a_c, &b_c, plant.dt());
        assert!(max_abs_diff(&model.a(k), &a_ref) < 1e-12);
        assert!(max_abs_diff(&model.b(k), &b_ref) < 1e-12);
        // Parameters vary inside the period, so one step differs by O(ω_p dt²) only.
        let x = [1.0, -1.0];
        let next = plant.step(k, x, 2.0, &mut r);
        let lin = model.a(k) * DVector::from_column_slice(&x) + model.b(k) * 2.0;
        let err = (DVector::from_column_slice(&next) - lin).norm();
        assert!(err < 1e-4, "step {k}: {err}");
    }
}

#[test]
fn nominal_lti_uses_nominal_or_frame_zero_parameters_at_every_step() {
    let config = PlantConfig::default();
    for scenario in Scenario::ALL {
        let plant = Plant::new(scenario, &config).unwrap();
        let model = plant.nominal_lti().unwrap();
        assert_eq!(model.horizon(), plant.steps());
        let f = if scenario.is_reconfiguring() {
            config.frames[0]
        } else {
            Frame {
                mass: config.mass,
                spring: config.spring,
                damping: config.damping,
            }
        };
        let (a_c, b_c) = Plant::continuous(ltvkit_bench::plant::Parameters {
            mass: f.mass,
            spring: f.spring,
            damping: f.damping,
        });
        let (a_ref, b_ref) = zoh_series(&a_c, &b_c, config.dt);
        for k in [0, 500, 999] {
            assert!(max_abs_diff(&model.a(k), &a_ref) < 1e-12);
            assert!(max_abs_diff(&model.b(k), &b_ref) < 1e-12);
        }
    }
}

#[test]
fn schedules_follow_the_paper() {
    let config = PlantConfig::default();
    let w = config.omega_p;
    let ltv = Plant::new(Scenario::Ltv, &config).unwrap();
    let t = 3.21;
    let p = ltv.parameters(321, t);
    assert!((p.spring - config.spring * (1.5 * w * t + PI / 4.0).cos().powi(2)).abs() < 1e-15);
    assert!((p.damping - config.damping * (1.5 + (w * t).cos())).abs() < 1e-15);
    assert_eq!(p.mass, config.mass);

    let inst = Plant::new(Scenario::InstReconfig, &config).unwrap();
    let mixed = Plant::new(Scenario::Reconfig, &config).unwrap();
    for k in 0..1000 {
        let frame = config.frames[k / 200];
        let p = inst.parameters_at_step(k);
        assert_eq!(
            (p.mass, p.spring, p.damping),
            (frame.mass, frame.spring, frame.damping)
        );
        let q = mixed.parameters_at_step(k);
        let t = k as f64 * config.dt;
        assert_eq!(q.mass, frame.mass);
        assert!((q.spring - frame.spring * (1.5 * w * t + PI / 4.0).cos().powi(2)).abs() < 1e-14);
        assert!((q.damping - frame.damping * (1.5 + (w * t).cos())).abs() < 1e-14);
    }
    // The end of period 199 (t = 2 s) still belongs to frame 0.
    assert_eq!(inst.parameters(199, 2.0).mass, config.frames[0].mass);
    assert_eq!(inst.parameters(200, 2.0).mass, config.frames[1].mass);
    // A frame table shorter than the horizon is cycled.
    let short = PlantConfig {
        frames: config.frames[..2].to_vec(),
        ..config.clone()
    };
    let cyc = Plant::new(Scenario::InstReconfig, &short).unwrap();
    assert_eq!(cyc.parameters_at_step(400).mass, config.frames[0].mass);
    assert_eq!(cyc.parameters_at_step(600).mass, config.frames[1].mass);
}

#[test]
fn reconfiguration_times_are_the_interior_frame_boundaries() {
    let config = PlantConfig::default();
    for scenario in Scenario::ALL {
        let times = Plant::new(scenario, &config)
            .unwrap()
            .reconfiguration_times();
        if scenario.is_reconfiguring() {
            assert_eq!(times.len(), 4);
            for (t, expected) in times.iter().zip([2.0, 4.0, 6.0, 8.0]) {
                assert!((t - expected).abs() < 1e-12);
            }
        } else {
            assert!(times.is_empty());
        }
    }
}

/// A trajectory of `scenario` and, at each step, the disturbance-free plant's step from the
/// same state with the same input: the increments' difference is the disturbance's effect.
fn increments_vs(
    scenario: Scenario,
    config: &PlantConfig,
    clean: &PlantConfig,
    x0: [f64; 2],
    u: &[f64],
) -> Vec<([f64; 2], f64)> {
    let plant = Plant::new(scenario, config).unwrap();
    let reference = Plant::new(scenario, clean).unwrap();
    let mut r = rng(11);
    let mut x = x0;
    let mut out = Vec::new();
    for (k, &uk) in u.iter().enumerate() {
        let next = plant.step(k, x, uk, &mut r);
        let undisturbed = reference.step(k, x, uk, &mut rng(0));
        out.push((
            x,
            (next[1] - undisturbed[1]).abs() + (next[0] - undisturbed[0]).abs(),
        ));
        x = next;
    }
    out
}

#[test]
fn nld_disturbance_acts_only_near_its_centre() {
    // A narrow zone where every step kicks: far from it no step is ever disturbed.
    let config = PlantConfig {
        disturbance_width: 0.1,
        disturbance_rate: 1.0,
        ..PlantConfig::default()
    };
    let clean = PlantConfig {
        disturbance_std: 0.0,
        ..config.clone()
    };
    let (zd, wd) = (config.disturbance_center, config.disturbance_width);
    let (mut near, mut far, mut kicked_near) = (0usize, 0usize, 0usize);
    for (i, x0) in [[2.0, 0.0], [1.5, 1.0], [0.0, 0.0], [3.0, -2.0]]
        .iter()
        .enumerate()
    {
        let u: Vec<f64> = (0..1000)
            .map(|k| 4.0 * (0.002 * (k * k) as f64 * 0.01 + i as f64).sin() + 2.0)
            .collect();
        for (x, diff) in increments_vs(Scenario::Nld, &config, &clean, *x0, &u) {
            let distance = (x[0] - zd).abs() / wd;
            if distance > 8.0 {
                far += 1;
                assert!(diff < 1e-14, "x1 = {}: {diff}", x[0]);
            } else if distance < 0.5 {
                near += 1;
                kicked_near += usize::from(diff > 1e-6);
            }
        }
    }
    assert!(near > 20 && far > 1000, "near {near}, far {far}");
    // Within half a width the chance is above exp(-1/8) = 0.88.
    assert!(
        kicked_near * 10 >= near * 8,
        "{kicked_near} of {near} near steps kicked"
    );
    // NL is NLD without the disturbance.
    let nl = increments_vs(Scenario::Nl, &config, &clean, [zd, 0.0], &[0.0; 50]);
    assert!(nl.iter().all(|(_, d)| *d == 0.0));
}

/// With a zone far wider than the motion, the kick chance is the rate at every step and the
/// kick is a velocity jump of standard deviation σ_d: both within binomial and sampling error.
#[test]
fn nld_kicks_come_at_the_configured_rate_and_size() {
    // Without the cubic damping, which would shrink a large kick within the step.
    let config = PlantConfig {
        disturbance_width: 1e6,
        cubic_damping: 0.0,
        ..PlantConfig::default()
    };
    let clean = PlantConfig {
        disturbance_std: 0.0,
        ..config.clone()
    };
    let plant = Plant::new(Scenario::Nld, &config).unwrap();
    let reference = Plant::new(Scenario::Nld, &clean).unwrap();
    let mut r = rng(5);
    let steps = 4000;
    let mut jumps = Vec::new();
    for k in 0..steps {
        let x = [0.3, -0.2];
        let next = plant.step(k % 1000, x, 0.5, &mut r);
        let undisturbed = reference.step(k % 1000, x, 0.5, &mut rng(0));
        let dv = next[1] - undisturbed[1];
        if dv != 0.0 {
            jumps.push(dv);
        }
    }
    let rate = jumps.len() as f64 / steps as f64;
    let expected = config.disturbance_rate;
    let sigma = (expected * (1.0 - expected) / steps as f64).sqrt();
    assert!((rate - expected).abs() < 4.0 * sigma, "rate {rate}");
    // One step after the kick the velocity offset is the kick, damped by about C_d dt / m.
    let std = (jumps.iter().map(|v| v * v).sum::<f64>() / jumps.len() as f64).sqrt();
    assert!(
        (std / config.disturbance_std - 1.0).abs() < 0.15,
        "kick std {std}"
    );
}

#[test]
fn velocity_jumps_happen_only_at_frame_boundaries() {
    let config = PlantConfig::default();
    let clean = PlantConfig {
        velocity_jump_std: 0.0,
        ..config.clone()
    };
    let u: Vec<f64> = (0..1000).map(|k| (0.05 * k as f64).sin()).collect();
    for scenario in [Scenario::InstReconfig, Scenario::Reconfig] {
        let plant = Plant::new(scenario, &config).unwrap();
        for (k, (_, diff)) in increments_vs(scenario, &config, &clean, [0.5, 0.0], &u)
            .into_iter()
            .enumerate()
        {
            if k > 0 && k % 200 == 0 {
                assert!(plant.is_frame_boundary(k));
                assert!(diff > 1e-6, "{scenario} step {k}: no jump");
            } else {
                assert!(!plant.is_frame_boundary(k));
                assert_eq!(diff, 0.0, "{scenario} step {k}");
            }
        }
    }
    // The jump is a velocity jump: position changes only through its integral over one step.
    let plant = Plant::new(Scenario::InstReconfig, &config).unwrap();
    let reference = Plant::new(Scenario::InstReconfig, &clean).unwrap();
    let (x, mut r) = ([0.5, 0.0], rng(2));
    let jumped = plant.step(200, x, 0.0, &mut r);
    let dv = {
        use rand_distr::Distribution;
        let xi: f64 = rand_distr::StandardNormal.sample(&mut rng(2));
        config.velocity_jump_std * xi
    };
    let expected = reference.step(200, [x[0], x[1] + dv], 0.0, &mut rng(0));
    assert_eq!(jumped, expected);
}

#[test]
fn nonlinear_plants_saturate_the_input_and_linear_ones_do_not() {
    let config = PlantConfig::default();
    let x = [0.3, 0.4];
    for scenario in Scenario::ALL {
        let plant = Plant::new(scenario, &config).unwrap();
        let big = plant.step(7, x, 1e3, &mut rng(1));
        let limit = plant.step(7, x, config.saturation, &mut rng(1));
        assert_eq!(big == limit, scenario.is_nonlinear(), "{scenario}");
        let neg = plant.step(7, x, -1e3, &mut rng(1));
        let neg_limit = plant.step(7, x, -config.saturation, &mut rng(1));
        assert_eq!(neg == neg_limit, scenario.is_nonlinear(), "{scenario}");
    }
}

#[test]
fn cubic_damping_matches_an_independent_rk4_of_the_nl_equation() {
    // Reference: plain RK4 written out on the paper's NL equation with 100 substeps per sample.
    let config = PlantConfig::default();
    let plant = Plant::new(Scenario::Nl, &config).unwrap();
    let f = |t: f64, x: [f64; 2], u: f64| {
        let cs = config.spring * (1.5 * config.omega_p * t + PI / 4.0).cos().powi(2);
        let cd = config.damping * (1.5 + (config.omega_p * t).cos());
        let a = (-cs * x[0] - (cd + config.cubic_damping * x[1] * x[1]) * x[1]
            + u.clamp(-config.saturation, config.saturation))
            / config.mass;
        [x[1], a]
    };
    let mut x = [0.5, 2.0];
    let mut y = x;
    for k in 0..300 {
        let u = 15.0 * (0.02 * k as f64).sin();
        x = plant.step(k, x, u, &mut rng(0));
        let h = config.dt / 100.0;
        for s in 0..100 {
            let t = k as f64 * config.dt + s as f64 * h;
            let k1 = f(t, y, u);
            let k2 = f(
                t + h / 2.0,
                [y[0] + h / 2.0 * k1[0], y[1] + h / 2.0 * k1[1]],
                u,
            );
            let k3 = f(
                t + h / 2.0,
                [y[0] + h / 2.0 * k2[0], y[1] + h / 2.0 * k2[1]],
                u,
            );
            let k4 = f(t + h, [y[0] + h * k3[0], y[1] + h * k3[1]], u);
            for i in 0..2 {
                y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
    }
    let err = ((x[0] - y[0]).powi(2) + (x[1] - y[1]).powi(2)).sqrt();
    assert!(err < 1e-9, "{err}");
}

#[test]
fn frame_length_not_a_multiple_of_dt_is_rejected_by_name() {
    let config = PlantConfig {
        frame_length: 2.005,
        ..PlantConfig::default()
    };
    for scenario in Scenario::ALL {
        let err = Plant::new(scenario, &config).unwrap_err().to_string();
        assert!(err.contains("frame_length"), "{err}");
    }
    let bad_horizon = PlantConfig {
        horizon: 10.003,
        ..PlantConfig::default()
    };
    let err = Plant::new(Scenario::Ltv, &bad_horizon)
        .unwrap_err()
        .to_string();
    assert!(err.contains("horizon"), "{err}");
}

#[test]
fn scenario_names_round_trip_and_unknown_names_list_the_valid_ones() {
    for s in Scenario::ALL {
        assert_eq!(s.name().parse::<Scenario>().unwrap(), s);
        assert_eq!(s.to_string(), s.name());
    }
    assert_eq!(Scenario::InstReconfig.label(), "LTV inst reconfig");
    let err = "ltvv".parse::<Scenario>().unwrap_err().to_string();
    for s in Scenario::ALL {
        assert!(err.contains(s.name()), "{err}");
    }
    assert!("lin".parse::<BaselineKind>().is_err());
    assert_eq!(
        "nominal-lti".parse::<BaselineKind>().unwrap(),
        BaselineKind::NominalLti
    );
}

#[test]
fn steps_beyond_the_horizon_follow_the_same_schedule() {
    let config = PlantConfig {
        horizon: 0.5,
        ..PlantConfig::default()
    };
    let short = Plant::new(Scenario::Reconfig, &config).unwrap();
    let long = Plant::new(Scenario::Reconfig, &PlantConfig::default()).unwrap();
    let x = [0.2, -0.1];
    for k in [50, 77, 200, 999] {
        assert_eq!(
            short.step(k, x, 1.0, &mut rng(4)),
            long.step(k, x, 1.0, &mut rng(4)),
            "step {k}"
        );
    }
}

#[test]
fn plant_is_shareable_across_threads() {
    fn assert_traits<T: Clone + std::fmt::Debug + Send + Sync>() {}
    assert_traits::<Plant>();
    let debug = format!(
        "{:?}",
        Plant::new(Scenario::Nld, &PlantConfig::default()).unwrap()
    );
    assert!(
        debug.contains("Nld") && debug.len() < 2000,
        "{}",
        debug.len()
    );
}

/// Runs simulated side by side are bitwise the runs simulated alone, in every scenario (the
/// random jumps and kicks included), for every number of lanes.
#[test]
fn side_by_side_runs_are_bitwise_the_runs_alone() {
    use ltvkit_bench::plant::LANES;
    let config = Config::default();
    for scenario in Scenario::ALL {
        let plant = Plant::new(scenario, &config.plant).unwrap();
        let n = plant.steps();
        for runs in 1..=LANES {
            let x0: Vec<[f64; 2]> = (0..runs)
                .map(|i| [0.3 * i as f64 - 0.5, 1.0 - 0.4 * i as f64])
                .collect();
            let u: Vec<Vec<f64>> = (0..runs)
                .map(|i| {
                    (0..n)
                        .map(|k| 8.0 * ((k * (i + 2)) as f64 * 0.013).sin())
                        .collect()
                })
                .collect();
            let mut rngs: Vec<ChaCha8Rng> = (0..runs).map(|i| rng(10 + i as u64)).collect();
            let together = plant
                .simulate_lanes(
                    &x0,
                    &u.iter().map(Vec::as_slice).collect::<Vec<_>>(),
                    &mut rngs.iter_mut().collect::<Vec<_>>(),
                )
                .unwrap();
            for i in 0..runs {
                let alone = plant.simulate(x0[i], &u[i], &mut rng(10 + i as u64));
                let bits = |s: &[[f64; 2]]| -> Vec<u64> {
                    s.iter().flatten().map(|v| v.to_bits()).collect()
                };
                assert_eq!(
                    bits(&together[i]),
                    bits(&alone),
                    "{scenario}, run {i} of {runs}"
                );
            }
        }
    }
}

#[test]
fn side_by_side_runs_of_mismatched_shapes_are_errors() {
    use ltvkit_bench::plant::LANES;
    let plant = Plant::new(Scenario::Ltv, &Config::default().plant).unwrap();
    let (long, short) = (vec![0.0; 10], vec![0.0; 9]);
    let mut a = rng(1);
    let mut b = rng(2);
    let err = plant
        .simulate_lanes(&[[0.0; 2]; 2], &[&long, &short], &mut [&mut a, &mut b])
        .unwrap_err();
    assert!(err.to_string().contains("run 1"), "{err}");
    let err = plant
        .simulate_lanes(&[[0.0; 2]; 2], &[&long], &mut [&mut a])
        .unwrap_err();
    assert!(err.to_string().contains("(2, 1, 1)"), "{err}");
    let many = vec![[0.0; 2]; LANES + 1];
    let commands = vec![long.as_slice(); LANES + 1];
    let mut rngs: Vec<ChaCha8Rng> = (0..=LANES as u64).map(rng).collect();
    let err = plant
        .simulate_lanes(&many, &commands, &mut rngs.iter_mut().collect::<Vec<_>>())
        .unwrap_err();
    assert!(
        err.to_string().contains(&format!("at most {LANES}")),
        "{err}"
    );
}
