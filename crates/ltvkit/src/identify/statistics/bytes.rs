//! A stable byte form of [`StepStatistics`], so that statistics computed on one machine (a shard
//! of a dataset, a worker of a cluster) can be stored, sent and merged on another.
//!
//! Layout, all little-endian: the 8-byte magic `LTVKST01`; `p`, `q`, `horizon`, `trajectories`
//! as u64; then, step after step, every `S_k` (d x d, column-major f64), every `Θ_k` (d x p),
//! every `Σ_l ‖x_l(k+1)‖²` (f64) and every count (u64). Reading checks every field, so bytes
//! from elsewhere give an error, never statistics that break a later solve.

use super::StepStatistics;
use crate::error::{Error, Result};

const MAGIC: &[u8; 8] = b"LTVKST01";
const HEADER: usize = 8 + 4 * 8;

fn corrupt(reason: impl std::fmt::Display) -> Error {
    Error::param("statistics bytes", reason.to_string())
}

impl StepStatistics {
    /// The statistics as bytes (see the module docs); [`StepStatistics::from_bytes`] reads them
    /// back bitwise equal.
    pub fn to_bytes(&self) -> Vec<u8> {
        let values = self.gram.len() + self.cross.len() + self.target_sq.len() + self.count.len();
        let mut out = Vec::with_capacity(HEADER + 8 * values);
        out.extend_from_slice(MAGIC);
        for n in [self.p, self.q, self.horizon, self.trajectories] {
            out.extend_from_slice(&(n as u64).to_le_bytes());
        }
        for v in self.gram.iter().chain(&self.cross).chain(&self.target_sq) {
            out.extend_from_slice(&v.to_le_bytes());
        }
        for &c in &self.count {
            out.extend_from_slice(&(c as u64).to_le_bytes());
        }
        out
    }

    /// Reads [`StepStatistics::to_bytes`] output; an error names what does not fit (magic, length,
    /// a non-finite value, a count above the number of trajectories).
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        if bytes.len() < HEADER || &bytes[..8] != MAGIC {
            return Err(corrupt(
                "not ltvkit COSMIC statistics (the header `LTVKST01` is missing)",
            ));
        }
        let mut words = bytes[8..]
            .chunks_exact(8)
            .map(|w| u64::from_le_bytes(w.try_into().expect("chunks of 8 bytes")));
        let mut header = [0usize; 4];
        for (field, name) in header
            .iter_mut()
            .zip(["states", "inputs", "horizon", "trajectories"])
        {
            let word = words.next().expect("the header length was checked");
            *field =
                usize::try_from(word).map_err(|_| corrupt(format!("{name} {word} too large")))?;
        }
        let [p, q, horizon, trajectories] = header;
        if p == 0 {
            return Err(corrupt("0 states"));
        }
        let d = p
            .checked_add(q)
            .ok_or_else(|| corrupt("too many regressors"))?;
        let values = [d.checked_mul(d), d.checked_mul(p), Some(2)]
            .into_iter()
            .try_fold(0usize, |sum, per_step| {
                per_step
                    .and_then(|s| s.checked_mul(horizon))
                    .and_then(|s| sum.checked_add(s))
            })
            .ok_or_else(|| corrupt(format!("horizon {horizon} too large")))?;
        let expected = values.checked_mul(8).and_then(|b| b.checked_add(HEADER));
        if expected != Some(bytes.len()) {
            return Err(corrupt(format!(
                "{} bytes, but {p} states, {q} inputs and {horizon} steps need {}",
                bytes.len(),
                expected.map_or("more than can be addressed".to_string(), |e| e.to_string())
            )));
        }
        let (dd, dp) = (d * d, d * p);
        let mut floats = |per_step: usize, name: &str| -> Result<Vec<f64>> {
            let v: Vec<f64> = words
                .by_ref()
                .take(horizon * per_step)
                .map(f64::from_bits)
                .collect();
            match v.iter().position(|x| !x.is_finite()) {
                Some(i) => Err(corrupt(format!(
                    "non-finite {name} at step {}",
                    i / per_step
                ))),
                None => Ok(v),
            }
        };
        let gram = floats(dd, "Gram entry")?;
        let cross = floats(dp, "cross-product entry")?;
        let target_sq = floats(1, "target energy")?;
        let count = words
            .by_ref()
            .take(horizon)
            .enumerate()
            .map(|(k, c)| match usize::try_from(c) {
                Ok(c) if c <= trajectories => Ok(c),
                _ => Err(corrupt(format!(
                    "step {k} counts {c} trajectories of {trajectories}"
                ))),
            })
            .collect::<Result<Vec<usize>>>()?;
        Ok(StepStatistics {
            p,
            q,
            horizon,
            trajectories,
            gram,
            cross,
            target_sq,
            count,
            pooled: Default::default(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::{Dataset, Trajectory};
    use crate::identify::{Cosmic, Method};
    use nalgebra::DMatrix;

    fn stats() -> StepStatistics {
        let mut stats = StepStatistics::new(2, 1);
        for (l, n) in [5usize, 3, 7].into_iter().enumerate() {
            let x = DMatrix::from_fn(2, n + 1, |i, k| ((i + 2 * k + 3 * l) as f64 * 0.37).sin());
            let u = DMatrix::from_fn(1, n, |_, k| ((k + l) as f64 * 0.91).cos());
            let run = Dataset::new(vec![Trajectory::new(x, u).unwrap()], 0.1, 0.0).unwrap();
            stats.accumulate(&run.view()).unwrap();
        }
        stats
    }

    #[test]
    fn round_trip_is_bitwise_and_solves_alike() {
        let stats = stats();
        let back = StepStatistics::from_bytes(&stats.to_bytes()).unwrap();
        assert_eq!(back, stats);
        assert_eq!(back.to_bytes(), stats.to_bytes());
        let cosmic = Cosmic::new(0.5).unwrap();
        assert_eq!(
            cosmic.fit_statistics(&back, 0.1).unwrap(),
            cosmic.fit_statistics(&stats, 0.1).unwrap()
        );
    }

    #[test]
    fn empty_statistics_round_trip() {
        let stats = StepStatistics::new(3, 0);
        assert_eq!(
            StepStatistics::from_bytes(&stats.to_bytes()).unwrap(),
            stats
        );
    }

    #[test]
    fn every_truncation_and_a_wrong_magic_are_refused() {
        let bytes = stats().to_bytes();
        for len in 0..bytes.len() {
            let err = StepStatistics::from_bytes(&bytes[..len]).unwrap_err();
            assert!(err.to_string().contains("statistics bytes"), "{err}");
        }
        let mut wrong = bytes.clone();
        wrong[0] = b'X';
        assert!(StepStatistics::from_bytes(&wrong).is_err());
    }

    #[test]
    fn corrupt_fields_are_named() {
        let bytes = stats().to_bytes();
        let mut nan = bytes.clone();
        nan[HEADER..HEADER + 8].copy_from_slice(&f64::NAN.to_le_bytes());
        let err = StepStatistics::from_bytes(&nan).unwrap_err().to_string();
        assert!(err.contains("non-finite Gram entry at step 0"), "{err}");
        let mut count = bytes.clone();
        let last = count.len() - 8;
        count[last..].copy_from_slice(&99u64.to_le_bytes());
        let err = StepStatistics::from_bytes(&count).unwrap_err().to_string();
        assert!(err.contains("counts 99 trajectories of 3"), "{err}");
        let mut huge = bytes;
        huge[24..32].copy_from_slice(&u64::MAX.to_le_bytes());
        assert!(StepStatistics::from_bytes(&huge).is_err());
    }
}
