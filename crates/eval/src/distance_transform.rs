//! Exact Euclidean distance transform, equal to `scipy.ndimage.distance_transform_edt`.
//!
//! Meijster, Roerdink & Hesselink (2000), "A general algorithm for computing distance transforms
//! in linear time": a column pass gives the vertical distance to the nearest feature, a row pass
//! takes the lower envelope of parabolas with the integer separator `Sep`. All arithmetic is on
//! integers, so the squared distances are exact and `sqrt` of them equals SciPy's `float64`
//! output bit for bit.

use rayon::prelude::*;

/// Distance (pixels) of every pixel to the nearest `true` pixel of `features`;
/// 0 on feature pixels.
///
/// `scipy.ndimage.distance_transform_edt(1 - features)` computes the same numbers. With no
/// feature pixel at all SciPy returns undefined values; this returns `f64::INFINITY` everywhere.
///
/// # Shapes
/// `features`: `[height, width]` row-major -> `[height, width]`.
pub fn distance_to_features(features: &[bool], width: usize, height: usize) -> Vec<f64> {
    assert_eq!(
        features.len(),
        width * height,
        "distance_to_features: buffer is not width*height"
    );
    if !features.iter().any(|&f| f) {
        return vec![f64::INFINITY; width * height];
    }
    // Any value above width + height is "no feature in this column".
    let inf = (width + height + 1) as i64;
    // Phase 1, by rows so that it streams through memory: g = vertical distance.
    let mut g = vec![inf; width * height];
    for y in 0..height {
        for x in 0..width {
            let i = y * width + x;
            g[i] = if features[i] {
                0
            } else if y > 0 {
                (g[i - width] + 1).min(inf)
            } else {
                inf
            };
        }
    }
    for y in (0..height.saturating_sub(1)).rev() {
        for x in 0..width {
            let i = y * width + x;
            let below = g[i + width] + 1;
            if below < g[i] {
                g[i] = below;
            }
        }
    }
    // Phase 2, each row independently.
    let mut out = vec![0f64; width * height];
    out.par_chunks_mut(width)
        .enumerate()
        .for_each(|(y, row_out)| {
            let gr = &g[y * width..(y + 1) * width];
            let f = |x: i64, i: i64| (x - i) * (x - i) + gr[i as usize] * gr[i as usize];
            let sep = |i: i64, u: i64| {
                let num = u * u - i * i + gr[u as usize] * gr[u as usize]
                    - gr[i as usize] * gr[i as usize];
                num.div_euclid(2 * (u - i))
            };
            let n = width as i64;
            let mut s = vec![0i64; width];
            let mut t = vec![0i64; width];
            let mut q: i64 = 0;
            for u in 1..n {
                while q >= 0 && f(t[q as usize], s[q as usize]) > f(t[q as usize], u) {
                    q -= 1;
                }
                if q < 0 {
                    q = 0;
                    s[0] = u;
                } else {
                    let w = 1 + sep(s[q as usize], u);
                    if w < n {
                        q += 1;
                        s[q as usize] = u;
                        t[q as usize] = w;
                    }
                }
            }
            for u in (0..n).rev() {
                let d2 = f(u, s[q as usize]);
                row_out[u as usize] = if gr[s[q as usize] as usize] >= inf {
                    f64::INFINITY
                } else {
                    (d2 as f64).sqrt()
                };
                if u == t[q as usize] {
                    q -= 1;
                }
            }
        });
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute(features: &[bool], w: usize, h: usize) -> Vec<f64> {
        (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as i64, (i / w) as i64);
                (0..w * h)
                    .filter(|&j| features[j])
                    .map(|j| {
                        let (a, b) = ((j % w) as i64, (j / w) as i64);
                        (((x - a) * (x - a) + (y - b) * (y - b)) as f64).sqrt()
                    })
                    .fold(f64::INFINITY, f64::min)
            })
            .collect()
    }

    #[test]
    fn equals_brute_force() {
        let (w, h) = (23, 17);
        let mut state = 12345u64;
        let features: Vec<bool> = (0..w * h)
            .map(|_| {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (state >> 33).is_multiple_of(29)
            })
            .collect();
        assert_eq!(
            distance_to_features(&features, w, h),
            brute(&features, w, h)
        );
    }

    #[test]
    fn single_feature_and_none() {
        let mut f = vec![false; 5 * 4];
        assert!(
            distance_to_features(&f, 5, 4)
                .iter()
                .all(|d| d.is_infinite())
        );
        f[0] = true;
        let d = distance_to_features(&f, 5, 4);
        assert_eq!(d[4 + 3 * 5], 5.0);
    }
}
