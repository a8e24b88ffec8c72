//! Pose files in KITTI odometry format (`poses/NN.txt`): one line per frame, the 12 numbers of the
//! row-major 3x4 camera-to-world transform, world = the camera at frame 0.

use std::fmt::Write as _;
use std::path::Path;

use crate::error::{DataError, Result, read_text, write_file};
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
        if v.len() != 12 || v.iter().any(|x| !x.is_finite()) {
            return Err(DataError::parse_line(
                path,
                i + 1,
                format!("pose line needs 12 finite numbers, found {}", v.len()),
            ));
        }
        out.push(from_row_major_3x4(&std::array::from_fn(|k| v[k])));
    }
    Ok(out)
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
    write_file(path, s.as_bytes())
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
    }
}
