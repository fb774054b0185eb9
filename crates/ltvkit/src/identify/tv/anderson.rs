//! Type-II Anderson acceleration of a fixed-point iteration `w ← T(w)` (Walker & Ni 2011;
//! as used on ADMM / Douglas–Rachford by SCS and Zhang, O'Donoghue & Boyd 2020).
//!
//! With the last `M` differences of inputs `ΔW` and residuals `ΔF` (`f = T(w) - w`), the next
//! input is `T(w) - (ΔW + ΔF) γ`, `γ = argmin ‖f - ΔF γ‖²` (lightly regularized). The caller
//! safeguards: an extrapolated point whose residual grows is rejected and the memory reset.

use crate::linalg::dot::long::dot2;
use crate::linalg::small::{cholesky_in_place, cholesky_solve_in_place};

pub(crate) struct Anderson {
    memory: usize,
    dim: usize,
    /// `ΔF` columns (ring buffer, `memory` slots of `dim`).
    df: Vec<f64>,
    /// `ΔW + ΔF` columns, same slots.
    dg: Vec<f64>,
    /// `ΔFᵀ ΔF` of the filled slots (memory x memory, column-major).
    gram: Vec<f64>,
    filled: usize,
    next_slot: usize,
    prev_w: Vec<f64>,
    prev_f: Vec<f64>,
    has_prev: bool,
    chol: Vec<f64>,
    gamma: Vec<f64>,
}

impl Anderson {
    pub fn new(memory: usize, dim: usize) -> Self {
        Anderson {
            memory,
            dim,
            df: vec![0.0; memory * dim],
            dg: vec![0.0; memory * dim],
            gram: vec![0.0; memory * memory],
            filled: 0,
            next_slot: 0,
            prev_w: vec![0.0; dim],
            prev_f: vec![0.0; dim],
            has_prev: false,
            chol: vec![0.0; memory * memory],
            gamma: vec![0.0; memory],
        }
    }

    /// Forgets the history (after a rejected step or a change of the map, e.g. of ρ).
    pub fn reset(&mut self) {
        self.filled = 0;
        self.next_slot = 0;
        self.has_prev = false;
    }

    /// Records the pair `(w, T(w))` and writes the extrapolated next input to `out`; returns
    /// false (leaving `out` untouched) while there is no history to extrapolate from.
    pub fn step(&mut self, w: &[f64], tw: &[f64], out: &mut [f64]) -> bool {
        let (m, dim) = (self.memory, self.dim);
        if m == 0 {
            return false;
        }
        let new_slot = if self.has_prev {
            let slot = self.next_slot;
            let df = &mut self.df[slot * dim..(slot + 1) * dim];
            let dg = &mut self.dg[slot * dim..(slot + 1) * dim];
            for ((((dfi, dgi), (&twi, &wi)), &pf), &pw) in df
                .iter_mut()
                .zip(dg.iter_mut())
                .zip(tw.iter().zip(w))
                .zip(&self.prev_f)
                .zip(&self.prev_w)
            {
                *dfi = (twi - wi) - pf;
                *dgi = (wi - pw) + *dfi;
            }
            self.filled = (self.filled + 1).min(m);
            self.next_slot = (slot + 1) % m;
            Some(slot)
        } else {
            None
        };
        self.prev_w.copy_from_slice(w);
        for ((pf, &twi), &wi) in self.prev_f.iter_mut().zip(tw).zip(w) {
            *pf = twi - wi;
        }
        self.has_prev = true;
        let Some(slot) = new_slot else {
            return false;
        };
        // The new row of ΔFᵀΔF and the right-hand side ΔFᵀ f, one pass over each column.
        for j in 0..self.filled {
            let col = &self.df[j * dim..(j + 1) * dim];
            let (g, h) = dot2(col, &self.df[slot * dim..(slot + 1) * dim], &self.prev_f);
            self.gram[slot + j * m] = g;
            self.gram[j + slot * m] = g;
            self.gamma[j] = h;
        }
        let k = self.filled;
        if k == 0 {
            return false;
        }
        // (ΔFᵀΔF + reg I) γ = ΔFᵀ f on the filled slots.
        let mut trace = 0.0;
        for i in 0..k {
            for j in 0..k {
                self.chol[i + j * k] = self.gram[i + j * m];
            }
            trace += self.gram[i + i * m];
        }
        if !(trace > 0.0 && trace.is_finite()) {
            return false;
        }
        let reg = 1e-10 * trace / k as f64;
        for i in 0..k {
            self.chol[i + i * k] += reg;
        }
        if cholesky_in_place(&mut self.chol[..k * k], k).is_err() {
            return false;
        }
        cholesky_solve_in_place(&self.chol[..k * k], k, &mut self.gamma[..k], 1);
        out.copy_from_slice(tw);
        for j in 0..k {
            let g = self.gamma[j];
            let col = &self.dg[j * dim..(j + 1) * dim];
            for (o, c) in out.iter_mut().zip(col) {
                *o -= g * c;
            }
        }
        out.iter().all(|v| v.is_finite())
    }
}
