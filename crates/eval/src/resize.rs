//! Bilinear resizing with OpenCV `cv2.resize(..., interpolation=INTER_LINEAR)` semantics.
//!
//! Monodepth2 and BaseBoostDepth resize the predicted *disparity* to the ground-truth size with
//! `cv2.resize` before inverting it. OpenCV maps destination pixel `d` to the source coordinate
//! `(d + 0.5) * scale - 0.5` (half-pixel centres, `scale = 1 / (dst / src)`, all in f64), takes
//! `floor` as the left tap and the f64 fraction rounded to f32 as the weight (measured against
//! OpenCV 5.1 with impulse images), and clamps out-of-range taps to the border pixel with weight 1 (`imgproc/src/resize.cpp`, `resizeGeneric_`). Each pass is computed in f32 like
//! OpenCV's float path: horizontal first, then vertical.

use crate::depth_map::DepthMap;

/// One destination coordinate: left/top source index and its two weights.
#[derive(Debug, Clone, Copy)]
struct Tap {
    index: usize,
    next: usize,
    w0: f32,
    w1: f32,
}

fn taps(src_len: usize, dst_len: usize) -> Vec<Tap> {
    // OpenCV: inv_scale = dst/src (f64), scale = 1/inv_scale.
    let inv_scale = dst_len as f64 / src_len as f64;
    let scale = 1.0 / inv_scale;
    (0..dst_len)
        .map(|d| {
            // The fraction is taken in f64 and only then rounded to f32 (OpenCV 4.x/5.x).
            let f = (d as f64 + 0.5) * scale - 0.5;
            let s = f.floor();
            let mut frac = (f - s) as f32;
            let mut s = s as i64;
            if s < 0 {
                frac = 0.0;
                s = 0;
            }
            if s >= src_len as i64 - 1 {
                frac = 0.0;
                s = src_len as i64 - 1;
            }
            let index = s as usize;
            Tap {
                index,
                next: (index + 1).min(src_len - 1),
                w0: 1.0 - frac,
                w1: frac,
            }
        })
        .collect()
}

/// Resizes `src` to `width x height` with OpenCV's `INTER_LINEAR` rules.
///
/// # Shapes
/// `src`: `[src.height, src.width]` -> returns `[height, width]`.
pub fn resize_linear(src: &DepthMap, width: usize, height: usize) -> DepthMap {
    if src.width == width && src.height == height {
        return src.clone();
    }
    let xt = taps(src.width, width);
    let yt = taps(src.height, height);
    // Horizontal pass on every source row that is needed (all of them, for simplicity).
    let mut rows = vec![0f32; src.height * width];
    for y in 0..src.height {
        let s = &src.data[y * src.width..(y + 1) * src.width];
        let d = &mut rows[y * width..(y + 1) * width];
        for (out, t) in d.iter_mut().zip(&xt) {
            // The right border of OpenCV uses only the first tap (weight 1).
            *out = if t.w1 == 0.0 {
                s[t.index] * t.w0
            } else {
                s[t.index] * t.w0 + s[t.next] * t.w1
            };
        }
    }
    let mut data = vec![0f32; width * height];
    for (y, t) in yt.iter().enumerate() {
        let r0 = &rows[t.index * width..(t.index + 1) * width];
        let r1 = &rows[t.next * width..(t.next + 1) * width];
        let d = &mut data[y * width..(y + 1) * width];
        for x in 0..width {
            d[x] = r0[x] * t.w0 + r1[x] * t.w1;
        }
    }
    DepthMap {
        width,
        height,
        data,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identity_size_is_a_copy() {
        let m = DepthMap {
            width: 3,
            height: 2,
            data: vec![1., 2., 3., 4., 5., 6.],
        };
        assert_eq!(resize_linear(&m, 3, 2), m);
    }

    #[test]
    fn upscale_two_x_uses_half_pixel_centres() {
        // cv2.resize(np.array([[0., 4.]], np.float32), (4, 1)) == [[0, 1, 3, 4]]
        let m = DepthMap {
            width: 2,
            height: 1,
            data: vec![0., 4.],
        };
        let r = resize_linear(&m, 4, 1);
        assert_eq!(r.data, vec![0., 1., 3., 4.]);
    }
}
