//! Finite-horizon LTV LQR with an affine tracking term (the paper's Algorithm 1 extended to a
//! reference).
//!
//! Minimizes, on the model `x(k+1) = A(k) x(k) + B(k) u(k)`,
//!
//! ```text
//! J = ½ (x_N - r_N)ᵀ H (x_N - r_N) + ½ Σ_{k<N} [(x_k - r_k)ᵀ Q (x_k - r_k) + u_kᵀ R u_k]
//! ```
//!
//! by the backward dynamic-programming recursion on the value function
//! `V_k(x) = ½ xᵀ P_k x - s_kᵀ x + c_k`:
//!
//! ```text
//! P_N = H, s_N = H r_N, c_N = ½ r_Nᵀ H r_N;  for k = N-1 .. 0:
//! G = R + B_kᵀ P_{k+1} B_k,  K_k = G⁻¹ B_kᵀ P_{k+1} A_k,  f_k = G⁻¹ B_kᵀ s_{k+1}
//! P_k = Q + K_kᵀ R K_k + (A_k - B_k K_k)ᵀ P_{k+1} (A_k - B_k K_k)      (Joseph form, symmetrized)
//! s_k = Q r_k + (A_k - B_k K_k)ᵀ s_{k+1},  c_k = c_{k+1} + ½ r_kᵀ Q r_k - ½ f_kᵀ B_kᵀ s_{k+1}
//! ```
//!
//! and the optimal control is `u_k = -K_k x_k + f_k`.
//!
//! The paper's Algorithm 1 returns only the gains: its controller is the error-feedback law
//! `u_k = -K_k (x_k - r_k)` ([`TrackingLaw::ErrorFeedback`]), which equals the optimal law only
//! when the reference is a trajectory of the model under zero input.

use nalgebra::{DMatrix, DVector};

use crate::error::{Error, Result};
use crate::linalg::size::{with_sizes, Size};
use crate::linalg::small::{
    cholesky_in_place, cholesky_solve_in_place, gemm, gemm_tn, symmetrize, NotPositive,
};
use crate::model::LtvModel;

/// The quadratic weights: state `Q` (p x p), input `R` (q x q), terminal `H` (p x p).
#[derive(Debug, Clone, PartialEq)]
pub struct LqrWeights {
    pub q: DMatrix<f64>,
    pub r: DMatrix<f64>,
    pub h: DMatrix<f64>,
}

impl LqrWeights {
    /// Validates: square, matching, finite, symmetric; `Q` and `H` positive semi-definite, `R`
    /// positive semi-definite (positive definiteness of `R + BᵀPB` is checked per step by the
    /// design, so a singular `R` is allowed where `B(k)` has full column rank).
    pub fn new(q: DMatrix<f64>, r: DMatrix<f64>, h: DMatrix<f64>) -> Result<Self> {
        let p = q.nrows();
        if p == 0 {
            return Err(Error::shape("LQR weight Q", "at least 1 x 1", "0 x 0"));
        }
        check_weight(&q, "Q", p)?;
        check_weight(&h, "H", p)?;
        check_weight(&r, "R", r.nrows())?;
        if r.nrows() == 0 {
            return Err(Error::shape("LQR weight R", "at least 1 x 1", "0 x 0"));
        }
        Ok(LqrWeights { q, r, h })
    }

    pub fn n_states(&self) -> usize {
        self.q.nrows()
    }

    pub fn n_inputs(&self) -> usize {
        self.r.nrows()
    }
}

fn check_weight(m: &DMatrix<f64>, name: &str, n: usize) -> Result<()> {
    if m.shape() != (n, n) {
        return Err(Error::shape(
            format!("LQR weight {name}"),
            format!("{n} x {n}"),
            format!("{} x {}", m.nrows(), m.ncols()),
        ));
    }
    if m.iter().any(|v| !v.is_finite()) {
        return Err(Error::NonFinite {
            what: format!("LQR weight {name}"),
        });
    }
    let scale = m.amax().max(f64::MIN_POSITIVE);
    if (m - m.transpose()).amax() > 1e-12 * scale {
        return Err(Error::param(
            format!("LQR weight {name}"),
            "must be symmetric",
        ));
    }
    let min_eig = m.clone().symmetric_eigenvalues().min();
    if min_eig < -1e-12 * scale {
        return Err(Error::param(
            format!("LQR weight {name}"),
            format!("must be positive semi-definite, smallest eigenvalue {min_eig:e}"),
        ));
    }
    Ok(())
}

/// The designed controller: per step `k = 0..N-1` the gain `K_k` (q x p) and feedforward `f_k`
/// (q), and per step `k = 0..N` the value function `V_k(x) = ½ xᵀ P_k x - s_kᵀ x + c_k`.
#[derive(Debug, Clone, PartialEq)]
pub struct Lqr {
    pub k: Vec<DMatrix<f64>>,
    pub f: Vec<DVector<f64>>,
    pub p: Vec<DMatrix<f64>>,
    pub s: Vec<DVector<f64>>,
    pub c: Vec<f64>,
}

impl Lqr {
    /// Zero-filled storage for a horizon of `horizon` steps, to be filled by [`design_with`].
    pub fn zeros(n_states: usize, n_inputs: usize, horizon: usize) -> Self {
        Lqr {
            k: vec![DMatrix::zeros(n_inputs, n_states); horizon],
            f: vec![DVector::zeros(n_inputs); horizon],
            p: vec![DMatrix::zeros(n_states, n_states); horizon + 1],
            s: vec![DVector::zeros(n_states); horizon + 1],
            c: vec![0.0; horizon + 1],
        }
    }

    /// Number of control steps N.
    pub fn horizon(&self) -> usize {
        self.k.len()
    }

    pub fn n_states(&self) -> usize {
        self.p[0].nrows()
    }

    pub fn n_inputs(&self) -> usize {
        self.f.first().map_or(0, |f| f.len())
    }

    /// `u_k = -K_k x + f_k`. Panics if `k >= N` or `x` has the wrong length (programming errors).
    pub fn control(&self, k: usize, x: &DVector<f64>) -> DVector<f64> {
        let mut u = DVector::zeros(self.n_inputs());
        self.control_into(k, x.as_slice(), u.as_mut_slice());
        u
    }

    /// Allocation-free [`Lqr::control`]: `u_i = f_i - Σ_j K_ij x_j` into `u` (length q).
    /// Panics like [`Lqr::control`], or if `u` has the wrong length.
    pub fn control_into(&self, k: usize, x: &[f64], u: &mut [f64]) {
        let gain = &self.k[k];
        assert_eq!(x.len(), gain.ncols(), "LQR control: state length");
        assert_eq!(u.len(), gain.nrows(), "LQR control: input length");
        for (i, (ui, &fi)) in u.iter_mut().zip(self.f[k].iter()).enumerate() {
            let mut v = fi;
            for (j, &xj) in x.iter().enumerate() {
                v -= gain[(i, j)] * xj;
            }
            *ui = v;
        }
    }

    /// Optimal cost-to-go `V_k(x) = ½ xᵀ P_k x - s_kᵀ x + c_k` from state `x` at step `k`.
    pub fn cost_to_go(&self, k: usize, x: &DVector<f64>) -> f64 {
        0.5 * (x.transpose() * &self.p[k] * x)[(0, 0)] - self.s[k].dot(x) + self.c[k]
    }

    fn fits(&self, p: usize, q: usize, horizon: usize) -> bool {
        self.k.len() == horizon
            && self.p.len() == horizon + 1
            && self.s.len() == horizon + 1
            && self.c.len() == horizon + 1
            && self.k.iter().all(|m| m.shape() == (q, p))
            && self.f.iter().all(|v| v.len() == q)
            && self.p.iter().all(|m| m.shape() == (p, p))
            && self.s.iter().all(|v| v.len() == p)
    }
}

/// How a designed controller turns the reference into an input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TrackingLaw {
    /// `u_k = -K_k x_k + f_k`: the minimizer of the tracking cost on the model.
    #[default]
    Optimal,
    /// `u_k = -K_k (x_k - r_k)`: the same gains, no feedforward beyond `K_k r_k`.
    ErrorFeedback,
}

impl TrackingLaw {
    /// The name used in configuration files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            TrackingLaw::Optimal => "optimal",
            TrackingLaw::ErrorFeedback => "error-feedback",
        }
    }
}

impl std::str::FromStr for TrackingLaw {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        [TrackingLaw::Optimal, TrackingLaw::ErrorFeedback]
            .into_iter()
            .find(|law| law.name() == s)
            .ok_or_else(|| {
                Error::param(
                    "tracking law",
                    format!("unknown law `{s}` (expected optimal or error-feedback)"),
                )
            })
    }
}

impl Lqr {
    /// This controller under `law` for `reference` (p x (N+1), the one it was designed for):
    /// [`TrackingLaw::ErrorFeedback`] replaces the feedforward by `f_k = K_k r_k`. The value
    /// function `P, s, c` stays the optimal law's.
    pub fn with_law(mut self, law: TrackingLaw, reference: &DMatrix<f64>) -> Result<Lqr> {
        if law == TrackingLaw::Optimal {
            return Ok(self);
        }
        let (p, n) = (self.n_states(), self.horizon());
        if reference.shape() != (p, n + 1) {
            return Err(Error::shape(
                "LQR reference",
                format!("{p} x {} (states x horizon + 1)", n + 1),
                format!("{} x {}", reference.nrows(), reference.ncols()),
            ));
        }
        for (k, (gain, f)) in self.k.iter().zip(self.f.iter_mut()).enumerate() {
            f.gemv(1.0, gain, &reference.column(k), 0.0);
        }
        Ok(self)
    }
}

/// Scratch matrices of one recursion step, allocated once for a (p, q) pair.
#[derive(Debug, Clone)]
pub struct LqrWorkspace {
    /// `P_{k+1} B` (p x q).
    pb: DMatrix<f64>,
    /// `G = R + Bᵀ P B`, then its Cholesky factor (q x q).
    g: DMatrix<f64>,
    /// `Bᵀ s_{k+1}` (q).
    bts: DVector<f64>,
    /// `A - B K` (p x p).
    acl: DMatrix<f64>,
    /// `R K` (q x p).
    rk: DMatrix<f64>,
    /// `P_{k+1} (A - B K)` (p x p).
    pacl: DMatrix<f64>,
}

impl LqrWorkspace {
    pub fn new(n_states: usize, n_inputs: usize) -> Self {
        let (p, q) = (n_states, n_inputs);
        LqrWorkspace {
            pb: DMatrix::zeros(p, q),
            g: DMatrix::zeros(q, q),
            bts: DVector::zeros(q),
            acl: DMatrix::zeros(p, p),
            rk: DMatrix::zeros(q, p),
            pacl: DMatrix::zeros(p, p),
        }
    }

    fn fits(&self, p: usize, q: usize) -> bool {
        self.pb.shape() == (p, q)
    }
}

/// Designs the tracking LQR for `model` and the reference `reference` (p x (N+1), column k is
/// `r_k`). Allocating convenience over [`design_with`].
pub fn design(model: &LtvModel, weights: &LqrWeights, reference: &DMatrix<f64>) -> Result<Lqr> {
    let (p, q, n) = (model.n_states(), model.n_inputs(), model.horizon());
    let mut workspace = LqrWorkspace::new(p, q);
    let mut lqr = Lqr::zeros(p, q, n);
    design_with(model, weights, reference, &mut workspace, &mut lqr)?;
    Ok(lqr)
}

/// The backward recursion into preallocated storage: `out` is reused when its shapes already fit
/// (no allocation at all then) and reallocated otherwise; `workspace` likewise.
pub fn design_with(
    model: &LtvModel,
    weights: &LqrWeights,
    reference: &DMatrix<f64>,
    workspace: &mut LqrWorkspace,
    out: &mut Lqr,
) -> Result<()> {
    let (p, q, n) = (model.n_states(), model.n_inputs(), model.horizon());
    check_shapes(model, weights, reference)?;
    if !workspace.fits(p, q) {
        *workspace = LqrWorkspace::new(p, q);
    }
    if !out.fits(p, q, n) {
        *out = Lqr::zeros(p, q, n);
    }
    // Terminal value: P_N = H, s_N = H r_N, c_N = ½ r_Nᵀ H r_N.
    let r_n = reference.column(n);
    out.p[n].copy_from(&weights.h);
    out.s[n].gemv(1.0, &weights.h, &r_n, 0.0);
    out.c[n] = 0.5 * r_n.dot(&out.s[n]);

    with_sizes!(p, q, |pn, qn| backward_pass(
        pn, qn, model, weights, reference, workspace, out
    ))?;
    if let Some(k) = out.p.iter().position(|m| m.iter().any(|v| !v.is_finite())) {
        return Err(Error::NonFinite {
            what: format!("LQR cost-to-go P({k}) (the model diverges over the horizon)"),
        });
    }
    Ok(())
}

/// Steps `k = N-1 .. 0` of the recursion; `P_N`, `s_N`, `c_N` are already in `out`.
fn backward_pass<P: Size, Q: Size>(
    pn: P,
    qn: Q,
    model: &LtvModel,
    weights: &LqrWeights,
    reference: &DMatrix<f64>,
    workspace: &mut LqrWorkspace,
    out: &mut Lqr,
) -> Result<()> {
    let (n, p) = (model.horizon(), pn.get());
    let LqrWorkspace {
        pb,
        g,
        bts,
        acl,
        rk,
        pacl,
    } = workspace;
    let (wq, wr) = (&weights.q, &weights.r);

    for k in (0..n).rev() {
        let (a, b) = (model.a_slice(k), model.b_slice(k));
        let (p_now, p_later) = out.p.split_at_mut(k + 1);
        let (p_k, p_next) = (&mut p_now[k], &p_later[0]);
        let (s_now, s_later) = out.s.split_at_mut(k + 1);
        let (s_k, s_next) = (&mut s_now[k], &s_later[0]);
        let (k_k, f_k) = (&mut out.k[k], &mut out.f[k]);

        // G = R + Bᵀ P B; K = G⁻¹ (P B)ᵀ A (P is kept exactly symmetric); f = G⁻¹ Bᵀ s.
        let (p_next, s_next) = (p_next.as_slice(), s_next.as_slice());
        gemm(pb.as_mut_slice(), 1.0, p_next, b, (pn, pn, qn), 0.0);
        g.copy_from(wr);
        gemm_tn(g.as_mut_slice(), 1.0, b, pb.as_slice(), (qn, pn, qn), 1.0);
        gemm_tn(bts.as_mut_slice(), 1.0, b, s_next, (qn, pn, 1), 0.0);
        cholesky_in_place(g.as_mut_slice(), qn).map_err(|NotPositive { column, pivot }| {
            Error::NotPositiveDefinite {
                what: format!(
                    "LQR step {k}: G = R + B(k)ᵀ P(k+1) B(k) (pivot {pivot:e} in column \
                     {column}); R must be positive definite unless B(k) has full column rank, \
                     and the model must be finite"
                ),
                block: k,
            }
        })?;
        gemm_tn(k_k.as_mut_slice(), 1.0, pb.as_slice(), a, (qn, pn, pn), 0.0);
        cholesky_solve_in_place(g.as_slice(), qn, k_k.as_mut_slice(), p);
        f_k.copy_from(bts);
        cholesky_solve_in_place(g.as_slice(), qn, f_k.as_mut_slice(), 1);

        // P_k = Q + Kᵀ R K + (A - B K)ᵀ P (A - B K), then symmetrized against round-off.
        acl.as_mut_slice().copy_from_slice(a);
        gemm(
            acl.as_mut_slice(),
            -1.0,
            b,
            k_k.as_slice(),
            (pn, qn, pn),
            1.0,
        );
        gemm(
            rk.as_mut_slice(),
            1.0,
            wr.as_slice(),
            k_k.as_slice(),
            (qn, qn, pn),
            0.0,
        );
        gemm(
            pacl.as_mut_slice(),
            1.0,
            p_next,
            acl.as_slice(),
            (pn, pn, pn),
            0.0,
        );
        p_k.copy_from(wq);
        gemm_tn(
            p_k.as_mut_slice(),
            1.0,
            k_k.as_slice(),
            rk.as_slice(),
            (pn, qn, pn),
            1.0,
        );
        gemm_tn(
            p_k.as_mut_slice(),
            1.0,
            acl.as_slice(),
            pacl.as_slice(),
            (pn, pn, pn),
            1.0,
        );
        symmetrize(p_k.as_mut_slice(), pn);

        // s_k = Q r_k + (A - B K)ᵀ s_{k+1};  c_k = c_{k+1} + ½ r_kᵀ Q r_k - ½ f_kᵀ Bᵀ s_{k+1}.
        let r_k = &reference.as_slice()[k * p..(k + 1) * p];
        gemm(
            s_k.as_mut_slice(),
            1.0,
            wq.as_slice(),
            r_k,
            (pn, pn, 1),
            0.0,
        );
        let r_q_r: f64 = r_k.iter().zip(s_k.iter()).map(|(x, y)| x * y).sum();
        gemm_tn(
            s_k.as_mut_slice(),
            1.0,
            acl.as_slice(),
            s_next,
            (pn, pn, 1),
            1.0,
        );
        out.c[k] = out.c[k + 1] + 0.5 * r_q_r - 0.5 * f_k.dot(bts);
    }
    Ok(())
}

fn check_shapes(model: &LtvModel, weights: &LqrWeights, reference: &DMatrix<f64>) -> Result<()> {
    let (p, q, n) = (model.n_states(), model.n_inputs(), model.horizon());
    if weights.n_states() != p {
        return Err(Error::shape(
            "LQR weights Q, H",
            format!("{p} x {p} (model states)"),
            format!("{0} x {0}", weights.n_states()),
        ));
    }
    if weights.n_inputs() != q {
        return Err(Error::shape(
            "LQR weight R",
            format!("{q} x {q} (model inputs)"),
            format!("{0} x {0}", weights.n_inputs()),
        ));
    }
    if reference.shape() != (p, n + 1) {
        return Err(Error::shape(
            "LQR reference",
            format!("{p} x {} (states x model horizon + 1)", n + 1),
            format!("{} x {}", reference.nrows(), reference.ncols()),
        ));
    }
    if let Some(i) = reference.iter().position(|v| !v.is_finite()) {
        return Err(Error::NonFinite {
            what: format!("LQR reference, step {}, r{}", i / p, i % p + 1),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scalar_model(a: f64, b: f64, n: usize) -> LtvModel {
        LtvModel::time_invariant(
            DMatrix::from_element(1, 1, a),
            DMatrix::from_element(1, 1, b),
            n,
            0.1,
        )
        .unwrap()
    }

    #[test]
    fn one_step_scalar_gain_matches_hand_solution() {
        // min ½ q x0² + ½ r u² + ½ h (a x0 + b u)²  =>  u = -h a b / (r + h b²) x0.
        let (a, b, q, r, h) = (0.9, 0.5, 2.0, 0.3, 4.0);
        let w = LqrWeights::new(
            DMatrix::from_element(1, 1, q),
            DMatrix::from_element(1, 1, r),
            DMatrix::from_element(1, 1, h),
        )
        .unwrap();
        let lqr = design(&scalar_model(a, b, 1), &w, &DMatrix::zeros(1, 2)).unwrap();
        let gain = h * a * b / (r + h * b * b);
        assert!((lqr.k[0][(0, 0)] - gain).abs() < 1e-15);
        let p0 = q + gain * r * gain + (a - b * gain).powi(2) * h;
        assert!((lqr.p[0][(0, 0)] - p0).abs() < 1e-14);
    }

    #[test]
    fn bad_shapes_and_singular_g_are_named_errors() {
        let w = LqrWeights::new(
            DMatrix::from_element(1, 1, 1.0),
            DMatrix::zeros(1, 1),
            DMatrix::from_element(1, 1, 1.0),
        )
        .unwrap();
        let err = design(&scalar_model(1.0, 1.0, 3), &w, &DMatrix::zeros(1, 3)).unwrap_err();
        assert!(err.to_string().contains("LQR reference"), "{err}");
        let err = design(&scalar_model(1.0, 0.0, 3), &w, &DMatrix::zeros(1, 4)).unwrap_err();
        assert!(err.to_string().contains("LQR step 2"), "{err}");
        let err = LqrWeights::new(
            DMatrix::from_row_slice(2, 2, &[1.0, 0.5, 0.0, 1.0]),
            DMatrix::identity(1, 1),
            DMatrix::identity(2, 2),
        )
        .unwrap_err();
        assert!(err.to_string().contains("symmetric"), "{err}");
        let err = LqrWeights::new(
            DMatrix::from_diagonal_element(2, 2, -1.0),
            DMatrix::identity(1, 1),
            DMatrix::identity(2, 2),
        )
        .unwrap_err();
        assert!(err.to_string().contains("semi-definite"), "{err}");
    }

    #[test]
    fn reused_storage_gives_identical_results() {
        let w = LqrWeights::new(
            DMatrix::from_element(1, 1, 1.0),
            DMatrix::from_element(1, 1, 0.1),
            DMatrix::from_element(1, 1, 1.0),
        )
        .unwrap();
        let reference = DMatrix::from_fn(1, 6, |_, k| k as f64);
        let fresh = design(&scalar_model(1.1, 0.4, 5), &w, &reference).unwrap();
        let mut ws = LqrWorkspace::new(3, 2);
        let mut out = Lqr::zeros(1, 1, 5);
        design_with(
            &scalar_model(0.2, 2.0, 5),
            &w,
            &reference,
            &mut ws,
            &mut out,
        )
        .unwrap();
        design_with(
            &scalar_model(1.1, 0.4, 5),
            &w,
            &reference,
            &mut ws,
            &mut out,
        )
        .unwrap();
        assert_eq!(out, fresh);
    }
}
