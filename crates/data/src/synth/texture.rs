//! Procedural textures of the synthetic world: hashed value noise, band-limited fractal noise and
//! box-filtered stripe coverage. Every function takes the pixel footprint `fp` (metres per pixel
//! at the hit) and fades detail finer than it, so textures do not alias and views from different
//! distances agree (which the photometric loss relies on).

/// Integer hash of a lattice point and a seed (murmur-like finaliser).
pub fn hash(x: i32, y: i32, seed: u32) -> u32 {
    let mut h = (x as u32).wrapping_mul(0x8DA6_B343)
        ^ (y as u32).wrapping_mul(0xD816_3841)
        ^ seed.wrapping_mul(0xCB1A_B31F);
    h ^= h >> 13;
    h = h.wrapping_mul(0x5BD1_E995);
    h ^= h >> 15;
    h
}

/// Hash mapped to [0, 1).
pub fn hash01(x: i32, y: i32, seed: u32) -> f32 {
    (hash(x, y, seed) >> 8) as f32 / (1u32 << 24) as f32
}

/// Smooth value noise in [0, 1] with unit lattice spacing.
pub fn value_noise(x: f32, y: f32, seed: u32) -> f32 {
    let (ix, iy) = (x.floor(), y.floor());
    let (fx, fy) = (x - ix, y - iy);
    let (sx, sy) = (fx * fx * (3.0 - 2.0 * fx), fy * fy * (3.0 - 2.0 * fy));
    let (ix, iy) = (ix as i32, iy as i32);
    let a = hash01(ix, iy, seed);
    let b = hash01(ix + 1, iy, seed);
    let c = hash01(ix, iy + 1, seed);
    let d = hash01(ix + 1, iy + 1, seed);
    let top = a + (b - a) * sx;
    let bottom = c + (d - c) * sx;
    top + (bottom - top) * sy
}

/// Fractal noise in [0, 1]: `octaves` octaves from wavelength `wavelength` halving each time;
/// octaves with a wavelength under two footprints are replaced by their mean.
pub fn fbm(x: f32, y: f32, seed: u32, wavelength: f32, octaves: u32, fp: f32) -> f32 {
    let mut sum = 0.0;
    let mut norm = 0.0;
    let mut amp = 1.0;
    let mut wl = wavelength;
    for o in 0..octaves {
        let fade = ((wl - 2.0 * fp) / (2.0 * fp)).clamp(0.0, 1.0);
        let n = if fade > 0.0 {
            value_noise(x / wl, y / wl, seed.wrapping_add(o * 7919))
        } else {
            0.5
        };
        sum += amp * (0.5 + (n - 0.5) * fade);
        norm += amp;
        amp *= 0.5;
        wl *= 0.5;
    }
    sum / norm
}

/// Fraction of the window `[u − fp/2, u + fp/2]` covered by lines of width `w` centred at `k·period`.
pub fn stripe_coverage(u: f32, period: f32, w: f32, fp: f32) -> f32 {
    let integral = |v: f32| {
        let v = v + 0.5 * w;
        let k = (v / period).floor();
        k * w + (v - k * period).min(w)
    };
    if fp < 1e-4 {
        let r = (u + 0.5 * w).rem_euclid(period);
        return if r < w { 1.0 } else { 0.0 };
    }
    ((integral(u + 0.5 * fp) - integral(u - 0.5 * fp)) / fp).clamp(0.0, 1.0)
}

/// Linear blend `a + (b − a)·t` of colours.
pub fn mix(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

/// Colour times a scalar.
pub fn scale(a: [f32; 3], s: f32) -> [f32; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// How much of a detail of size `size` survives at footprint `fp` (1 = fully visible).
pub fn detail(size: f32, fp: f32) -> f32 {
    ((size - fp) / fp).clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coverage_averages_to_duty_cycle() {
        // A wide window sees the duty cycle w / period.
        let c = stripe_coverage(0.37, 1.0, 0.1, 10.0);
        assert!((c - 0.1).abs() < 0.011, "{c}");
        assert_eq!(stripe_coverage(0.0, 1.0, 0.1, 0.0), 1.0);
        assert_eq!(stripe_coverage(0.5, 1.0, 0.1, 0.0), 0.0);
        let n = value_noise(3.3, -2.7, 5);
        assert!((0.0..=1.0).contains(&n));
        let f = fbm(1.0, 2.0, 1, 1.0, 4, 100.0);
        assert!((f - 0.5).abs() < 1e-6, "fully faded noise is its mean: {f}");
    }
}
