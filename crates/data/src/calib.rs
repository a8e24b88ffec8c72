//! KITTI calibration files: `calib_cam_to_cam.txt`, `calib_velo_to_cam.txt` (raw) and the
//! odometry `calib.txt`, read as Monodepth2's `read_calib_file` does (`key: v v v ...` per line,
//! non-numeric values such as `calib_time` ignored) and written in KITTI's own format.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::error::{DataError, Result, read_text, write_atomic};
use crate::geometry::{Mat3, Mat4, from_row_major_3x4, from_rt, to_row_major_3x4};

/// Largest image side a calibration may give (KITTI's is 1242): a typo such as `100000` would
/// otherwise size buffers of tens of gigabytes.
pub const MAX_IMAGE_SIDE: f64 = 20_000.0;

/// Number of cameras of the KITTI rig (0, 1 grey; 2, 3 colour).
pub const NUM_CAMERAS: usize = 4;

/// A parsed `key: values` calibration file, keeping line numbers for error messages.
#[derive(Debug, Clone)]
pub struct CalibFile {
    path: PathBuf,
    entries: HashMap<String, (usize, String)>,
}

impl CalibFile {
    /// Reads a calibration file. Every non-empty line must contain `:`.
    pub fn read(path: &Path) -> Result<Self> {
        let text = read_text(path)?;
        Self::parse(path, &text)
    }

    /// Parses calibration text (the `path` is only used in errors).
    pub fn parse(path: &Path, text: &str) -> Result<Self> {
        let mut entries = HashMap::new();
        for (i, line) in text.lines().enumerate() {
            if line.trim().is_empty() {
                continue;
            }
            let Some((key, value)) = line.split_once(':') else {
                return Err(DataError::parse_line(
                    path,
                    i + 1,
                    format!("expected `key: values`, got {line:?}"),
                ));
            };
            entries.insert(key.trim().to_string(), (i + 1, value.trim().to_string()));
        }
        Ok(Self {
            path: path.to_path_buf(),
            entries,
        })
    }

    /// The file this was read from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The `n` numbers of `key`; errors name the file and the line.
    pub fn floats(&self, key: &str, n: usize) -> Result<Vec<f64>> {
        let Some((line, value)) = self.entries.get(key) else {
            return Err(DataError::parse_file(
                &self.path,
                format!("missing key `{key}`"),
            ));
        };
        let vals: Vec<f64> = value
            .split_whitespace()
            .map(|t| t.parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| {
                DataError::parse_line(
                    &self.path,
                    *line,
                    format!("`{key}` has a non-numeric value: {value:?}"),
                )
            })?;
        if vals.len() != n {
            return Err(DataError::parse_line(
                &self.path,
                *line,
                format!("`{key}` needs {n} numbers, found {}", vals.len()),
            ));
        }
        if vals.iter().any(|v| !v.is_finite()) {
            return Err(DataError::parse_line(
                &self.path,
                *line,
                format!("`{key}` has a non-finite value"),
            ));
        }
        Ok(vals)
    }

    fn mat3(&self, key: &str) -> Result<Mat3> {
        let v = self.floats(key, 9)?;
        Ok(Mat3::from_row_slice(&v))
    }

    fn mat34(&self, key: &str) -> Result<[[f64; 4]; 3]> {
        let v = self.floats(key, 12)?;
        Ok([
            [v[0], v[1], v[2], v[3]],
            [v[4], v[5], v[6], v[7]],
            [v[8], v[9], v[10], v[11]],
        ])
    }
}

/// The rectified part of `calib_cam_to_cam.txt` that depth generation and training need.
#[derive(Debug, Clone, PartialEq)]
pub struct CamToCam {
    /// `S_rect_0X`: rectified image size `(width, height)` per camera.
    pub s_rect: [(f64, f64); NUM_CAMERAS],
    /// `R_rect_00`: rectifying rotation of the reference camera.
    pub r_rect_00: Mat3,
    /// `P_rect_0X`: 3x4 projection of rectified reference-camera points into camera X.
    pub p_rect: [[[f64; 4]; 3]; NUM_CAMERAS],
}

impl CamToCam {
    /// Reads `calib_cam_to_cam.txt` (requires `S_rect_0X`, `P_rect_0X` for X in 0..4, `R_rect_00`).
    pub fn read(path: &Path) -> Result<Self> {
        Self::from_file(&CalibFile::read(path)?)
    }

    /// Extracts the fields from a parsed file.
    pub fn from_file(f: &CalibFile) -> Result<Self> {
        let mut s_rect = [(0.0, 0.0); NUM_CAMERAS];
        let mut p_rect = [[[0.0; 4]; 3]; NUM_CAMERAS];
        for cam in 0..NUM_CAMERAS {
            let s = f.floats(&format!("S_rect_0{cam}"), 2)?;
            if !(1.0..=MAX_IMAGE_SIDE).contains(&s[0]) || !(1.0..=MAX_IMAGE_SIDE).contains(&s[1]) {
                return Err(DataError::parse_file(
                    f.path(),
                    format!(
                        "S_rect_0{cam} must be an image size in [1, {MAX_IMAGE_SIDE}] pixels, got {s:?}"
                    ),
                ));
            }
            s_rect[cam] = (s[0], s[1]);
            p_rect[cam] = f.mat34(&format!("P_rect_0{cam}"))?;
        }
        Ok(Self {
            s_rect,
            r_rect_00: f.mat3("R_rect_00")?,
            p_rect,
        })
    }

    /// Image size `(width, height)` of camera `cam` as integers (MD2: `S_rect_02[::-1].astype(int32)`).
    pub fn image_size(&self, cam: usize) -> (usize, usize) {
        (self.s_rect[cam].0 as usize, self.s_rect[cam].1 as usize)
    }

    /// `R_rect_00` as a 4x4 transform.
    pub fn r_rect_4x4(&self) -> Mat4 {
        from_rt(&self.r_rect_00, [0.0; 3])
    }

    /// Writes a full KITTI-format file (also the unrectified `S/K/D/R/T_0X` and `R_rect_0X`, which
    /// the synthetic rig sets to the rectified values so that every KITTI tool finds its keys).
    pub fn write(&self, path: &Path, calib_time: &str) -> Result<()> {
        let mut s = String::new();
        let _ = writeln!(s, "calib_time: {calib_time}");
        let _ = writeln!(s, "corner_dist: {}", sci(&[9.95e-2]));
        for cam in 0..NUM_CAMERAS {
            let (w, h) = self.s_rect[cam];
            let p = &self.p_rect[cam];
            let k = [
                p[0][0], p[0][1], p[0][2], p[1][0], p[1][1], p[1][2], p[2][0], p[2][1], p[2][2],
            ];
            let _ = writeln!(s, "S_0{cam}: {}", sci(&[w, h]));
            let _ = writeln!(s, "K_0{cam}: {}", sci(&k));
            let _ = writeln!(s, "D_0{cam}: {}", sci(&[0.0; 5]));
            let _ = writeln!(s, "R_0{cam}: {}", sci(&flat3(&identity3())));
            let tx = if p[0][0] != 0.0 {
                p[0][3] / p[0][0]
            } else {
                0.0
            };
            let _ = writeln!(s, "T_0{cam}: {}", sci(&[tx, 0.0, 0.0]));
            let _ = writeln!(s, "S_rect_0{cam}: {}", sci(&[w, h]));
            let r = if cam == 0 {
                self.r_rect_00
            } else {
                identity3()
            };
            let _ = writeln!(s, "R_rect_0{cam}: {}", sci(&flat3(&r)));
            let _ = writeln!(s, "P_rect_0{cam}: {}", sci(&p.concat()));
        }
        write_atomic(path, s.as_bytes())
    }
}

/// `calib_velo_to_cam.txt`: rigid transform from the velodyne frame to the (unrectified) camera 0.
#[derive(Debug, Clone, PartialEq)]
pub struct VeloToCam {
    /// Rotation `R`.
    pub r: Mat3,
    /// Translation `T` in metres.
    pub t: [f64; 3],
}

impl VeloToCam {
    /// Reads `calib_velo_to_cam.txt` (requires `R` and `T`).
    pub fn read(path: &Path) -> Result<Self> {
        let f = CalibFile::read(path)?;
        let t = f.floats("T", 3)?;
        Ok(Self {
            r: f.mat3("R")?,
            t: [t[0], t[1], t[2]],
        })
    }

    /// As a 4x4 transform `[R | T]`.
    pub fn to_4x4(&self) -> Mat4 {
        from_rt(&self.r, self.t)
    }

    /// Writes KITTI's format.
    pub fn write(&self, path: &Path, calib_time: &str) -> Result<()> {
        let mut s = String::new();
        let _ = writeln!(s, "calib_time: {calib_time}");
        let _ = writeln!(s, "R: {}", sci(&flat3(&self.r)));
        let _ = writeln!(s, "T: {}", sci(&self.t));
        let _ = writeln!(s, "delta_f: {}", sci(&[0.0, 0.0]));
        let _ = writeln!(s, "delta_c: {}", sci(&[0.0, 0.0]));
        write_atomic(path, s.as_bytes())
    }
}

/// KITTI odometry `sequences/NN/calib.txt`: `P0..P3` (3x4) and `Tr` (velodyne -> camera 0, 3x4).
#[derive(Debug, Clone, PartialEq)]
pub struct OdometryCalib {
    /// `P0..P3`.
    pub p: [[[f64; 4]; 3]; NUM_CAMERAS],
    /// `Tr` as 4x4.
    pub tr: Mat4,
}

impl OdometryCalib {
    /// Reads `calib.txt`.
    pub fn read(path: &Path) -> Result<Self> {
        let f = CalibFile::read(path)?;
        let mut p = [[[0.0; 4]; 3]; NUM_CAMERAS];
        for (cam, pc) in p.iter_mut().enumerate() {
            *pc = f.mat34(&format!("P{cam}"))?;
        }
        let t = f.mat34("Tr")?;
        let tr = from_row_major_3x4(&std::array::from_fn(|i| t[i / 4][i % 4]));
        Ok(Self { p, tr })
    }

    /// Writes `calib.txt` (KITTI odometry writes plain `%e` numbers without a time line).
    pub fn write(&self, path: &Path) -> Result<()> {
        let mut s = String::new();
        for cam in 0..NUM_CAMERAS {
            let _ = writeln!(s, "P{cam}: {}", sci(&self.p[cam].concat()));
        }
        let _ = writeln!(s, "Tr: {}", sci(&to_row_major_3x4(&self.tr)));
        write_atomic(path, s.as_bytes())
    }
}

fn identity3() -> Mat3 {
    Mat3::identity()
}

/// Row-major, as KITTI writes a 3x3.
fn flat3(m: &Mat3) -> [f64; 9] {
    std::array::from_fn(|i| m[(i / 3, i % 3)])
}

/// KITTI writes `%e`-style numbers; we keep 12 significant digits so round trips are exact to 1e-12.
fn sci(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x:.12e}"))
        .collect::<Vec<_>>()
        .join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> CamToCam {
        let k = |tx: f64| {
            [
                [721.5, 0.0, 609.6, tx],
                [0.0, 721.5, 172.9, 0.0],
                [0.0, 0.0, 1.0, 0.0],
            ]
        };
        CamToCam {
            s_rect: [(1242.0, 375.0); 4],
            r_rect_00: Mat3::new(0.99, 0.01, -0.01, -0.01, 0.99, 0.002, 0.01, -0.002, 0.99),
            p_rect: [k(0.0), k(-387.6), k(44.9), k(-339.5)],
        }
    }

    #[test]
    fn cam_to_cam_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("calib_cam_to_cam.txt");
        let c = sample();
        c.write(&p, "01-Jan-2000 00:00:00").unwrap();
        let back = CamToCam::read(&p).unwrap();
        for cam in 0..4 {
            for i in 0..3 {
                for j in 0..4 {
                    assert!((back.p_rect[cam][i][j] - c.p_rect[cam][i][j]).abs() < 1e-9);
                }
            }
        }
        assert_eq!(back.image_size(2), (1242, 375));
        assert!((back.r_rect_00[(0, 1)] - 0.01).abs() < 1e-12);
    }

    #[test]
    fn velo_and_odometry_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let v = VeloToCam {
            r: Mat3::new(0.0, -1.0, 0.0, 0.0, 0.0, -1.0, 1.0, 0.0, 0.0),
            t: [0.01, -0.08, -0.27],
        };
        let p = dir.path().join("calib_velo_to_cam.txt");
        v.write(&p, "x").unwrap();
        assert_eq!(VeloToCam::read(&p).unwrap(), v);
        let o = OdometryCalib {
            p: sample().p_rect,
            tr: v.to_4x4(),
        };
        let p = dir.path().join("calib.txt");
        o.write(&p).unwrap();
        let back = OdometryCalib::read(&p).unwrap();
        assert!((back.p[3][0][3] - o.p[3][0][3]).abs() < 1e-9);
        assert_eq!(back.tr, o.tr);
    }

    #[test]
    fn malformed_calibration_names_file_and_line() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("calib_cam_to_cam.txt");
        sample().write(&p, "t").unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        // Truncate P_rect_02 to 11 numbers.
        let bad: String = text
            .lines()
            .map(|l| {
                if l.starts_with("P_rect_02") {
                    l.rsplit_once(' ').unwrap().0.to_string()
                } else {
                    l.to_string()
                }
            })
            .collect::<Vec<_>>()
            .join("\n");
        // An image size past the cap (a typo that would size a 40 GB buffer) is refused.
        let huge: String = text
            .lines()
            .map(|l| {
                if l.starts_with("S_rect_02") {
                    "S_rect_02: 1.000000e+05 1.000000e+05".to_string()
                } else {
                    l.to_string()
                }
            })
            .collect::<Vec<_>>()
            .join("\n");
        std::fs::write(&p, &huge).unwrap();
        let e = CamToCam::read(&p).unwrap_err().to_string();
        assert!(
            e.contains("calib_cam_to_cam.txt") && e.contains("S_rect_02 must be an image size"),
            "{e}"
        );
        std::fs::write(&p, &bad).unwrap();
        let line = bad
            .lines()
            .position(|l| l.starts_with("P_rect_02"))
            .unwrap()
            + 1;
        let err = CamToCam::read(&p).unwrap_err().to_string();
        assert!(
            err.contains(&format!("calib_cam_to_cam.txt:{line}")),
            "{err}"
        );
        assert!(err.contains("needs 12 numbers, found 11"), "{err}");
        // Non-numeric value.
        std::fs::write(&p, text.replace("R_rect_00: ", "R_rect_00: abc ")).unwrap();
        assert!(
            CamToCam::read(&p)
                .unwrap_err()
                .to_string()
                .contains("non-numeric")
        );
        // A line without a colon, and a missing key.
        std::fs::write(&p, "garbage line\n").unwrap();
        assert!(CamToCam::read(&p).unwrap_err().to_string().contains(":1:"));
        std::fs::write(&p, "calib_time: 1:2\n").unwrap();
        assert!(
            CamToCam::read(&p)
                .unwrap_err()
                .to_string()
                .contains("missing key `S_rect_00`")
        );
    }
}
