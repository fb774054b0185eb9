//! The tracking LQR against independent computations: a dense KKT solve of the whole
//! finite-horizon problem, and the DARE solved by the structure-preserving doubling algorithm.

use ltvkit::control::{design, simulate, Lqr, LqrWeights, StepFn, TrackingLaw};
use ltvkit::LtvModel;
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A random small tracking problem: model, weights, reference, initial state.
#[derive(Debug, Clone)]
struct Problem {
    model: LtvModel,
    weights: LqrWeights,
    reference: DMatrix<f64>,
    x0: DVector<f64>,
}

fn matrix(rows: usize, cols: usize, range: f64) -> impl Strategy<Value = DMatrix<f64>> {
    prop::collection::vec(-range..range, rows * cols)
        .prop_map(move |v| DMatrix::from_vec(rows, cols, v))
}

/// `MᵀM + floor·I`: symmetric, positive semi-definite (definite when floor > 0).
fn spd(n: usize, floor: f64) -> impl Strategy<Value = DMatrix<f64>> {
    matrix(n, n, 1.0).prop_map(move |m| m.transpose() * &m + DMatrix::identity(n, n) * floor)
}

fn problem() -> impl Strategy<Value = Problem> {
    (1usize..=4, 1usize..=3, 1usize..=8).prop_flat_map(|(p, q, n)| {
        (
            prop::collection::vec(matrix(p, p, 1.2), n),
            prop::collection::vec(matrix(p, q, 1.0), n),
            spd(p, 0.0),
            spd(q, 0.05),
            spd(p, 0.0),
            matrix(p, n + 1, 2.0),
            matrix(p, 1, 2.0),
        )
            .prop_map(|(a, b, q, r, h, reference, x0)| Problem {
                model: LtvModel::new(a, b, 0.1).unwrap(),
                weights: LqrWeights::new(q, r, h).unwrap(),
                reference,
                x0: x0.column(0).into_owned(),
            })
    })
}

/// Tracking cost `½ (x_N - r_N)ᵀ H (x_N - r_N) + ½ Σ_{k<N} (x_k - r_k)ᵀ Q (x_k - r_k) + u_kᵀ R u_k`.
fn cost(w: &LqrWeights, reference: &DMatrix<f64>, x: &DMatrix<f64>, u: &DMatrix<f64>) -> f64 {
    let n = u.ncols();
    let mut j = 0.0;
    for k in 0..n {
        let e = x.column(k) - reference.column(k);
        j += 0.5 * (e.transpose() * &w.q * &e)[(0, 0)];
        j += 0.5 * (u.column(k).transpose() * &w.r * u.column(k))[(0, 0)];
    }
    let e = x.column(n) - reference.column(n);
    j + 0.5 * (e.transpose() * &w.h * &e)[(0, 0)]
}

/// The LQR law applied to the model itself from `x0` by the core closed loop: states
/// p x (N+1), inputs q x N.
fn closed_loop(pb: &Problem, lqr: &Lqr) -> (DMatrix<f64>, DMatrix<f64>) {
    let run = simulate(lqr, &pb.model, pb.x0.as_slice()).unwrap();
    (run.x, run.u)
}

/// The whole problem as one equality-constrained QP over z = (x_1..x_N, u_0..u_{N-1}), solved
/// through its KKT system `[W Cᵀ; C 0] [z; λ] = [g; d]` by dense LU.
fn kkt_solve(pb: &Problem) -> (DMatrix<f64>, DMatrix<f64>) {
    let (p, q, n) = (pb.model.n_states(), pb.model.n_inputs(), pb.model.horizon());
    let (nx, nu) = (p * n, q * n);
    let nz = nx + nu;
    let xi = |k: usize| (k - 1) * p; // offset of x_k, k >= 1
    let ui = |k: usize| nx + k * q; // offset of u_k
    let mut kkt = DMatrix::zeros(nz + nx, nz + nx);
    let mut rhs = DVector::zeros(nz + nx);
    let w = &pb.weights;
    for k in 1..=n {
        let weight = if k == n { &w.h } else { &w.q };
        kkt.view_mut((xi(k), xi(k)), (p, p)).copy_from(weight);
        rhs.rows_mut(xi(k), p)
            .copy_from(&(weight * pb.reference.column(k)));
    }
    for k in 0..n {
        kkt.view_mut((ui(k), ui(k)), (q, q)).copy_from(&w.r);
    }
    // Row block k: x_{k+1} - A_k x_k - B_k u_k = 0 (x_0 known, moved to the right side).
    for k in 0..n {
        let row = nz + k * p;
        let mut put = |col: usize, block: &DMatrix<f64>| {
            kkt.view_mut((row, col), block.shape()).copy_from(block);
            kkt.view_mut((col, row), (block.ncols(), block.nrows()))
                .copy_from(&block.transpose());
        };
        put(xi(k + 1), &DMatrix::identity(p, p));
        put(ui(k), &(-pb.model.b(k)));
        if k == 0 {
            rhs.rows_mut(row, p).copy_from(&(pb.model.a(0) * &pb.x0));
        } else {
            put(xi(k), &(-pb.model.a(k)));
        }
    }
    let z = kkt.lu().solve(&rhs).expect("KKT system is nonsingular");
    let mut x = DMatrix::zeros(p, n + 1);
    x.set_column(0, &pb.x0);
    for k in 1..=n {
        x.set_column(k, &z.rows(xi(k), p));
    }
    let u = DMatrix::from_column_slice(q, n, z.rows(nx, nu).as_slice());
    (x, u)
}

fn close(a: &DMatrix<f64>, b: &DMatrix<f64>, tol: f64) -> bool {
    let scale = 1.0f64.max(b.amax());
    (a - b).amax() <= tol * scale
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn lqr_equals_dense_kkt_solution(pb in problem()) {
        let lqr = design(&pb.model, &pb.weights, &pb.reference).unwrap();
        let (x, u) = closed_loop(&pb, &lqr);
        let (x_ref, u_ref) = kkt_solve(&pb);
        prop_assert!(close(&u, &u_ref, 1e-9), "inputs\n{u}\nvs KKT\n{u_ref}");
        prop_assert!(close(&x, &x_ref, 1e-9), "states\n{x}\nvs KKT\n{x_ref}");
        let j_ref = cost(&pb.weights, &pb.reference, &x_ref, &u_ref);
        let j = cost(&pb.weights, &pb.reference, &x, &u);
        let j_value = lqr.cost_to_go(0, &pb.x0);
        let tol = 1e-9 * j_ref.abs().max(1.0);
        prop_assert!((j - j_ref).abs() <= tol, "cost {j} vs KKT {j_ref}");
        prop_assert!((j_value - j_ref).abs() <= tol, "value function {j_value} vs KKT {j_ref}");
    }

    /// When the reference is a zero-input trajectory of the model, the error `x - r` obeys the
    /// model itself, so the error-feedback law is the optimal one: it must equal the KKT
    /// solution. Its inputs are also `-K_k (x_k - r_k)` computed here from the gains.
    #[test]
    fn error_feedback_law_is_optimal_on_a_free_trajectory_of_the_model(pb in problem()) {
        let mut pb = pb;
        for k in 0..pb.model.horizon() {
            let next = pb.model.a(k) * pb.reference.column(k);
            pb.reference.set_column(k + 1, &next);
        }
        let lqr = design(&pb.model, &pb.weights, &pb.reference)
            .unwrap()
            .with_law(TrackingLaw::ErrorFeedback, &pb.reference)
            .unwrap();
        let (x, u) = closed_loop(&pb, &lqr);
        for k in 0..pb.model.horizon() {
            let by_hand = -(&lqr.k[k] * (x.column(k) - pb.reference.column(k)));
            prop_assert!((u.column(k) - &by_hand).amax() <= 1e-12 * by_hand.amax().max(1.0));
        }
        let (x_ref, u_ref) = kkt_solve(&pb);
        prop_assert!(close(&u, &u_ref, 1e-9), "inputs\n{u}\nvs KKT\n{u_ref}");
        prop_assert!(close(&x, &x_ref, 1e-9), "states\n{x}\nvs KKT\n{x_ref}");
    }

    #[test]
    fn cost_to_go_is_symmetric_positive_semidefinite(pb in problem()) {
        let lqr = design(&pb.model, &pb.weights, &pb.reference).unwrap();
        for (k, p) in lqr.p.iter().enumerate() {
            prop_assert_eq!(p, &p.transpose(), "P({}) not symmetric", k);
            let min = p.clone().symmetric_eigenvalues().min();
            prop_assert!(min >= -1e-10 * p.amax().max(1.0), "P({}) eigenvalue {}", k, min);
        }
    }
}

/// A random 4-state, 2-input LTV model over 60 steps, with full weights and a reference: the
/// core's design and closed loop (on the model as the true system, given as an `LtvModel` and as
/// a step function) equal the dense KKT solution of the whole problem.
#[test]
fn four_state_two_input_design_and_closed_loop_equal_the_dense_solution() {
    let (p, q, n) = (4, 2, 60);
    let mut rng = ChaCha8Rng::seed_from_u64(2026);
    let mut random = |rows: usize, cols: usize, range: f64| {
        DMatrix::from_fn(rows, cols, |_, _| rng.random_range(-range..range))
    };
    let a: Vec<_> = (0..n)
        .map(|_| DMatrix::identity(p, p) + random(p, p, 0.3))
        .collect();
    let b: Vec<_> = (0..n).map(|_| random(p, q, 1.0)).collect();
    let m = random(p, p, 1.0);
    let weights = LqrWeights::new(
        m.transpose() * &m + DMatrix::identity(p, p) * 0.1,
        DMatrix::from_row_slice(2, 2, &[0.5, 0.1, 0.1, 0.3]),
        DMatrix::identity(p, p) * 2.0,
    )
    .unwrap();
    let pb = Problem {
        model: LtvModel::new(a, b, 0.05).unwrap(),
        weights,
        reference: random(p, n + 1, 2.0),
        x0: random(p, 1, 1.0).column(0).into_owned(),
    };
    let lqr = design(&pb.model, &pb.weights, &pb.reference).unwrap();
    let (x_ref, u_ref) = kkt_solve(&pb);
    let (x, u) = closed_loop(&pb, &lqr);
    assert!(
        close(&u, &u_ref, 1e-9),
        "inputs differ from the KKT solution"
    );
    assert!(
        close(&x, &x_ref, 1e-9),
        "states differ from the KKT solution"
    );
    let model = &pb.model;
    let stepped = StepFn::new(p, q, |k, xk: &[f64], uk: &[f64], next: &mut [f64]| {
        let x = DVector::from_column_slice(xk);
        let u = DVector::from_column_slice(uk);
        next.copy_from_slice((model.a(k) * x + model.b(k) * u).as_slice());
    });
    let run = simulate(&lqr, stepped, pb.x0.as_slice()).unwrap();
    assert!(close(&run.u, &u_ref, 1e-9) && close(&run.x, &x_ref, 1e-9));
    let j_ref = cost(&pb.weights, &pb.reference, &x_ref, &u_ref);
    let j_value = lqr.cost_to_go(0, &pb.x0);
    assert!(
        (j_value - j_ref).abs() <= 1e-9 * j_ref.abs().max(1.0),
        "{j_value} vs {j_ref}"
    );
    let err = simulate(&lqr, &pb.model, &[0.0; 3])
        .unwrap_err()
        .to_string();
    assert!(err.contains("closed-loop initial state"), "{err}");
    let short = pb.model.steps(0..n - 1).unwrap();
    let err = simulate(&lqr, &short, pb.x0.as_slice())
        .unwrap_err()
        .to_string();
    assert!(err.contains("closed-loop system horizon"), "{err}");
}

/// Stabilizing DARE solution `X = AᵀXA - AᵀXB (R + BᵀXB)⁻¹ BᵀXA + Q` by the
/// structure-preserving doubling algorithm (quadratic convergence; no Riccati recursion).
fn dare_doubling(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> DMatrix<f64> {
    let n = a.nrows();
    let eye = DMatrix::<f64>::identity(n, n);
    let mut ak = a.clone();
    let mut gk = b * r.clone().try_inverse().unwrap() * b.transpose();
    let mut hk = q.clone();
    for _ in 0..100 {
        let w = (&eye + &gk * &hk).lu();
        let w_a = w.solve(&ak).unwrap();
        let w_g = w.solve(&gk).unwrap();
        let h_next = &hk + ak.transpose() * &hk * &w_a;
        let g_next = &gk + &ak * &w_g * ak.transpose();
        let a_next = &ak * &w_a;
        let change = (&h_next - &hk).amax() / h_next.amax();
        hk = 0.5 * (&h_next + h_next.transpose());
        gk = 0.5 * (&g_next + g_next.transpose());
        ak = a_next;
        if change < 1e-15 {
            return hk;
        }
    }
    panic!("doubling did not converge");
}

fn dare_gain(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    r: &DMatrix<f64>,
    x: &DMatrix<f64>,
) -> DMatrix<f64> {
    let g = r + b.transpose() * x * b;
    g.lu().solve(&(b.transpose() * x * a)).unwrap()
}

fn check_converges_to_dare(a: DMatrix<f64>, b: DMatrix<f64>, weights: LqrWeights, horizon: usize) {
    let x = dare_doubling(&a, &b, &weights.q, &weights.r);
    let gain = dare_gain(&a, &b, &weights.r, &x);
    let p = a.nrows();
    let model = LtvModel::time_invariant(a, b, horizon, 0.01).unwrap();
    let lqr = design(&model, &weights, &DMatrix::zeros(p, horizon + 1)).unwrap();
    let gain_err = (&lqr.k[0] - &gain).amax();
    let value_err = (&lqr.p[0] - &x).amax() / x.amax();
    assert!(
        gain_err <= 1e-8,
        "K_0 - K_dare = {gain_err:e}\n{}\n{gain}",
        lqr.k[0]
    );
    assert!(value_err <= 1e-8, "relative P_0 - X = {value_err:e}");
}

#[test]
fn long_horizon_gain_converges_to_dare_for_spring_mass_damper() {
    // Zero-order-hold-like discretization of m = 1, C_s = 2, C_d = 0.5 at dt = 0.01 (first order).
    let dt = 0.01;
    let a = DMatrix::from_row_slice(2, 2, &[1.0, dt, -2.0 * dt, 1.0 - 0.5 * dt]);
    let b = DMatrix::from_row_slice(2, 1, &[0.5 * dt * dt, dt]);
    let q = DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 0.1]));
    let weights = LqrWeights::new(q.clone(), DMatrix::from_element(1, 1, 1e-3), q).unwrap();
    check_converges_to_dare(a, b, weights, 4000);
}

#[test]
fn long_horizon_gain_converges_to_dare_for_unstable_multi_input_system() {
    let a = DMatrix::from_row_slice(3, 3, &[1.1, 0.3, 0.0, -0.2, 0.9, 0.4, 0.1, 0.0, 1.05]);
    let b = DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.2, 0.5, 0.0, 1.0]);
    let q = DMatrix::from_row_slice(3, 3, &[2.0, 0.5, 0.0, 0.5, 1.0, 0.1, 0.0, 0.1, 0.5]);
    let r = DMatrix::from_row_slice(2, 2, &[0.5, 0.1, 0.1, 0.3]);
    let weights = LqrWeights::new(q, r, DMatrix::zeros(3, 3)).unwrap();
    check_converges_to_dare(a, b, weights, 400);
}
