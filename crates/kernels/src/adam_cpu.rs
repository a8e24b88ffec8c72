//! One Adam / AdamW step over a parameter tensor in a single pass.
//!
//! burn's `Adam` spends about ten tensor passes per parameter (two moment updates, square,
//! square root, bias corrections, division, scaling, subtraction), each allocating its output:
//! about 100 ms per step for the two ResNet-18 networks here. This reads the parameter, its
//! gradient and both moments once and writes the three updated arrays in place.

use rayon::prelude::*;

/// Hyper-parameters of one step, PyTorch's `torch.optim.Adam` / `AdamW` (no amsgrad).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamHyper {
    /// Learning rate.
    pub lr: f64,
    /// First-moment decay β₁.
    pub beta_1: f64,
    /// Second-moment decay β₂.
    pub beta_2: f64,
    /// ε added to the bias-corrected root of the second moment.
    pub epsilon: f64,
    /// Decoupled weight decay (AdamW; 0 for Adam): `p ← p·(1 − lr·wd)` before the update.
    pub weight_decay: f64,
    /// Step count including this step (1 on the first), for the bias corrections.
    pub time: u32,
}

/// Elements per parallel task: large enough that the split costs nothing.
const CHUNK: usize = 1 << 15;

/// `m ← β₁m + (1−β₁)g`, `v ← β₂v + (1−β₂)g²`,
/// `p ← p·(1 − lr·wd) − lr/(1−β₁ᵗ) · m / (√v/√(1−β₂ᵗ) + ε)`, as PyTorch computes it.
///
/// # Shapes
/// `p`, `g`, `m`, `v`: any, all the same length.
///
/// # Panics
/// If the lengths differ.
pub fn adam_step(p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], h: &AdamHyper) {
    assert!(
        p.len() == g.len() && p.len() == m.len() && p.len() == v.len(),
        "adam_step: parameter, gradient and moments differ in length"
    );
    let t = i32::try_from(h.time).unwrap_or(i32::MAX);
    let bc1 = 1.0 - h.beta_1.powi(t);
    let bc2_sqrt = (1.0 - h.beta_2.powi(t)).sqrt();
    let (b1, b2) = (h.beta_1 as f32, h.beta_2 as f32);
    let step = (h.lr / bc1) as f32;
    let inv_bc2_sqrt = (1.0 / bc2_sqrt) as f32;
    let eps = h.epsilon as f32;
    let decay = (1.0 - h.lr * h.weight_decay) as f32;
    p.par_chunks_mut(CHUNK)
        .zip(g.par_chunks(CHUNK))
        .zip(m.par_chunks_mut(CHUNK).zip(v.par_chunks_mut(CHUNK)))
        .for_each(|((p, g), (m, v))| {
            for (((p, &g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
                *m = b1 * *m + (1.0 - b1) * g;
                *v = b2 * *v + (1.0 - b2) * g * g;
                *p = *p * decay - step * *m / (v.sqrt() * inv_bc2_sqrt + eps);
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Adam written out in f64, step by step, from zero moments.
    fn reference(p0: f64, grads: &[f64], h: &AdamHyper) -> f64 {
        let (mut p, mut m, mut v) = (p0, 0.0, 0.0);
        for (i, &g) in grads.iter().enumerate() {
            let t = (i + 1) as i32;
            m = h.beta_1 * m + (1.0 - h.beta_1) * g;
            v = h.beta_2 * v + (1.0 - h.beta_2) * g * g;
            let m_hat = m / (1.0 - h.beta_1.powi(t));
            let v_hat = v / (1.0 - h.beta_2.powi(t));
            p = p * (1.0 - h.lr * h.weight_decay) - h.lr * m_hat / (v_hat.sqrt() + h.epsilon);
        }
        p
    }

    #[test]
    fn three_steps_match_the_textbook_update() {
        for weight_decay in [0.0, 0.01] {
            let base = AdamHyper {
                lr: 1e-3,
                beta_1: 0.9,
                beta_2: 0.999,
                epsilon: 1e-8,
                weight_decay,
                time: 0,
            };
            let grads = [[0.3f32, -2.0, 1e-6], [0.1, -1.0, 2e-6], [-0.2, 0.5, 0.0]];
            let p0 = [0.5f32, -0.25, 1.0];
            let (mut p, mut m, mut v) = (p0.to_vec(), vec![0.0; 3], vec![0.0; 3]);
            for (i, g) in grads.iter().enumerate() {
                let h = AdamHyper {
                    time: i as u32 + 1,
                    ..base
                };
                adam_step(&mut p, g, &mut m, &mut v, &h);
            }
            for j in 0..3 {
                let gs: Vec<f64> = grads.iter().map(|g| f64::from(g[j])).collect();
                let want = reference(f64::from(p0[j]), &gs, &base);
                assert!(
                    (f64::from(p[j]) - want).abs() < 1e-6,
                    "element {j}, wd {weight_decay}: {} vs {want}",
                    p[j]
                );
            }
        }
    }

    #[test]
    fn epsilon_matters_for_tiny_gradients() {
        // With g ≈ 1e-6 the update is lr·g/(|g| + ε): ε = 1e-5 (burn's default) shrinks it ~11x.
        let step = |epsilon| {
            let (mut p, mut m, mut v) = (vec![0.0f32], vec![0.0], vec![0.0]);
            let h = AdamHyper {
                lr: 1.0,
                beta_1: 0.9,
                beta_2: 0.999,
                epsilon,
                weight_decay: 0.0,
                time: 1,
            };
            adam_step(&mut p, &[1e-6], &mut m, &mut v, &h);
            -p[0]
        };
        assert!((step(1e-8) - 0.990).abs() < 1e-3, "{}", step(1e-8));
        assert!((step(1e-5) - 0.0909).abs() < 1e-3, "{}", step(1e-5));
    }
}
