//! Per-pixel minimum over a stack of candidate losses with auto-masking (paper Eq. 3, the
//! tri-minimization of §3.3 (Eq. 6) and Eq. 9; Monodepth2 `compute_losses`).
//!
//! BaseBoost's tri-minimization takes the minimum over up to 18 candidates per pixel: reprojection
//! losses, error-induced reprojection losses and identity (unwarped source) losses, and each sample
//! of a batch may have a different set of sources. The candidates are therefore a stack
//! `[B, N, H, W]` plus a per-sample validity mask `[B, N]`: invalid candidates (a source this
//! sample does not have; any values) never win. Identity losses get the auto-masking noise of
//! [`crate::identity_noise`].

use burn::prelude::*;

use crate::error::{LossError, Result, check_shape};
use crate::identity_noise::{NoiseSource, identity_noise_maps};

/// Value written over invalid candidates before the minimum, so they can only win where every
/// candidate is invalid (which [`CandidateMask`] rules out).
pub const INVALID_CANDIDATE_COST: f32 = f32::MAX;

/// Which of a sample's sources are present, `[B, N]` row-major, checked on the host so no device
/// read-back is needed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CandidateMask {
    batch: usize,
    candidates: usize,
    valid: Vec<bool>,
}

impl CandidateMask {
    /// Every candidate valid for every sample.
    pub fn all_valid(batch: usize, candidates: usize) -> Self {
        Self {
            batch,
            candidates,
            valid: vec![true; batch * candidates],
        }
    }

    /// One row per sample, one entry per candidate. Every row must have the same length and at
    /// least one `true`.
    pub fn from_rows(rows: &[Vec<bool>]) -> Result<Self> {
        let op = "CandidateMask::from_rows";
        let candidates = rows.first().map_or(0, Vec::len);
        if rows.is_empty() || candidates == 0 {
            return Err(LossError::Empty {
                op,
                what: "the mask",
            });
        }
        for (sample, row) in rows.iter().enumerate() {
            check_shape(
                op,
                "rows",
                &[sample, row.len()],
                &[Some(sample), Some(candidates)],
                &format!("[B, {candidates}] (equal row lengths)"),
            )?;
            if !row.iter().any(|v| *v) {
                return Err(LossError::NoValidCandidate { op, sample });
            }
        }
        Ok(Self {
            batch: rows.len(),
            candidates,
            valid: rows.concat(),
        })
    }

    /// `(B, N)`.
    pub fn dims(&self) -> (usize, usize) {
        (self.batch, self.candidates)
    }

    /// Whether candidate `n` is valid for sample `b`.
    pub fn is_valid(&self, b: usize, n: usize) -> bool {
        self.valid[b * self.candidates + n]
    }

    fn all(&self) -> bool {
        self.valid.iter().all(|v| *v)
    }
}

/// The per-pixel minimum and which candidate gave it.
#[derive(Clone, Debug)]
pub struct CandidateMin {
    /// `[B, 1, H, W]`: the minimum; its gradient flows to the winning candidate only.
    pub min: Tensor<4>,
    /// `[B, 1, H, W]`: index of the winner in `0..N` (lowest index on ties).
    pub argmin: Tensor<4, Int>,
}

/// Per-pixel minimum over the candidates valid for each sample.
///
/// # Shapes
/// `candidates`: `[B, N, H, W]`, `mask`: `(B, N)` -> min `[B, 1, H, W]`, argmin `[B, 1, H, W]`.
pub fn min_over_candidates(candidates: Tensor<4>, mask: &CandidateMask) -> Result<CandidateMin> {
    let op = "min_over_candidates";
    let [b, n, h, w] = candidates.dims();
    let (mb, mn) = mask.dims();
    check_shape(
        op,
        "mask",
        &[mb, mn],
        &[Some(b), Some(n)],
        &format!("({b}, {n}) (B, N of `candidates`)"),
    )?;
    let stack = if mask.all() {
        candidates
    } else {
        let device = candidates.device();
        let invalid: Vec<bool> = mask.valid.iter().map(|v| !v).collect();
        let invalid = Tensor::<4, Bool>::from_data(TensorData::new(invalid, [b, n, 1, 1]), &device)
            .expand([b, n, h, w]);
        candidates.mask_fill(invalid, INVALID_CANDIDATE_COST)
    };
    let (min, argmin) = stack.min_dim_with_indices(1);
    Ok(CandidateMin { min, argmin })
}

/// Builder of the candidate stack: push each candidate loss (a warped source with
/// [`CandidateStack::push`], an unwarped one, the auto-mask term, with
/// [`CandidateStack::push_identity`]) and the samples that have it, then take the per-pixel
/// minimum with [`CandidateStack::minimum`]. What a candidate means to the method (a
/// reprojection, an error-induced one) is the caller's: the minimum only needs to know which
/// terms get identity noise.
#[derive(Clone, Debug, Default)]
pub struct CandidateStack {
    maps: Vec<Tensor<4>>,
    /// The noise map of each identity term; `None` for warped candidates.
    noise_maps: Vec<Option<usize>>,
    valid: Vec<Vec<bool>>,
}

/// The result of [`CandidateStack::minimum`].
#[derive(Clone, Debug)]
pub struct MinReprojection {
    /// `[B, 1, H, W]`: the per-pixel minimum (noise included where an identity term won).
    pub min: Tensor<4>,
    /// `[B, 1, H, W]`: index of the winning candidate in push order.
    pub argmin: Tensor<4, Int>,
    /// For every candidate in push order, its noise map if it is an identity term.
    pub noise_maps: Vec<Option<usize>>,
}

impl MinReprojection {
    /// Pixels where an identity term won, i.e. the pixels auto-masking removes from training.
    ///
    /// # Shapes
    /// -> `[B, 1, H, W]`.
    pub fn identity_won(&self) -> Tensor<4, Bool> {
        let mut out = self.argmin.clone().equal_elem(-1); // all false
        for (i, noise) in self.noise_maps.iter().enumerate() {
            if noise.is_some() {
                out = out.bool_or(self.argmin.clone().equal_elem(i as i64));
            }
        }
        out
    }
}

impl CandidateStack {
    /// An empty stack.
    pub fn new() -> Self {
        Self::default()
    }

    /// Number of candidates pushed.
    pub fn len(&self) -> usize {
        self.maps.len()
    }

    /// Whether nothing was pushed.
    pub fn is_empty(&self) -> bool {
        self.maps.is_empty()
    }

    /// For every candidate in push order, its noise map if it is an identity term.
    pub fn noise_maps(&self) -> &[Option<usize>] {
        &self.noise_maps
    }

    /// Adds a warped candidate loss map, `pe(I_t, I_{s→t})`, and returns its index. `valid[b]`
    /// says whether sample `b` has this candidate (its values are ignored where it does not).
    ///
    /// # Shapes
    /// `map`: `[B, 1, H, W]`, `valid`: `B` entries.
    pub fn push(&mut self, map: Tensor<4>, valid: &[bool]) -> Result<usize> {
        self.add(None, map, valid)
    }

    /// Adds an identity term, `pe(I_t, I_s)` of the unwarped source (auto-masking), that gets
    /// noise map `noise_map` of the target: identity terms with the same map share their noise
    /// (BaseBoostDepth's per-group noise), distinct maps are independent (Monodepth2).
    ///
    /// # Shapes
    /// `map`: `[B, 1, H, W]`, `valid`: `B` entries.
    pub fn push_identity(
        &mut self,
        noise_map: usize,
        map: Tensor<4>,
        valid: &[bool],
    ) -> Result<usize> {
        self.add(Some(noise_map), map, valid)
    }

    fn add(&mut self, noise_map: Option<usize>, map: Tensor<4>, valid: &[bool]) -> Result<usize> {
        let op = if noise_map.is_some() {
            "CandidateStack::push_identity"
        } else {
            "CandidateStack::push"
        };
        let dims = map.dims();
        let expected: [Option<usize>; 4] = match self.maps.first() {
            Some(first) => first.dims().map(Some),
            None => [None, Some(1), None, None],
        };
        check_shape(
            op,
            "map",
            &dims,
            &expected,
            "[B, 1, H, W] (the shape of the first candidate)",
        )?;
        check_shape(op, "valid", &[valid.len()], &[Some(dims[0])], "B entries")?;
        self.maps.push(map);
        self.noise_maps.push(noise_map);
        self.valid.push(valid.to_vec());
        Ok(self.maps.len() - 1)
    }

    /// Adds the identity noise to the identity terms, stacks all candidates and takes the
    /// per-pixel minimum over the valid ones.
    ///
    /// # Shapes
    /// -> min `[B, 1, H, W]`, argmin `[B, 1, H, W]`.
    pub fn minimum(self, noise: &NoiseSource) -> Result<MinReprojection> {
        let op = "CandidateStack::minimum";
        let Some(first) = self.maps.first() else {
            return Err(LossError::Empty {
                op,
                what: "the candidate stack",
            });
        };
        let shape = first.dims();
        let device = first.device();
        let groups: Vec<usize> = self.noise_maps.iter().filter_map(|g| *g).collect();
        let mut noise_maps =
            identity_noise_maps(noise, &groups, shape, &device)?.map(Vec::into_iter);
        let maps: Vec<Tensor<4>> = self
            .maps
            .into_iter()
            .zip(&self.noise_maps)
            .map(|(map, group)| match (group, noise_maps.as_mut()) {
                (Some(_), Some(it)) => match it.next() {
                    Some(n) => map + n,
                    None => map,
                },
                _ => map,
            })
            .collect();
        let b = shape[0];
        let rows: Vec<Vec<bool>> = (0..b)
            .map(|s| self.valid.iter().map(|v| v[s]).collect())
            .collect();
        let mask = CandidateMask::from_rows(&rows)?;
        let CandidateMin { min, argmin } = min_over_candidates(Tensor::cat(maps, 1), &mask)?;
        Ok(MinReprojection {
            min,
            argmin,
            noise_maps: self.noise_maps,
        })
    }
}
