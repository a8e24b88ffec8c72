//! Timing of the SYNS metrics on one full-size (376x1242) image, in Rust and, when a Python with
//! numpy/scipy/OpenCV/scikit-image is at hand, with the reference recipe in the same run.
//!
//! Used by `examples/bench_syns.rs` and the CLI's `bench eval` command. A benchmark, not a test:
//! it measures speed only.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use crate::depth_map::DepthMap;
use crate::intrinsics::{SYNS_HEIGHT, SYNS_WIDTH};
use crate::syns::{SynsImageResult, SynsProtocol, evaluate_syns_image};

/// Network output size of the benchmark's prediction (640x192, as BaseBoostDepth).
pub const PRED_SIZE: (usize, usize) = (640, 192);

/// A synthetic SYNS-like scene: metric GT at 376x1242 and a noisy, mis-scaled disparity at 192x640.
#[derive(Debug, Clone)]
pub struct SynsScene {
    /// Ground-truth depth (m), 0 = invalid (sky).
    pub gt: DepthMap,
    /// Predicted disparity at [`PRED_SIZE`].
    pub pred_disp: DepthMap,
}

struct Lcg(u64);

impl Lcg {
    fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Approximately standard normal (Irwin–Hall, 4 uniforms).
    fn normal(&mut self) -> f64 {
        ((0..4).map(|_| self.uniform()).sum::<f64>() - 2.0) * 3f64.sqrt()
    }
}

fn scene_depth(u: f64, v: f64, w: f64, h: f64) -> f32 {
    let horizon = 0.42 * h;
    // Boxes in front (cars, posts).
    if (0.55 * h..0.8 * h).contains(&v) && (0.2 * w..0.32 * w).contains(&u) {
        return 9.0;
    }
    if (0.5 * h..0.85 * h).contains(&v) && (0.7 * w..0.74 * w).contains(&u) {
        return 6.5;
    }
    if v > horizon + 2.0 {
        // Ground plane seen from 1.6 m.
        return (1.6 * 832.19 * (h / SYNS_HEIGHT as f64) / (v - horizon)).min(120.0) as f32;
    }
    // Facades and trees above the horizon; sky (invalid) at the top.
    let facade = 25.0 + 12.0 * ((u / 90.0).floor() % 3.0) + 4.0 * (u / 37.0).sin();
    if v < 0.12 * h + 20.0 * (u / 140.0).sin().abs() {
        0.0
    } else {
        facade as f32
    }
}

/// Builds the benchmark scene deterministically from `seed`.
pub fn synthetic_syns_scene(seed: u64) -> SynsScene {
    let (w, h) = (SYNS_WIDTH, SYNS_HEIGHT);
    let gt: Vec<f32> = (0..w * h)
        .map(|i| scene_depth((i % w) as f64, (i / w) as f64, w as f64, h as f64))
        .collect();
    let (pw, ph) = PRED_SIZE;
    let mut rng = Lcg(seed);
    let disp: Vec<f32> = (0..pw * ph)
        .map(|i| {
            let (u, v) = (
                (i % pw) as f64 * w as f64 / pw as f64,
                (i / pw) as f64 * h as f64 / ph as f64,
            );
            let d = f64::from(scene_depth(u, v, w as f64, h as f64));
            let d = if d > 0.0 { d } else { 100.0 };
            (1.0 / (0.35 * d * (0.1 * rng.normal()).exp())) as f32
        })
        .collect();
    SynsScene {
        gt: DepthMap {
            width: w,
            height: h,
            data: gt,
        },
        pred_disp: DepthMap {
            width: pw,
            height: ph,
            data: disp,
        },
    }
}

/// Runs [`evaluate_syns_image`] `reps` times; returns the per-run wall times (ms) and the last result.
pub fn time_rust(
    scene: &SynsScene,
    protocol: &SynsProtocol,
    reps: usize,
) -> crate::Result<(Vec<f64>, SynsImageResult)> {
    let mut times = Vec::with_capacity(reps);
    let mut last = None;
    for _ in 0..reps.max(1) {
        let t = Instant::now();
        let r = evaluate_syns_image("bench", &scene.pred_disp, &scene.gt, None, protocol, None)?;
        times.push(t.elapsed().as_secs_f64() * 1e3);
        last = Some(r);
    }
    Ok((times, last.expect("at least one repetition")))
}

/// Median of a list of timings.
pub fn median_ms(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    if s.is_empty() {
        f64::NAN
    } else {
        s[s.len() / 2]
    }
}

/// Writes a map as a little-endian float32 `.npy` file.
pub fn write_npy(path: &Path, map: &DepthMap) -> std::io::Result<()> {
    let mut header = format!(
        "{{'descr': '<f4', 'fortran_order': False, 'shape': ({}, {}), }}",
        map.height, map.width
    );
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
    bytes.extend_from_slice(header.as_bytes());
    for v in &map.data {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    std::fs::write(path, bytes)
}

/// The reference recipe (BaseBoostDepth evaluate_depth.py for one SYNS image, cKDTree for the
/// nearest neighbours instead of the CUDA Chamfer kernel), timed per repetition.
pub const PYTHON_REFERENCE: &str = r#"
import sys, time, json
import numpy as np, cv2
from scipy import ndimage
from scipy.spatial import cKDTree
gt = np.load(sys.argv[1]); disp = np.load(sys.argv[2]); reps = int(sys.argv[3])
def to_log(d): return (d > 0) * np.log(d.clip(min=1.1920928955078125e-07))
def edges(d, nan):
    d = cv2.GaussianBlur(to_log(d), (3, 3), sigmaX=1, sigmaY=1)
    dx = cv2.Sobel(src=d, ddepth=cv2.CV_64F, dx=1, dy=0, ksize=5)
    dy = cv2.Sobel(src=d, ddepth=cv2.CV_64F, dx=0, dy=1, ksize=5)
    m = np.sqrt(dx ** 2 + dy ** 2)
    return m > (np.nanmean(m) if nan else m.mean())
def one():
    h, w = gt.shape
    pred = 1 / cv2.resize(disp, (w, h))
    pe, ge = edges(pred, False), edges(gt, True)
    mask = (gt > 1e-3) & (gt < 125)
    p, g = pred[mask], gt[mask]
    r = np.median(g) / np.median(p); p = p * r; org = pred * r
    p = p.clip(1e-3, 125); org = org.clip(1e-3, 125)
    g64, p64 = g.astype(np.float64), p.astype(np.float64)
    res = [np.mean(np.abs(g64 - p64) / g64), np.mean(np.abs(g64 - p64)), np.mean((g64 - p64) ** 2 / g64),
           np.sqrt(np.mean((g64 - p64) ** 2)), np.sqrt(np.mean((np.log(g64) - np.log(p64)) ** 2))]
    gv = mask & ge
    dt = ndimage.distance_transform_edt(1 - gv); dp = ndimage.distance_transform_edt(1 - pe)
    pe2 = pe & (dt < 10)
    res += [dt[pe2].mean(), dp[gv].mean()]
    fx, fy, cx, cy = 621 / np.tan(np.deg2rad(84.10) / 2), 188 / np.tan(np.deg2rad(25.46) / 2), 621.0, 188.0
    v, u = np.nonzero(mask)
    def bp(d):
        d = d[mask].astype(np.float64); return np.stack([(u - cx) / fx * d, (v - cy) / fy * d, d], 1)
    a, b = bp(org), bp(gt)
    pn = cKDTree(b).query(a, workers=-1)[0]; gn = cKDTree(a).query(b, workers=-1)[0]
    P, R = (pn < 0.1).mean(), (gn < 0.1).mean()
    res += [2 * P * R / (P + R), P * R / (P + R - P * R)]
    return res, len(a)
times = []
for _ in range(reps):
    t = time.perf_counter(); res, n = one(); times.append((time.perf_counter() - t) * 1e3)
print(json.dumps({"times_ms": times, "metrics": [float(x) for x in res], "points": n}))
"#;

/// The Python named by `BASEBOOST_PYTHON` (numpy, scipy, OpenCV, scikit-image), if it exists.
pub fn find_reference_python() -> Option<PathBuf> {
    std::env::var_os("BASEBOOST_PYTHON")
        .map(PathBuf::from)
        .filter(|p| p.exists())
}

/// Python reference timing: per-run times (ms), its nine metrics and its point count.
#[derive(Debug, Clone)]
pub struct PythonTiming {
    /// Interpreter used.
    pub python: PathBuf,
    /// Per-repetition wall time (ms).
    pub times_ms: Vec<f64>,
    /// abs_rel, mae, sq_rel, rmse, rmse_log, acc, comp, f_score, iou.
    pub metrics: Vec<f64>,
    /// Points per cloud.
    pub points: usize,
}

/// Times the Python reference on `scene` (`None` when no suitable Python is found or it fails;
/// the reason is in the `Err` string of the inner result).
pub fn time_python(
    scene: &SynsScene,
    reps: usize,
) -> Option<std::result::Result<PythonTiming, String>> {
    let python = find_reference_python()?;
    let run = || -> std::result::Result<PythonTiming, String> {
        let dir = std::env::temp_dir().join(format!("baseboost-bench-eval-{}", std::process::id()));
        std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        let (gt, disp, script) = (dir.join("gt.npy"), dir.join("disp.npy"), dir.join("ref.py"));
        write_npy(&gt, &scene.gt).map_err(|e| format!("{}: {e}", gt.display()))?;
        write_npy(&disp, &scene.pred_disp).map_err(|e| format!("{}: {e}", disp.display()))?;
        std::fs::write(&script, PYTHON_REFERENCE)
            .map_err(|e| format!("{}: {e}", script.display()))?;
        let out = Command::new(&python)
            .arg(&script)
            .arg(&gt)
            .arg(&disp)
            .arg(reps.max(1).to_string())
            .output()
            .map_err(|e| format!("{}: {e}", python.display()))?;
        let _ = std::fs::remove_dir_all(&dir);
        if !out.status.success() {
            return Err(format!(
                "{} failed: {}",
                python.display(),
                String::from_utf8_lossy(&out.stderr)
            ));
        }
        let v: serde_json::Value =
            serde_json::from_slice(&out.stdout).map_err(|e| format!("reference output: {e}"))?;
        let nums = |k: &str| -> Vec<f64> {
            v[k].as_array()
                .map(|a| a.iter().filter_map(|x| x.as_f64()).collect())
                .unwrap_or_default()
        };
        Ok(PythonTiming {
            python: python.clone(),
            times_ms: nums("times_ms"),
            metrics: nums("metrics"),
            points: v["points"].as_u64().unwrap_or(0) as usize,
        })
    };
    Some(run())
}

/// Wall time (ms) of the pipeline's stages on `scene`, run one after another:
/// resize + inversion, both edge maps, Acc/Comp (two EDTs), back-projection, the two NN searches.
pub fn stage_breakdown(scene: &SynsScene) -> Vec<(&'static str, f64)> {
    use crate::edge_metrics::edge_accuracy_completeness;
    use crate::edges::{EdgeRecipe, extract_edges};
    use crate::intrinsics::Intrinsics;
    use crate::point_cloud::{backproject, nearest_distances};
    let (w, h) = (scene.gt.width, scene.gt.height);
    let mut out = Vec::new();
    let mut t = Instant::now();
    let mut lap = |name: &'static str, t: &mut Instant| {
        out.push((name, t.elapsed().as_secs_f64() * 1e3));
        *t = Instant::now();
    };
    let depth = crate::resize::resize_linear(&scene.pred_disp, w, h).reciprocal();
    lap("resize + 1/disp", &mut t);
    let pe = extract_edges(&depth, EdgeRecipe::BbdSobel, false);
    let ge = extract_edges(&scene.gt, EdgeRecipe::BbdSobel, true);
    lap("bbd-sobel edges (pred + gt)", &mut t);
    let mask: Vec<bool> = scene
        .gt
        .data
        .iter()
        .map(|&g| g > 1e-3 && g < 125.0)
        .collect();
    let gv: Vec<bool> = mask.iter().zip(&ge.data).map(|(&m, &e)| m && e).collect();
    let _ = edge_accuracy_completeness(&pe.data, &gv, w, h);
    lap("Acc/Comp (2 EDTs)", &mut t);
    let k = Intrinsics::syns(w, h);
    let a = backproject(&depth, &mask, &k);
    let b = backproject(&scene.gt, &mask, &k);
    lap("back-projection", &mut t);
    let _ = nearest_distances(&b, &a);
    lap("k-d tree build + NN pred->gt", &mut t);
    let _ = nearest_distances(&a, &b);
    lap("k-d tree build + NN gt->pred", &mut t);
    let _ = extract_edges(&depth, EdgeRecipe::MdbCanny, false);
    lap("(mdb-canny edges, pred only)", &mut t);
    out
}

/// Runs the whole benchmark and returns a printable report.
pub fn run_report(reps: usize) -> crate::Result<String> {
    let scene = synthetic_syns_scene(7);
    let protocol = SynsProtocol::default();
    let threads = rayon::current_num_threads();
    // One warm-up run (page faults, thread pool start).
    let _ = evaluate_syns_image("warmup", &scene.pred_disp, &scene.gt, None, &protocol, None)?;
    let (times, r) = time_rust(&scene, &protocol, reps)?;
    let pc = r
        .point_cloud
        .expect("point clouds are on in the default protocol");
    let mut s = format!(
        "SYNS metrics, one {}x{} image ({} points per cloud), prediction {}x{}, {} rayon threads, {} reps\n",
        SYNS_HEIGHT,
        SYNS_WIDTH,
        r.valid_pixels,
        PRED_SIZE.1,
        PRED_SIZE.0,
        threads,
        times.len()
    );
    s.push_str(&format!(
        "rust   : median {:.1} ms (min {:.1}, max {:.1})\n",
        median_ms(&times),
        times.iter().copied().fold(f64::INFINITY, f64::min),
        times.iter().copied().fold(0.0, f64::max)
    ));
    for (name, ms) in stage_breakdown(&scene) {
        s.push_str(&format!("         stage {name:<32} {ms:8.1} ms\n"));
    }
    let rust_metrics = [
        r.image.abs_rel,
        r.image.mae,
        r.image.sq_rel,
        r.image.rmse,
        r.image.rmse_log,
        r.edges.acc,
        r.edges.comp,
        pc.f_score,
        pc.iou,
    ];
    let fmt = |m: &[f64]| {
        m.iter()
            .map(|v| format!("{v:.4}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    s.push_str(&format!(
        "         abs_rel mae sq_rel rmse rmse_log acc comp f iou = {}\n",
        fmt(&rust_metrics)
    ));
    match time_python(&scene, reps) {
        None => {
            s.push_str("python : skipped (BASEBOOST_PYTHON is not set to an existing Python)\n")
        }
        Some(Err(e)) => s.push_str(&format!("python : skipped ({e})\n")),
        Some(Ok(p)) => {
            s.push_str(&format!(
                "python : median {:.1} ms (min {:.1}) with {} [cv2 + scipy EDT + cKDTree(workers=-1)], {} points\n",
                median_ms(&p.times_ms),
                p.times_ms.iter().copied().fold(f64::INFINITY, f64::min),
                p.python.display(),
                p.points
            ));
            s.push_str(&format!(
                "         abs_rel mae sq_rel rmse rmse_log acc comp f iou = {}\n",
                fmt(&p.metrics)
            ));
            s.push_str(&format!(
                "speed-up: {:.1}x\n",
                median_ms(&p.times_ms) / median_ms(&times)
            ));
        }
    }
    Ok(s)
}
