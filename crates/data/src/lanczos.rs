//! Lanczos resampling exactly as Pillow's `Image.resize(size, Image.LANCZOS)` on an `RGB` image
//! (libImaging/Resample.c): a = 3 windowed sinc, support scaled by the scale factor when
//! downscaling (antialiased), two 1-D passes in Pillow's order, 8-bit fixed-point coefficients
//! with 22 fractional bits and rounding/clipping to `u8` after each pass.
//!
//! Monodepth2 and BaseBoostDepth resize with PIL LANCZOS and chain the scales
//! (full -> s0 -> s1 -> s2 -> s3); [`resize_chain`] does the same.

use crate::rgb::Rgb8;

/// Lanczos window half-width `a`.
const LANCZOS_SUPPORT: f64 = 3.0;
/// Fractional bits of Pillow's 8-bit-per-channel fixed-point coefficients (`32 - 8 - 2`).
const PRECISION_BITS: u32 = 32 - 8 - 2;

fn sinc(x: f64) -> f64 {
    if x == 0.0 {
        1.0
    } else {
        let x = x * std::f64::consts::PI;
        x.sin() / x
    }
}

fn lanczos(x: f64) -> f64 {
    if (-LANCZOS_SUPPORT..LANCZOS_SUPPORT).contains(&x) {
        sinc(x) * sinc(x / LANCZOS_SUPPORT)
    } else {
        0.0
    }
}

/// Per output pixel: first input index, number of taps, fixed-point weights (`ksize` each).
struct Coeffs {
    ksize: usize,
    bounds: Vec<(usize, usize)>,
    weights: Vec<i32>,
}

/// Pillow `precompute_coeffs` + `normalize_coeffs_8bpc` for the box `[0, in_size)`.
fn precompute(in_size: usize, out_size: usize) -> Coeffs {
    let scale = in_size as f64 / out_size as f64;
    let filterscale = scale.max(1.0);
    let support = LANCZOS_SUPPORT * filterscale;
    let ksize = support.ceil() as usize * 2 + 1;
    let mut bounds = Vec::with_capacity(out_size);
    let mut weights = vec![0i32; out_size * ksize];
    let mut k = vec![0f64; ksize];
    for xx in 0..out_size {
        let center = (xx as f64 + 0.5) * scale;
        let ss = 1.0 / filterscale;
        // C casts truncate toward zero; negative values are clamped to 0 right after.
        let xmin = ((center - support + 0.5) as i64).max(0) as usize;
        let xmax = ((center + support + 0.5) as i64).min(in_size as i64) as usize - xmin;
        let mut ww = 0.0;
        for (x, kx) in k.iter_mut().enumerate().take(xmax) {
            let w = lanczos((x as f64 + xmin as f64 - center + 0.5) * ss);
            *kx = w;
            ww += w;
        }
        for x in 0..ksize {
            let v = if x < xmax && ww != 0.0 {
                k[x] / ww
            } else if x < xmax {
                k[x]
            } else {
                0.0
            };
            let fixed = v * f64::from(1u32 << PRECISION_BITS);
            weights[xx * ksize + x] = if v < 0.0 {
                (-0.5 + fixed) as i32
            } else {
                (0.5 + fixed) as i32
            };
        }
        bounds.push((xmin, xmax));
    }
    Coeffs {
        ksize,
        bounds,
        weights,
    }
}

fn clip8(v: i64) -> u8 {
    if v >= (1i64 << PRECISION_BITS << 8) {
        255
    } else if v <= 0 {
        0
    } else {
        (v >> PRECISION_BITS) as u8
    }
}

fn horizontal(src: &Rgb8, out_w: usize, c: &Coeffs) -> Rgb8 {
    let mut out = Rgb8::new(out_w, src.height);
    for y in 0..src.height {
        let row = &src.data[y * src.width * 3..(y + 1) * src.width * 3];
        for xx in 0..out_w {
            let (xmin, xmax) = c.bounds[xx];
            let k = &c.weights[xx * c.ksize..xx * c.ksize + xmax];
            let mut ss = [1i64 << (PRECISION_BITS - 1); 3];
            for (x, &kx) in k.iter().enumerate() {
                let p = (x + xmin) * 3;
                for ch in 0..3 {
                    ss[ch] += i64::from(row[p + ch]) * i64::from(kx);
                }
            }
            let o = (y * out_w + xx) * 3;
            for ch in 0..3 {
                out.data[o + ch] = clip8(ss[ch]);
            }
        }
    }
    out
}

fn vertical(src: &Rgb8, out_h: usize, c: &Coeffs) -> Rgb8 {
    let w = src.width;
    let mut out = Rgb8::new(w, out_h);
    for yy in 0..out_h {
        let (ymin, ymax) = c.bounds[yy];
        let k = &c.weights[yy * c.ksize..yy * c.ksize + ymax];
        for x in 0..w {
            let mut ss = [1i64 << (PRECISION_BITS - 1); 3];
            for (y, &ky) in k.iter().enumerate() {
                let p = ((y + ymin) * w + x) * 3;
                for ch in 0..3 {
                    ss[ch] += i64::from(src.data[p + ch]) * i64::from(ky);
                }
            }
            let o = (yy * w + x) * 3;
            for ch in 0..3 {
                out.data[o + ch] = clip8(ss[ch]);
            }
        }
    }
    out
}

/// Resizes to `width x height` like Pillow's `resize((width, height), LANCZOS)`; bit-exact.
///
/// Returns a copy when the size is unchanged (Pillow does the same).
pub fn resize_lanczos(src: &Rgb8, width: usize, height: usize) -> Rgb8 {
    assert!(width > 0 && height > 0, "resize target must be non-empty");
    let need_h = width != src.width;
    let need_v = height != src.height;
    // Pillow 13's order (`ImagingResampleInner`): the vertical pass first when the height loses
    // more than twice as many pixels as the width, else the horizontal pass first. The passes
    // round to 8 bits in between, so the order changes the result.
    let (dw, dh) = (
        src.width as i64 - width as i64,
        src.height as i64 - height as i64,
    );
    let vertical_first = dh > 0 && dh > 2 * dw;
    let h_pass = |img: &Rgb8| horizontal(img, width, &precompute(img.width, width));
    let v_pass = |img: &Rgb8| vertical(img, height, &precompute(img.height, height));
    match (need_h, need_v) {
        (false, false) => src.clone(),
        (true, false) => h_pass(src),
        (false, true) => v_pass(src),
        (true, true) if vertical_first => h_pass(&v_pass(src)),
        (true, true) => v_pass(&h_pass(src)),
    }
}

/// Monodepth2's chained resize: `full -> (W, H) -> (W/2, H/2) -> ...` for `num_scales` scales,
/// with sizes `W // 2^s`, `H // 2^s`.
pub fn resize_chain(full: &Rgb8, width: usize, height: usize, num_scales: usize) -> Vec<Rgb8> {
    let mut out: Vec<Rgb8> = Vec::with_capacity(num_scales);
    for s in 0..num_scales {
        let (w, h) = (width >> s, height >> s);
        let src = if s == 0 { full } else { &out[s - 1] };
        let next = resize_lanczos(src, w, h);
        out.push(next);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_image_stays_constant() {
        let mut img = Rgb8::new(50, 30);
        img.data.iter_mut().for_each(|v| *v = 173);
        for (w, h) in [(17, 9), (120, 61), (50, 7)] {
            let out = resize_lanczos(&img, w, h);
            assert!(out.data.iter().all(|&v| v == 173), "{w}x{h}");
        }
    }

    #[test]
    fn weights_sum_to_one_in_fixed_point() {
        for (i, o) in [(1242usize, 640usize), (640, 320), (20, 64), (7, 3)] {
            let c = precompute(i, o);
            for xx in 0..o {
                let s: i64 = c.weights[xx * c.ksize..(xx + 1) * c.ksize]
                    .iter()
                    .map(|&v| i64::from(v))
                    .sum();
                assert!(
                    (s - (1 << PRECISION_BITS)).abs() <= c.ksize as i64,
                    "{i}->{o} px {xx}: {s}"
                );
            }
        }
    }
}
