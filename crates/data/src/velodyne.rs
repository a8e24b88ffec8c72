//! Velodyne scans (`velodyne_points/data/<%010d>.bin`: N x 4 little-endian f32 `x y z reflectance`,
//! x forward, y left, z up) and Monodepth2's `generate_depth_map` (kitti_utils.py).

use std::path::Path;

pub use eval::DepthMap;

use crate::calib::{CamToCam, VeloToCam};
use crate::error::{DataError, Result, write_atomic};
use crate::geometry::Mat4;

/// Bytes per point (4 x f32).
const POINT_BYTES: usize = 16;

/// One velodyne return.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VeloPoint {
    /// Forward, metres.
    pub x: f32,
    /// Left, metres.
    pub y: f32,
    /// Up, metres.
    pub z: f32,
    /// Reflectance in [0, 1].
    pub reflectance: f32,
}

/// Reads a `.bin` scan; errors if its size is not a multiple of 16 bytes.
pub fn read_velodyne(path: &Path) -> Result<Vec<VeloPoint>> {
    if !path.exists() {
        return Err(DataError::MissingFrame {
            path: path.to_path_buf(),
            needed_by: "velodyne scan".into(),
        });
    }
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    if bytes.len() % POINT_BYTES != 0 {
        return Err(DataError::VelodyneSize {
            path: path.to_path_buf(),
            size: bytes.len() as u64,
        });
    }
    let f = |c: &[u8]| f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
    Ok(bytes
        .chunks_exact(POINT_BYTES)
        .map(|c| VeloPoint {
            x: f(&c[0..4]),
            y: f(&c[4..8]),
            z: f(&c[8..12]),
            reflectance: f(&c[12..16]),
        })
        .collect())
}

/// Writes a `.bin` scan.
pub fn write_velodyne(path: &Path, points: &[VeloPoint]) -> Result<()> {
    let mut bytes = Vec::with_capacity(points.len() * POINT_BYTES);
    for p in points {
        for v in [p.x, p.y, p.z, p.reflectance] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
    }
    write_atomic(path, &bytes)
}

/// Monodepth2 `generate_depth_map(calib_dir, velo_filename, cam, vel_depth)`:
/// `P = P_rect_0{cam} · R_rect_00 · [R|T]`, keep points with x ≥ 0, project, pixel =
/// `round(u) − 1, round(v) − 1` (numpy rounds half to even; the −1 is MD2's MATLAB compatibility),
/// keep in-bounds pixels of `S_rect_02`, depth = camera z (or velodyne x with `vel_depth`),
/// duplicates take the minimum, negatives become 0. Computed in f64 like numpy.
///
/// # Shapes
/// Returns `[H, W]` with `(W, H) = S_rect_02`.
pub fn generate_depth_map(
    cam2cam: &CamToCam,
    velo2cam: &VeloToCam,
    points: &[VeloPoint],
    cam: usize,
    vel_depth: bool,
) -> DepthMap {
    // P_rect padded with a zero row, as Monodepth2's `np.vstack((P_rect, [0, 0, 0, 1]))[:3]`
    // uses only the top three rows.
    let p_rect = Mat4::from_fn(|r, c| {
        if r < 3 {
            cam2cam.p_rect[cam][r][c]
        } else {
            0.0
        }
    });
    let p = p_rect * cam2cam.r_rect_4x4() * velo2cam.to_4x4();
    // MD2 always takes the image shape from S_rect_02, whatever `cam` is.
    let (w, h) = cam2cam.image_size(2);
    let mut depth = DepthMap::filled(w, h, 0.0);
    let mut seen = vec![false; w * h];
    for pt in points.iter().filter(|pt| pt.x >= 0.0) {
        let v = [f64::from(pt.x), f64::from(pt.y), f64::from(pt.z), 1.0];
        let row =
            |i: usize| p[(i, 0)] * v[0] + p[(i, 1)] * v[1] + p[(i, 2)] * v[2] + p[(i, 3)] * v[3];
        let z = row(2);
        let u = (row(0) / z).round_ties_even() - 1.0;
        let vv = (row(1) / z).round_ties_even() - 1.0;
        let d = if vel_depth { v[0] } else { z };
        // NaN from z == 0 fails these comparisons, as in numpy.
        if !(u >= 0.0 && vv >= 0.0 && u < w as f64 && vv < h as f64) {
            continue;
        }
        let idx = vv as usize * w + u as usize;
        let d = d as f32;
        if !seen[idx] || d < depth.data[idx] {
            depth.data[idx] = d;
            seen[idx] = true;
        }
    }
    for v in &mut depth.data {
        if *v < 0.0 {
            *v = 0.0;
        }
    }
    depth
}

/// Factor of KITTI's improved ground-truth PNGs (`uint16 / 256` metres, 0 = invalid).
pub const DEPTH_PNG_SCALE: f32 = 256.0;

/// Reads `proj_depth/groundtruth/image_02/<%010d>.png` (16-bit grey) as metres.
pub fn read_depth_png(path: &Path) -> Result<DepthMap> {
    if !path.exists() {
        return Err(DataError::MissingFrame {
            path: path.to_path_buf(),
            needed_by: "ground-truth depth".into(),
        });
    }
    let img = image::open(path).map_err(|source| DataError::Image {
        path: path.to_path_buf(),
        source,
    })?;
    let img = match img {
        image::DynamicImage::ImageLuma16(i) => i,
        other => {
            return Err(DataError::format(
                path,
                format!("depth PNG must be 16-bit grey, found {:?}", other.color()),
            ));
        }
    };
    let (w, h) = img.dimensions();
    Ok(DepthMap {
        width: w as usize,
        height: h as usize,
        data: img
            .into_raw()
            .into_iter()
            .map(|v| f32::from(v) / DEPTH_PNG_SCALE)
            .collect(),
    })
}

/// Writes a depth map as KITTI's 16-bit PNG (`round(d · 256)`, saturating at 65535, 0 = invalid).
pub fn write_depth_png(path: &Path, depth: &DepthMap) -> Result<()> {
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent).map_err(|e| DataError::io(parent, e))?;
    }
    let raw: Vec<u16> = depth
        .data
        .iter()
        .map(|&d| {
            if d > 0.0 {
                (d * DEPTH_PNG_SCALE).round().min(f32::from(u16::MAX)) as u16
            } else {
                0
            }
        })
        .collect();
    let img = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(
        depth.width as u32,
        depth.height as u32,
        raw,
    )
    .ok_or_else(|| DataError::format(path, "depth buffer size mismatch"))?;
    img.save(path).map_err(|source| DataError::Image {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn velodyne_round_trip_and_bad_size() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("0000000000.bin");
        let pts: Vec<VeloPoint> = (0..10)
            .map(|i| VeloPoint {
                x: i as f32,
                y: -0.5 * i as f32,
                z: 1.25,
                reflectance: 0.1 * i as f32,
            })
            .collect();
        write_velodyne(&p, &pts).unwrap();
        assert_eq!(read_velodyne(&p).unwrap(), pts);
        let mut b = std::fs::read(&p).unwrap();
        b.truncate(b.len() - 3);
        std::fs::write(&p, &b).unwrap();
        let err = read_velodyne(&p).unwrap_err();
        assert!(
            matches!(err, DataError::VelodyneSize { size: 157, .. }),
            "{err}"
        );
        assert!(err.to_string().contains("0000000000.bin"));
    }

    #[test]
    fn depth_png_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("d.png");
        let d = DepthMap {
            width: 3,
            height: 2,
            data: vec![0.0, 1.5, 80.0, 255.99, 0.00390625, 12.34],
        };
        write_depth_png(&p, &d).unwrap();
        let back = read_depth_png(&p).unwrap();
        for (a, b) in d.data.iter().zip(&back.data) {
            assert!((a - b).abs() <= 0.5 / DEPTH_PNG_SCALE, "{a} {b}");
        }
    }

    #[test]
    fn generate_depth_map_md2_semantics() {
        // Identity rig: P = [K | 0], velodyne axes = camera axes permuted (x fwd, y left, z up).
        let k = [
            [10.0, 0.0, 5.0, 0.0],
            [0.0, 10.0, 4.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
        ];
        let c2c = CamToCam {
            s_rect: [(8.0, 6.0); 4],
            r_rect_00: crate::geometry::Mat3::identity(),
            p_rect: [k; 4],
        };
        let v2c = VeloToCam {
            r: crate::geometry::Mat3::new(0.0, -1.0, 0.0, 0.0, 0.0, -1.0, 1.0, 0.0, 0.0),
            t: [0.0; 3],
        };
        let pt = |x: f32, y: f32, z: f32| VeloPoint {
            x,
            y,
            z,
            reflectance: 0.0,
        };
        let pts = vec![
            pt(2.0, 0.0, 0.0),  // u=5, v=4 -> pixel (4, 3)
            pt(1.0, 0.0, 0.0),  // same pixel, nearer -> min
            pt(3.0, 0.0, 0.0),  // same pixel, farther
            pt(-1.0, 0.0, 0.0), // behind: dropped
            pt(2.0, 0.5, 0.0),  // u = 5 - 2.5 = 2.5 -> round half even 2 -> pixel 1
            pt(2.0, 2.0, 0.0),  // u = -5 -> out of bounds
        ];
        let d = generate_depth_map(&c2c, &v2c, &pts, 2, false);
        assert_eq!(d.at(4, 3), 1.0);
        assert_eq!(d.at(1, 3), 2.0);
        assert_eq!(d.data.iter().filter(|&&v| v > 0.0).count(), 2);
    }
}
