//! Split files: Monodepth2's `<date>/<drive> <frame> <l|r>` lines and BaseBoostDepth's five-column
//! baseline lines `<date>/<drive> <frame> <l|r> kt <b>` (b = per-frame baseline in pose-net units,
//! stereo baseline = 0.1).

use std::fmt;
use std::path::Path;

use crate::error::{DataError, Result, read_text, write_atomic};

/// Which camera of the stereo rig a split line refers to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Side {
    /// Left colour camera, `image_02`.
    Left,
    /// Right colour camera, `image_03`.
    Right,
}

impl Side {
    /// KITTI camera index (2 or 3).
    pub fn camera(self) -> usize {
        match self {
            Side::Left => 2,
            Side::Right => 3,
        }
    }

    /// The other camera (the stereo partner).
    pub fn other(self) -> Self {
        match self {
            Side::Left => Side::Right,
            Side::Right => Side::Left,
        }
    }

    /// Split-file letter.
    pub fn letter(self) -> char {
        match self {
            Side::Left => 'l',
            Side::Right => 'r',
        }
    }

    /// MD2 stereo sign (`l` → −1, `r` → +1).
    pub fn sign(self) -> f32 {
        match self {
            Side::Left => -1.0,
            Side::Right => 1.0,
        }
    }
}

/// Tag of BaseBoostDepth's fourth column (dataset name, always `kt` for KITTI).
pub const BASELINE_TAG: &str = "kt";

/// One line of a split file.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SplitLine {
    /// `<date>/<date>_drive_<id>_sync`.
    pub folder: String,
    /// Frame index.
    pub frame: u32,
    /// Camera side.
    pub side: Side,
    /// Per-frame baseline `b` of the five-column format, if present (f64 end to end: the
    /// curriculum compares `k·b` with τ exactly).
    pub baseline: Option<f64>,
}

impl fmt::Display for SplitLine {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // MD2's eigen_zhou split writes frame indices without padding.
        write!(f, "{} {} {}", self.folder, self.frame, self.side.letter())?;
        if let Some(b) = self.baseline {
            write!(f, " {BASELINE_TAG} {b}")?;
        }
        Ok(())
    }
}

/// Largest per-frame baseline a split may give: 1000 units is 5.4 km between frames.
pub const MAX_BASELINE: f64 = 1000.0;

/// Parses one split line (`path` and 1-based `line_no` for errors).
pub fn parse_line(path: &Path, line_no: usize, line: &str) -> Result<SplitLine> {
    let fields: Vec<&str> = line.split_whitespace().collect();
    let err = |msg: String| DataError::parse_line(path, line_no, msg);
    if fields.len() < 3 {
        return Err(err(format!(
            "expected `<folder> <frame> <l|r>` (3 or 5 fields), found {} in {line:?}",
            fields.len()
        )));
    }
    if fields.len() != 3 && fields.len() != 5 {
        return Err(err(format!(
            "expected 3 or 5 fields, found {} in {line:?}",
            fields.len()
        )));
    }
    // The folder is joined onto the data root: it must stay inside it.
    let folder = Path::new(fields[0]);
    let inside = folder
        .components()
        .all(|c| matches!(c, std::path::Component::Normal(_)));
    if !inside {
        return Err(err(format!(
            "folder {:?} must be a relative path inside the data root (no `..`, no leading `/`)",
            fields[0]
        )));
    }
    let frame = fields[1].parse::<u32>().map_err(|_| {
        err(format!(
            "frame index {:?} is not a non-negative integer",
            fields[1]
        ))
    })?;
    let side = match fields[2] {
        "l" => Side::Left,
        "r" => Side::Right,
        other => return Err(err(format!("unknown side {other:?} (expected `l` or `r`)"))),
    };
    let baseline = if fields.len() == 5 {
        if fields[3] != BASELINE_TAG {
            return Err(err(format!(
                "fourth field must be `{BASELINE_TAG}`, found {:?}",
                fields[3]
            )));
        }
        // 0 is a stationary camera (the curriculum then allows every offset); above
        // MAX_BASELINE no real sequence goes (0.1 is KITTI's 0.54 m stereo baseline).
        let b = fields[4]
            .parse::<f64>()
            .ok()
            .filter(|b| b.is_finite() && (0.0..=MAX_BASELINE).contains(b));
        Some(b.ok_or_else(|| {
            err(format!(
                "baseline {:?} is not a number in [0, {MAX_BASELINE}]",
                fields[4]
            ))
        })?)
    } else {
        None
    };
    Ok(SplitLine {
        folder: fields[0].to_string(),
        frame,
        side,
        baseline,
    })
}

/// Reads a split file; blank lines are skipped.
pub fn read_split(path: &Path) -> Result<Vec<SplitLine>> {
    let text = read_text(path)?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| parse_line(path, i + 1, l))
        .collect()
}

/// Writes a split file, one line per entry.
pub fn write_split(path: &Path, lines: &[SplitLine]) -> Result<()> {
    let mut s = String::new();
    for l in lines {
        s.push_str(&l.to_string());
        s.push('\n');
    }
    write_atomic(path, s.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_both_formats() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("train_files.txt");
        let lines = vec![
            SplitLine {
                folder: "2011_09_26/2011_09_26_drive_0001_sync".into(),
                frame: 12,
                side: Side::Left,
                baseline: None,
            },
            SplitLine {
                folder: "2011_09_26/2011_09_26_drive_0001_sync".into(),
                frame: 0,
                side: Side::Right,
                baseline: Some(0.1725),
            },
        ];
        write_split(&p, &lines).unwrap();
        assert_eq!(read_split(&p).unwrap(), lines);
        let parsed =
            parse_line(&p, 1, "2011_09_26/2011_09_26_drive_0002_sync 0000000069 l").unwrap();
        assert_eq!(parsed.frame, 69);
    }

    #[test]
    fn bad_lines_name_file_and_line() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad_files.txt");
        std::fs::write(&p, "a/b 1 l\na/b 2\n").unwrap();
        let e = read_split(&p).unwrap_err().to_string();
        assert!(
            e.contains("bad_files.txt:2") && e.contains("found 2"),
            "{e}"
        );
        std::fs::write(&p, "a/b 1 x\n").unwrap();
        let e = read_split(&p).unwrap_err().to_string();
        assert!(
            e.contains("bad_files.txt:1") && e.contains("unknown side"),
            "{e}"
        );
        for bad in ["nan", "1e30", "-0.1", "inf"] {
            std::fs::write(&p, format!("a/b 1 l kt {bad}\n")).unwrap();
            let e = read_split(&p).unwrap_err().to_string();
            assert!(
                e.contains("baseline") && e.contains("bad_files.txt:1"),
                "{bad}: {e}"
            );
        }
        // f64 end to end: a value f32 cannot hold survives exactly.
        std::fs::write(&p, "a/b 1 l kt 0.1000000000000001\n").unwrap();
        assert_eq!(
            read_split(&p).unwrap()[0].baseline,
            Some(0.1000000000000001)
        );
        for bad in ["../x/y", "/abs/drive", "a/../../b", "./a"] {
            std::fs::write(&p, format!("{bad} 1 l\n")).unwrap();
            let e = read_split(&p).unwrap_err().to_string();
            assert!(
                e.contains("inside the data root") && e.contains("bad_files.txt:1"),
                "{bad}: {e}"
            );
        }
        std::fs::write(&p, "a/b -3 l\n").unwrap();
        assert!(
            read_split(&p)
                .unwrap_err()
                .to_string()
                .contains("frame index")
        );
    }
}
