//! Pose files in KITTI odometry format (`poses/NN.txt`): one line per frame, the 12 numbers of the
//! row-major 3x4 camera-to-world transform, world = the camera at frame 0.

use std::fmt::Write as _;
use std::path::Path;

use crate::error::{DataError, Result, read_text, write_atomic};
use crate::geometry::{Mat4, from_row_major_3x4, to_row_major_3x4};

/// Reads a pose file; every line must hold 12 finite numbers.
pub fn read_poses(path: &Path) -> Result<Vec<Mat4>> {
    let text = read_text(path)?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let v: Vec<f64> = line
            .split_whitespace()
            .map(str::parse::<f64>)
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| DataError::parse_line(path, i + 1, "pose line has a non-numeric value"))?;
        if v.len() != 12 {
            return Err(DataError::parse_line(
                path,
                i + 1,
                format!("pose line needs 12 numbers, found {}", v.len()),
            ));
        }
        if let Some(problem) = pose_problem(&v) {
            return Err(DataError::parse_line(path, i + 1, problem));
        }
        out.push(from_row_major_3x4(&std::array::from_fn(|k| v[k])));
    }
    Ok(out)
}

/// The largest translation a pose may hold (m): far beyond any drive, and small enough that
/// differences and squares of positions stay finite in the ATE.
pub const MAX_TRANSLATION: f64 = 1e7;

/// Why a row-major 3x4 camera-to-world transform is not a pose, if it is not one: a value that
/// is not finite, a rotation block that is not orthonormal (within 1e-3, what KITTI's
/// 12-digit files hold to far better), or a translation beyond [`MAX_TRANSLATION`].
fn pose_problem(v: &[f64]) -> Option<String> {
    if let Some(k) = v.iter().position(|x| !x.is_finite()) {
        return Some(format!(
            "value {} of 12 is {}, not a finite number",
            k + 1,
            v[k]
        ));
    }
    let r = |i: usize, j: usize| v[4 * i + j];
    for a in 0..3 {
        for b in 0..3 {
            let dot: f64 = (0..3).map(|k| r(k, a) * r(k, b)).sum();
            let want = if a == b { 1.0 } else { 0.0 };
            if (dot - want).abs() > 1e-3 {
                return Some(format!(
                    "the rotation block is not orthonormal (column {a} . column {b} = {dot:.6}, \
                     should be {want})"
                ));
            }
        }
    }
    if let Some(k) = [3, 7, 11]
        .into_iter()
        .find(|&k| v[k].abs() > MAX_TRANSLATION)
    {
        return Some(format!(
            "translation {:e} m is beyond {MAX_TRANSLATION:e} m",
            v[k]
        ));
    }
    None
}

/// Writes poses (`%e` with 12 significant digits).
pub fn write_poses(path: &Path, poses: &[Mat4]) -> Result<()> {
    let mut s = String::new();
    for m in poses {
        let line: Vec<String> = to_row_major_3x4(m)
            .iter()
            .map(|v| format!("{v:.12e}"))
            .collect();
        let _ = writeln!(s, "{}", line.join(" "));
    }
    write_atomic(path, s.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{from_rt, rot_y};

    #[test]
    fn round_trip_and_errors() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("09.txt");
        let poses = vec![Mat4::identity(), from_rt(&rot_y(0.01), [0.1, 0.0, 1.3])];
        write_poses(&p, &poses).unwrap();
        let back = read_poses(&p).unwrap();
        for (a, b) in poses.iter().zip(&back) {
            assert!((a - b).abs().max() < 1e-12);
        }
        std::fs::write(&p, "1 0 0 0 0 1 0 0 0 0 1 0\n1 2 3\n").unwrap();
        let e = read_poses(&p).unwrap_err().to_string();
        assert!(e.contains("09.txt:2") && e.contains("found 3"), "{e}");
        // Issue 29: numbers that parse but are no pose were read and gave `inf ± NaN`.
        for (line, says) in [
            ("nan 0 0 0 0 1 0 0 0 0 1 0", "value 1 of 12 is NaN"),
            ("1e308 0 0 0 0 1 0 0 0 0 1 0", "not orthonormal"),
            ("1 0 0 1e308 0 1 0 0 0 0 1 0", "translation 1e308 m"),
            ("2 0 0 0 0 1 0 0 0 0 1 0", "not orthonormal"),
        ] {
            std::fs::write(&p, format!("1 0 0 0 0 1 0 0 0 0 1 0\n{line}\n")).unwrap();
            let e = read_poses(&p).unwrap_err().to_string();
            assert!(e.contains("09.txt:2") && e.contains(says), "{line}: {e}");
        }
    }
}
