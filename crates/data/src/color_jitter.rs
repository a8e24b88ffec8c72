//! Colour jitter with torchvision's `ColorJitter(brightness=0.2, contrast=0.2, saturation=0.2,
//! hue=0.1)` semantics on float tensors (`torchvision.transforms.functional` tensor path):
//! factors drawn uniformly from [0.8, 1.2] (hue from [−0.1, 0.1]), the four adjustments applied in
//! a random order (`torch.randperm(4)`), each clamped to [0, 1].
//!
//! Monodepth2 applies jitter to PIL images, where each adjustment is rounded to 8 bits; here the
//! image stays f32 (the tensor path), which differs by at most about one 8-bit step per op.

use rand::Rng;
use rand::seq::SliceRandom;

use crate::rgb::Image;

/// Range half-width of brightness, contrast and saturation factors (1 ± 0.2).
pub const BCS_JITTER: f32 = 0.2;
/// Range half-width of the hue shift (± 0.1 of a full turn).
pub const HUE_JITTER: f32 = 0.1;
/// ITU-R 601-2 luma weights used by `rgb_to_grayscale`.
const LUMA: [f32; 3] = [0.2989, 0.587, 0.114];

/// One of the four adjustments.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum JitterOp {
    /// Multiply by a factor.
    Brightness,
    /// Blend with the mean grey level.
    Contrast,
    /// Blend with the per-pixel grey level.
    Saturation,
    /// Rotate the hue.
    Hue,
}

/// Drawn jitter parameters, applied identically to every image they are used on.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct JitterParams {
    /// Order in which the ops are applied.
    pub order: [JitterOp; 4],
    /// Brightness factor in [0.8, 1.2].
    pub brightness: f32,
    /// Contrast factor in [0.8, 1.2].
    pub contrast: f32,
    /// Saturation factor in [0.8, 1.2].
    pub saturation: f32,
    /// Hue shift in [−0.1, 0.1].
    pub hue: f32,
}

impl JitterParams {
    /// Draws parameters like `ColorJitter.get_params` (order first, then the four factors).
    pub fn sample<R: Rng + ?Sized>(rng: &mut R) -> Self {
        let mut order = [
            JitterOp::Brightness,
            JitterOp::Contrast,
            JitterOp::Saturation,
            JitterOp::Hue,
        ];
        order.shuffle(rng);
        let brightness = rng.random_range(1.0 - BCS_JITTER..=1.0 + BCS_JITTER);
        let contrast = rng.random_range(1.0 - BCS_JITTER..=1.0 + BCS_JITTER);
        let saturation = rng.random_range(1.0 - BCS_JITTER..=1.0 + BCS_JITTER);
        let hue = rng.random_range(-HUE_JITTER..=HUE_JITTER);
        Self {
            order,
            brightness,
            contrast,
            saturation,
            hue,
        }
    }

    /// Applies the jitter to a CHW image.
    ///
    /// # Shapes
    /// `img.data`: `[3, H, W]` in [0, 1]; returns the same shape.
    pub fn apply(&self, img: &Image) -> Image {
        let mut out = img.clone();
        for op in self.order {
            match op {
                JitterOp::Brightness => adjust_brightness(&mut out, self.brightness),
                JitterOp::Contrast => adjust_contrast(&mut out, self.contrast),
                JitterOp::Saturation => adjust_saturation(&mut out, self.saturation),
                JitterOp::Hue => adjust_hue(&mut out, self.hue),
            }
        }
        out
    }
}

fn grey(img: &Image, i: usize) -> f32 {
    let n = img.pixels();
    LUMA[0] * img.data[i] + LUMA[1] * img.data[n + i] + LUMA[2] * img.data[2 * n + i]
}

/// `_blend(img, 0, f)`: `clamp(f · img, 0, 1)`.
pub fn adjust_brightness(img: &mut Image, factor: f32) {
    img.data
        .iter_mut()
        .for_each(|v| *v = (factor * *v).clamp(0.0, 1.0));
}

/// `_blend(img, mean(grey(img)), f)`.
pub fn adjust_contrast(img: &mut Image, factor: f32) {
    let n = img.pixels();
    let mean = ((0..n).map(|i| f64::from(grey(img, i))).sum::<f64>() / n as f64) as f32;
    img.data
        .iter_mut()
        .for_each(|v| *v = (factor * *v + (1.0 - factor) * mean).clamp(0.0, 1.0));
}

/// `_blend(img, grey(img), f)` per pixel.
pub fn adjust_saturation(img: &mut Image, factor: f32) {
    let n = img.pixels();
    for i in 0..n {
        let g = grey(img, i);
        for c in 0..3 {
            let v = &mut img.data[c * n + i];
            *v = (factor * *v + (1.0 - factor) * g).clamp(0.0, 1.0);
        }
    }
}

/// torchvision `_rgb2hsv`, hue shift modulo 1, `_hsv2rgb`.
pub fn adjust_hue(img: &mut Image, shift: f32) {
    let n = img.pixels();
    for i in 0..n {
        let (r, g, b) = (img.data[i], img.data[n + i], img.data[2 * n + i]);
        let maxc = r.max(g).max(b);
        let minc = r.min(g).min(b);
        let eqc = maxc == minc;
        let cr = maxc - minc;
        let s = cr / if eqc { 1.0 } else { maxc };
        let crd = if eqc { 1.0 } else { cr };
        let (rc, gc, bc) = ((maxc - r) / crd, (maxc - g) / crd, (maxc - b) / crd);
        let h = if maxc == r {
            bc - gc
        } else if maxc == g {
            2.0 + rc - bc
        } else {
            4.0 + gc - rc
        };
        // fmod(h / 6 + 1, 1), then (h + shift) % 1 with Python's sign-of-divisor remainder.
        let h = (h / 6.0 + 1.0) % 1.0;
        let h = (h + shift).rem_euclid(1.0);
        let v = maxc;
        let i6 = (h * 6.0).floor();
        let f = h * 6.0 - i6;
        let p = (v * (1.0 - s)).clamp(0.0, 1.0);
        let q = (v * (1.0 - s * f)).clamp(0.0, 1.0);
        let t = (v * (1.0 - s * (1.0 - f))).clamp(0.0, 1.0);
        let (ro, go, bo) = match (i6 as i32).rem_euclid(6) {
            0 => (v, t, p),
            1 => (q, v, p),
            2 => (p, v, t),
            3 => (p, q, v),
            4 => (t, p, v),
            _ => (v, p, q),
        };
        img.data[i] = ro;
        img.data[n + i] = go;
        img.data[2 * n + i] = bo;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn img() -> Image {
        let (w, h) = (7, 5);
        let data = (0..3 * w * h)
            .map(|i| ((i * 37) % 101) as f32 / 100.0)
            .collect();
        Image {
            width: w,
            height: h,
            data,
        }
    }

    #[test]
    fn neutral_params_are_identity() {
        let mut a = img();
        adjust_hue(&mut a, 0.0);
        for (x, y) in a.data.iter().zip(&img().data) {
            assert!((x - y).abs() < 1e-6);
        }
        let mut b = img();
        adjust_contrast(&mut b, 1.0);
        adjust_saturation(&mut b, 1.0);
        adjust_brightness(&mut b, 1.0);
        assert_eq!(b, img());
    }

    #[test]
    fn params_in_range_and_deterministic() {
        let mut r1 = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut r2 = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..100 {
            let p = JitterParams::sample(&mut r1);
            assert_eq!(p, JitterParams::sample(&mut r2));
            assert!((0.8..=1.2).contains(&p.brightness) && (-0.1..=0.1).contains(&p.hue));
        }
    }
}
