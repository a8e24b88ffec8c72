//! Per-frame baselines `b` (paper §3.2 "Curriculum-learning-inspired Optimization Strategy"; docs/reference.md §1.3).
//!
//! `b` is the L2 norm of the translation a pre-trained pose network (Monodepth2's) predicts between a
//! frame and the next one, per camera side. The baseline to a source `k` frames away is taken as
//! `G(t, t+k) = k·b` (constant velocity); the stereo pair is `G(t, s) = 0.1` units (≈ 0.54 m on KITTI).
//!
//! BaseBoostDepth ships `b` as a fifth column of the training split:
//! `<date>/<drive> <frame> <l|r> kt <b>` (39,810 lines for eigen_zhou). The official code never released
//! the step that makes it; [`baseline_pairs`] + [`Baselines::from_translations`] are that step as pure
//! logic (the `baseboost baselines` command runs the pose net on the planned pairs).

use std::collections::HashMap;
use std::fmt;
use std::path::Path;

use crate::error::{BaselineProblem, CurriculumError, Result};

/// The stereo baseline in the pose network's units (docs/reference.md §1.3, MD2 `stereo_T`): 0.1 ≈ 0.54 m on KITTI.
pub const STEREO_BASELINE_UNITS: f64 = 0.1;

/// Number of columns of a baseline split line.
const COLUMNS: usize = 5;

/// Camera side of a KITTI-style stereo rig (`l` = image_02, `r` = image_03).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Side {
    /// Left camera (`l`, image_02).
    Left,
    /// Right camera (`r`, image_03).
    Right,
}

impl Side {
    /// The split-file letter (`l` or `r`).
    pub fn letter(self) -> char {
        match self {
            Side::Left => 'l',
            Side::Right => 'r',
        }
    }

    /// Parses the split-file letter.
    pub fn from_letter(s: &str) -> Option<Self> {
        match s {
            "l" => Some(Side::Left),
            "r" => Some(Side::Right),
            _ => None,
        }
    }
}

impl fmt::Display for Side {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.letter())
    }
}

/// One image of a split: `<folder> <frame> <side>`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct FrameKey {
    /// `<date>/<drive>` folder, e.g. `2011_09_26/2011_09_26_drive_0001_sync`.
    pub folder: String,
    /// Frame index within the drive.
    pub frame: u32,
    /// Camera side.
    pub side: Side,
}

impl fmt::Display for FrameKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} {} {}", self.folder, self.frame, self.side)
    }
}

/// One line of a baseline split file.
#[derive(Debug, Clone, PartialEq)]
pub struct BaselineEntry {
    /// The image.
    pub key: FrameKey,
    /// Dataset tag of the fourth column (`kt` for KITTI).
    pub dataset: String,
    /// Baseline `b` to the next frame, in pose-network units (stereo = 0.1).
    pub baseline: f64,
}

/// A baseline split file: entries in file order plus a lookup by image.
#[derive(Debug, Clone, Default)]
pub struct Baselines {
    entries: Vec<BaselineEntry>,
    index: HashMap<FrameKey, usize>,
}

impl Baselines {
    /// Reads a five-column split file `<date>/<drive> <frame> <l|r> <dataset> <b>`.
    /// Blank lines are skipped; every other problem is an error naming the file and line.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| CurriculumError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parses split text; `origin` names the file in errors.
    pub fn parse(text: &str, origin: &Path) -> Result<Self> {
        let mut out = Baselines::default();
        let mut first_line: HashMap<FrameKey, usize> = HashMap::new();
        for (i, line) in text.lines().enumerate() {
            let line_no = i + 1;
            if line.trim().is_empty() {
                continue;
            }
            let err = |problem| CurriculumError::Baseline {
                path: origin.to_path_buf(),
                line: line_no,
                problem,
            };
            let cols: Vec<&str> = line.split_whitespace().collect();
            if cols.len() != COLUMNS {
                return Err(err(BaselineProblem::ColumnCount(cols.len())));
            }
            let frame: u32 = cols[1]
                .parse()
                .map_err(|_| err(BaselineProblem::Frame(cols[1].to_string())))?;
            let side = Side::from_letter(cols[2])
                .ok_or_else(|| err(BaselineProblem::Side(cols[2].to_string())))?;
            let baseline: f64 = cols[4]
                .parse()
                .ok()
                .filter(|b: &f64| b.is_finite() && *b >= 0.0)
                .ok_or_else(|| err(BaselineProblem::Baseline(cols[4].to_string())))?;
            let key = FrameKey {
                folder: cols[0].to_string(),
                frame,
                side,
            };
            if let Some(&first) = first_line.get(&key) {
                return Err(err(BaselineProblem::Duplicate { first_line: first }));
            }
            first_line.insert(key.clone(), line_no);
            out.push(BaselineEntry {
                key,
                dataset: cols[3].to_string(),
                baseline,
            });
        }
        Ok(out)
    }

    fn push(&mut self, entry: BaselineEntry) {
        self.index.insert(entry.key.clone(), self.entries.len());
        self.entries.push(entry);
    }

    /// The baseline of one image, if listed.
    pub fn get(&self, key: &FrameKey) -> Option<f64> {
        self.index.get(key).map(|&i| self.entries[i].baseline)
    }

    /// All entries in file order.
    pub fn entries(&self) -> &[BaselineEntry] {
        &self.entries
    }

    /// Number of entries.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether there are no entries.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The split text (one line per entry, file order). `b` is written in Rust's shortest
    /// round-trip form, so [`Baselines::parse`] gives back the same values bit for bit.
    pub fn to_split_text(&self) -> String {
        let mut s = String::new();
        for e in &self.entries {
            s.push_str(&format!("{} {} {}\n", e.key, e.dataset, e.baseline));
        }
        s
    }

    /// Writes the split file atomically (temp file + rename); refuses to replace an existing file.
    pub fn write_new(&self, path: &Path) -> Result<()> {
        if path.exists() {
            return Err(CurriculumError::WouldOverwrite {
                path: path.to_path_buf(),
            });
        }
        let io = |source| CurriculumError::Io {
            path: path.to_path_buf(),
            source,
        };
        let tmp = path.with_extension("tmp-baselines");
        std::fs::write(&tmp, self.to_split_text()).map_err(io)?;
        std::fs::rename(&tmp, path).map_err(io)
    }

    /// Builds the table from generated translations: `b = |t|` for each planned pair
    /// (`translations[i]` is the pose-net translation for `pairs[i]`, either direction).
    pub fn from_translations(
        pairs: &[BaselinePair],
        translations: &[[f64; 3]],
        dataset: &str,
    ) -> Result<Self> {
        if pairs.len() != translations.len() {
            return Err(CurriculumError::TranslationCount {
                pairs: pairs.len(),
                translations: translations.len(),
            });
        }
        let mut out = Baselines::default();
        for (pair, t) in pairs.iter().zip(translations) {
            out.push(BaselineEntry {
                key: pair.key.clone(),
                dataset: dataset.to_string(),
                baseline: baseline_from_translation(*t),
            });
        }
        Ok(out)
    }
}

/// `b = ‖t‖₂`: the baseline of one frame step from the pose network's translation.
/// The norm is the same for a pose and its inverse (`‖−Rᵀt‖ = ‖t‖`), so either direction may be used.
pub fn baseline_from_translation(t: [f64; 3]) -> f64 {
    (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt()
}

/// A metric translation (metres, e.g. ground-truth poses of the synthetic world) in pose-network
/// units, where the stereo baseline is [`STEREO_BASELINE_UNITS`]: `b = ‖t‖ · 0.1 / stereo_baseline_m`.
pub fn metric_to_baseline_units(t_metres: [f64; 3], stereo_baseline_metres: f64) -> f64 {
    baseline_from_translation(t_metres) * STEREO_BASELINE_UNITS / stereo_baseline_metres
}

/// The image pair whose pose gives one image's baseline: the pose net is fed `(earlier, later)` of
/// the same side, in temporal order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BaselinePair {
    /// The image whose baseline this is.
    pub key: FrameKey,
    /// Earlier frame index of the pose-net input.
    pub earlier: u32,
    /// Later frame index of the pose-net input.
    pub later: u32,
}

/// Plans the pose-net pairs for baseline generation: frame → next frame (same side) when the next
/// frame exists, else previous → frame (the last frame of a drive; constant velocity); a frame with
/// neither is an error.
pub fn baseline_pairs(
    keys: &[FrameKey],
    has_frame: impl Fn(&FrameKey) -> bool,
) -> Result<Vec<BaselinePair>> {
    keys.iter()
        .map(|key| {
            let neighbour = |frame: u32| FrameKey {
                frame,
                ..key.clone()
            };
            let next = key
                .frame
                .checked_add(1)
                .filter(|&f| has_frame(&neighbour(f)));
            let prev = key
                .frame
                .checked_sub(1)
                .filter(|&f| has_frame(&neighbour(f)));
            match (next, prev) {
                (Some(n), _) => Ok(BaselinePair {
                    key: key.clone(),
                    earlier: key.frame,
                    later: n,
                }),
                (None, Some(p)) => Ok(BaselinePair {
                    key: key.clone(),
                    earlier: p,
                    later: key.frame,
                }),
                (None, None) => Err(CurriculumError::LoneFrame {
                    folder: key.folder.clone(),
                    frame: key.frame,
                    side: key.side.letter(),
                }),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn origin() -> PathBuf {
        PathBuf::from("splits/train_files_baselines.txt")
    }

    #[test]
    fn parses_the_official_format() {
        let text = "2011_09_26/2011_09_26_drive_0022_sync 473 r kt 0.1672\n\
                    \n\
                    2011_09_29/2011_09_29_drive_0026_sync 1 l kt 0.0013\n";
        let b = Baselines::parse(text, &origin()).unwrap();
        assert_eq!(b.len(), 2);
        let key = FrameKey {
            folder: "2011_09_26/2011_09_26_drive_0022_sync".into(),
            frame: 473,
            side: Side::Right,
        };
        assert_eq!(b.get(&key), Some(0.1672));
        assert_eq!(b.entries()[1].dataset, "kt");
        assert_eq!(b.entries()[1].baseline, 0.0013);
        assert_eq!(
            b.get(&FrameKey {
                side: Side::Left,
                ..key
            }),
            None
        );
    }

    fn problem(text: &str) -> (usize, BaselineProblem) {
        match Baselines::parse(text, &origin()) {
            Err(CurriculumError::Baseline {
                path,
                line,
                problem,
            }) => {
                assert_eq!(path, origin());
                (line, problem)
            }
            other => panic!("expected a baseline error, got {other:?}"),
        }
    }

    #[test]
    fn malformed_lines_name_file_and_line() {
        let ok = "a/b 1 l kt 0.2\n";
        assert_eq!(
            problem(&format!("{ok}a/b 2 l 0.2\n")),
            (2, BaselineProblem::ColumnCount(4))
        );
        assert_eq!(
            problem(&format!("{ok}a/b 2 l kt 0.2\na/b -3 l kt 0.2\n")),
            (3, BaselineProblem::Frame("-3".into()))
        );
        assert_eq!(
            problem("a/b 1 x kt 0.2\n"),
            (1, BaselineProblem::Side("x".into()))
        );
        assert_eq!(
            problem("a/b 1 l kt nan\n"),
            (1, BaselineProblem::Baseline("nan".into()))
        );
        assert_eq!(
            problem("a/b 1 l kt -0.1\n"),
            (1, BaselineProblem::Baseline("-0.1".into()))
        );
        assert_eq!(
            problem("a/b 1 l kt inf\n"),
            (1, BaselineProblem::Baseline("inf".into()))
        );
        assert_eq!(
            problem(&format!("{ok}a/b 1 r kt 0.2\n{ok}")),
            (3, BaselineProblem::Duplicate { first_line: 1 })
        );
        let msg = Baselines::parse("a/b 1 q kt 0.2", &origin())
            .unwrap_err()
            .to_string();
        assert!(
            msg.starts_with("splits/train_files_baselines.txt:1:"),
            "{msg}"
        );
    }

    #[test]
    fn missing_file_is_an_io_error_naming_it() {
        let err = Baselines::read(Path::new("/nonexistent/baselines.txt")).unwrap_err();
        assert!(matches!(err, CurriculumError::Io { .. }));
        assert!(err.to_string().contains("/nonexistent/baselines.txt"));
    }

    #[test]
    fn baseline_is_translation_norm_in_either_direction() {
        // 3-4-12 → 13.
        assert_eq!(baseline_from_translation([3.0, 4.0, 12.0]), 13.0);
        // Inverse pose translation −Rᵀt has the same norm: rotate by 90° about y.
        let t = [0.1, -0.02, 0.9];
        let inv = [t[2], 0.02, -t[0]];
        assert!((baseline_from_translation(t) - baseline_from_translation(inv)).abs() < 1e-15);
        // 0.93 m/frame on KITTI with a 0.54 m stereo rig ≈ 0.17 units (docs/reference.md §1.3).
        let b = metric_to_baseline_units([0.0, 0.0, 0.93], 0.54);
        assert!((b - 0.1722).abs() < 1e-4, "{b}");
    }

    #[test]
    fn pairs_use_next_frame_else_previous() {
        let key = |frame, side| FrameKey {
            folder: "d".into(),
            frame,
            side,
        };
        // Drive with frames 0..=4 on the left, only frame 7 on the right.
        let has = |k: &FrameKey| match k.side {
            Side::Left => k.frame <= 4,
            Side::Right => k.frame == 7,
        };
        let pairs = baseline_pairs(&[key(0, Side::Left), key(4, Side::Left)], has).unwrap();
        assert_eq!((pairs[0].earlier, pairs[0].later), (0, 1));
        assert_eq!((pairs[1].earlier, pairs[1].later), (3, 4));
        let err = baseline_pairs(&[key(7, Side::Right)], has).unwrap_err();
        assert!(
            matches!(
                err,
                CurriculumError::LoneFrame {
                    frame: 7,
                    side: 'r',
                    ..
                }
            ),
            "{err}"
        );
    }

    #[test]
    fn generated_table_round_trips_through_text() {
        let keys: Vec<FrameKey> = (0..3)
            .flat_map(|f| {
                [Side::Left, Side::Right].map(|side| FrameKey {
                    folder: "2011_09_26/2011_09_26_drive_0001_sync".into(),
                    frame: f,
                    side,
                })
            })
            .collect();
        let pairs = baseline_pairs(&keys, |k| k.frame < 3).unwrap();
        let t: Vec<[f64; 3]> = (0..pairs.len())
            .map(|i| [0.001 * i as f64, -0.003, 0.1 + 0.0137 * i as f64])
            .collect();
        let table = Baselines::from_translations(&pairs, &t, "kt").unwrap();
        let back = Baselines::parse(&table.to_split_text(), &origin()).unwrap();
        assert_eq!(back.entries(), table.entries());
        assert_eq!(table.entries()[5].baseline, baseline_from_translation(t[5]));
        assert!(matches!(
            Baselines::from_translations(&pairs, &t[..2], "kt"),
            Err(CurriculumError::TranslationCount {
                pairs: 6,
                translations: 2
            })
        ));
    }

    #[test]
    fn write_new_never_overwrites() {
        let dir =
            std::env::temp_dir().join(format!("bb-curriculum-baselines-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("b.txt");
        let _ = std::fs::remove_file(&path);
        let table = Baselines::parse("a/b 1 l kt 0.25\n", &origin()).unwrap();
        table.write_new(&path).unwrap();
        assert_eq!(Baselines::read(&path).unwrap().entries(), table.entries());
        assert!(matches!(
            table.write_new(&path),
            Err(CurriculumError::WouldOverwrite { .. })
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
