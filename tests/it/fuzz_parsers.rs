//! Mutation fuzzing of every text and binary reader the project has (calibration, split, poses,
//! npy, npz with pickled object arrays, safetensors ground truth, velodyne, improved-GT PNG, SYNS
//! split, training config): each reader gets valid files from a tiny synthetic world (the npz
//! from a numpy-made fixture), mutated (bit flips, cuts, repeats, random bytes, numbers swapped
//! for NaN / inf / 0 / -1 / huge values, length fields set to extremes, zip members' declared
//! sizes set to lies such as a zip bomb's gigabytes), written to disk and
//! read back through the real entry point. None may panic, and every error must name the file it
//! is about.
//!
//! `cargo test` runs `DEFAULT_INPUTS` inputs per reader; `BASEBOOST_FUZZ_INPUTS=N` sets N per
//! reader (`cargo xtask fuzz` runs the benchmark-sized run in release). A failing input is kept
//! under the target's temporary folder and named in the failure.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

use data::synth::{SynthConfig, ensure_dataset};

/// Inputs per reader in `cargo test`.
const DEFAULT_INPUTS: usize = 300;

/// Values a number in a text file is replaced with.
const EDGE_NUMBERS: [&str; 14] = [
    "nan",
    "NaN",
    "inf",
    "-inf",
    "0",
    "-0",
    "-1",
    "1e30",
    "-1e30",
    "1e-45",
    "100000",
    "99999999999999999999999",
    "18446744073709551615",
    "",
];

/// SplitMix64: deterministic, so a failure reproduces from its index.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next() % n as u64) as usize
        }
    }
}

/// Byte ranges of the decimal numbers in `b` (an ASCII scan; binary parts give few).
fn number_spans(b: &[u8]) -> Vec<(usize, usize)> {
    let mut spans = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let starts =
            b[i].is_ascii_digit() || (b[i] == b'-' && b.get(i + 1).is_some_and(u8::is_ascii_digit));
        if starts {
            let s = i;
            i += 1;
            while i < b.len()
                && (b[i].is_ascii_digit() || matches!(b[i], b'.' | b'e' | b'E' | b'-' | b'+'))
            {
                i += 1;
            }
            spans.push((s, i));
        } else {
            i += 1;
        }
    }
    spans
}

/// One mutation (sometimes several) of `seed`.
fn mutate(seed: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut b = seed.to_vec();
    let rounds = 1 + rng.below(3);
    for _ in 0..rounds {
        let n = b.len();
        match rng.below(10) {
            0 if n > 0 => {
                let i = rng.below(n);
                b[i] ^= 1 << rng.below(8);
            }
            1 => b.truncate(rng.below(n + 1)),
            2 if n > 0 => {
                let s = rng.below(n);
                let e = (s + 1 + rng.below(64)).min(n);
                b.drain(s..e);
            }
            3 if n > 0 => {
                let s = rng.below(n);
                let e = (s + 1 + rng.below(64)).min(n);
                let piece = b[s..e].to_vec();
                let at = rng.below(b.len() + 1);
                b.splice(at..at, piece);
            }
            4 => {
                let at = rng.below(n + 1);
                let junk: Vec<u8> = (0..1 + rng.below(16)).map(|_| rng.next() as u8).collect();
                b.splice(at..at, junk);
            }
            5..=7 => {
                let spans = number_spans(&b);
                if !spans.is_empty() {
                    let (s, e) = spans[rng.below(spans.len())];
                    let v = EDGE_NUMBERS[rng.below(EDGE_NUMBERS.len())];
                    b.splice(s..e, v.bytes());
                }
            }
            8 if n >= 30 && rng.below(2) == 0 && zip_entries(&b).next().is_some() => {
                // A zip member that lies about its sizes (a zip bomb declares gigabytes): the
                // compressed or uncompressed size of a local header or central directory entry.
                let entries: Vec<(usize, usize)> = zip_entries(&b).collect();
                let (at, offset) = entries[rng.below(entries.len())];
                let field = at + offset + 4 * rng.below(2);
                if field + 4 <= n {
                    let v: u32 = [u32::MAX, 0xFFFF_FFF0, 1 << 31, 0, 1][rng.below(5)];
                    b[field..field + 4].copy_from_slice(&v.to_le_bytes());
                }
            }
            8 if n >= 8 => {
                // A length or size field set to an extreme (npy / safetensors headers).
                let at = rng.below(n.min(128).saturating_sub(7).max(1));
                let v: u64 = [u64::MAX, 1 << 40, 1 << 31, 0, 7][rng.below(5)];
                b[at..at + 8].copy_from_slice(&v.to_le_bytes());
            }
            _ => {
                if rng.below(20) == 0 {
                    b = (0..rng.below(256)).map(|_| rng.next() as u8).collect();
                }
            }
        }
    }
    b
}

/// Where the size fields of each zip header in `b` start: `(header offset, offset of its
/// compressed size)`, 18 in a local header and 20 in a central directory entry (the
/// uncompressed size follows 4 bytes later).
fn zip_entries(b: &[u8]) -> impl Iterator<Item = (usize, usize)> + '_ {
    b.windows(4).enumerate().filter_map(|(i, w)| match w {
        b"PK\x03\x04" => Some((i, 18)),
        b"PK\x01\x02" => Some((i, 20)),
        _ => None,
    })
}

/// A reader under test: its name, a valid file, and the call (Ok, or the error's text).
struct Target {
    name: &'static str,
    seed_file: PathBuf,
    read: fn(&Path) -> Result<(), String>,
}

fn targets(world: &Path) -> Vec<Target> {
    let drive = world.join("kitti/2000_01_01");
    let first_frame = |sub: &str, ext: &str| -> PathBuf {
        let dir = drive.join("2000_01_01_drive_0001_sync").join(sub);
        let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
            .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
            .map(|e| e.expect("entry").path())
            .filter(|p| p.extension().is_some_and(|x| x == ext))
            .collect();
        files.sort();
        files.swap_remove(0)
    };
    let syns_depth = {
        let dir = world.join("syns_bbd/syns-scene-1");
        std::fs::read_dir(&dir)
            .expect("syns scene")
            .map(|e| e.expect("entry").path())
            .find(|p| p.extension().is_some_and(|x| x == "npy"))
            .expect("a depth .npy")
    };
    // The project's own GT file, exported from the world's test split.
    let split = world.join("splits/synth/test_files.txt");
    let gt_file = world.join("gt.safetensors");
    if !gt_file.exists() {
        let gt = data::gt_export::collect_gt(
            &world.join("kitti"),
            &split,
            data::gt_export::GtSource::Improved,
        )
        .expect("ground truth");
        data::gt_export::write_gt(&gt_file, &split, &gt).expect("gt written");
    }
    let config = world.join("default.toml");
    std::fs::write(&config, include_str!("../../configs/default.toml")).expect("config copy");
    vec![
        Target {
            name: "calib_cam_to_cam",
            seed_file: drive.join("calib_cam_to_cam.txt"),
            read: |p| {
                data::calib::CamToCam::read(p)
                    .map(drop)
                    .map_err(|e| e.to_string())
            },
        },
        Target {
            name: "calib_velo_to_cam",
            seed_file: drive.join("calib_velo_to_cam.txt"),
            read: |p| {
                data::calib::VeloToCam::read(p)
                    .map(drop)
                    .map_err(|e| e.to_string())
            },
        },
        Target {
            name: "odometry_calib",
            seed_file: world.join("odometry/sequences/09/calib.txt"),
            read: |p| {
                data::calib::OdometryCalib::read(p)
                    .map(drop)
                    .map_err(|e| e.to_string())
            },
        },
        Target {
            name: "split_with_baselines",
            seed_file: world.join("splits/synth/train_files_baselines.txt"),
            read: |p| {
                data::split::read_split(p)
                    .map(drop)
                    .map_err(|e| e.to_string())
            },
        },
        Target {
            name: "poses",
            seed_file: world.join("odometry/poses/09.txt"),
            read: |p| {
                data::poses::read_poses(p)
                    .map(drop)
                    .map_err(|e| e.to_string())
            },
        },
        Target {
            name: "npy",
            seed_file: syns_depth,
            read: |p| data::npy::read(p).map(drop).map_err(|e| e.to_string()),
        },
        Target {
            // Stored (not deflated) object arrays of every pickle protocol, made by numpy: the
            // mutations reach the pickle reader (the zip CRC is checked after it has read).
            name: "npz_pickle",
            seed_file: PathBuf::from(concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/tests/fixtures/npz/pickle_protocols.npz"
            )),
            read: |p| data::npy::read_npz(p).map(drop).map_err(|e| e.to_string()),
        },
        Target {
            name: "gt_safetensors",
            seed_file: gt_file,
            read: |p| {
                data::gt_export::read_gt(p)
                    .map(drop)
                    .map_err(|e| e.to_string())
            },
        },
        Target {
            name: "velodyne",
            seed_file: first_frame("velodyne_points/data", "bin"),
            read: |p| {
                data::velodyne::read_velodyne(p)
                    .map(drop)
                    .map_err(|e| e.to_string())
            },
        },
        Target {
            name: "improved_gt_png",
            seed_file: first_frame("proj_depth/groundtruth/image_02", "png"),
            read: |p| {
                data::velodyne::read_depth_png(p)
                    .map(drop)
                    .map_err(|e| e.to_string())
            },
        },
        Target {
            name: "syns_split",
            seed_file: world.join("syns_bbd/splits/test_files.txt"),
            read: |p| {
                data::syns::read_syns_split(p)
                    .map(drop)
                    .map_err(|e| e.to_string())
            },
        },
        Target {
            name: "train_config",
            seed_file: config,
            read: |p| {
                train::TrainConfig::load(p)
                    .and_then(|c| c.validate().map(|()| c))
                    .map(drop)
                    .map_err(|e| e.to_string())
            },
        },
    ]
}

fn inputs_per_reader() -> usize {
    std::env::var("BASEBOOST_FUZZ_INPUTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(DEFAULT_INPUTS)
}

#[test]
fn no_reader_panics_and_every_error_names_its_file() {
    let tmp = Path::new(env!("CARGO_TARGET_TMPDIR")).join("fuzz_parsers");
    let world = tmp.join("world");
    ensure_dataset(&world, &SynthConfig::tiny(5)).expect("tiny world");
    let n = inputs_per_reader();
    let mut report = Vec::new();
    let mut failures = Vec::new();
    for t in targets(&world) {
        let seed = std::fs::read(&t.seed_file)
            .unwrap_or_else(|e| panic!("{}: {e}", t.seed_file.display()));
        assert!(
            (t.read)(&t.seed_file).is_ok(),
            "{}: the valid file must read",
            t.name
        );
        // Same extension as the real file (some readers dispatch on it).
        let ext = t
            .seed_file
            .extension()
            .map(|e| e.to_string_lossy().into_owned());
        let file = tmp.join(match &ext {
            Some(e) => format!("input_{}.{e}", t.name),
            None => format!("input_{}", t.name),
        });
        let file_name = file
            .file_name()
            .expect("name")
            .to_string_lossy()
            .into_owned();
        // A stream per reader (FNV-1a of its name).
        let mut rng = Rng(t.name.bytes().fold(0xCBF2_9CE4_8422_2325, |h, c| {
            (h ^ u64::from(c)).wrapping_mul(0x100_0000_01B3)
        }));
        let (mut ok, mut err) = (0usize, 0usize);
        for i in 0..n {
            let input = mutate(&seed, &mut rng);
            std::fs::write(&file, &input).expect("write input");
            match catch_unwind(AssertUnwindSafe(|| (t.read)(&file))) {
                Ok(Ok(())) => ok += 1,
                Ok(Err(msg)) => {
                    err += 1;
                    if !msg.contains(&file_name) {
                        failures.push(keep(
                            &tmp,
                            t.name,
                            i,
                            &input,
                            &format!("error without the file name: {msg}"),
                        ));
                    }
                }
                Err(_) => failures.push(keep(&tmp, t.name, i, &input, "panicked")),
            }
            if failures.len() > 20 {
                break;
            }
        }
        report.push(format!("{}: {n} inputs, {ok} read, {err} refused", t.name));
    }
    println!("{}", report.join("\n"));
    assert!(
        failures.is_empty(),
        "{} failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

/// Saves a failing input for reproduction and describes it.
fn keep(dir: &Path, name: &str, i: usize, input: &[u8], what: &str) -> String {
    let path = dir.join(format!("failure_{name}_{i}"));
    let _ = std::fs::write(&path, input);
    format!("{name} #{i} ({}): {what}", path.display())
}
