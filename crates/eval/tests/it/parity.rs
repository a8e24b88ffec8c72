//! Parity of crates/eval with the Python reference recipes.
//!
//! Fixtures: `tests/fixtures/make_eval_fixtures.py` (numpy 2.4, OpenCV 5.1, SciPy 1.17,
//! scikit-image 0.26) wrote `tests/fixtures/eval/eval_fixtures.safetensors` (inputs and
//! intermediates) and `eval_expected.json` (metrics). Tolerances: metrics 1e-6 relative
//! (absolute 1e-9 near zero); resize 1e-6 relative; Gaussian 1e-5 absolute; Sobel magnitude
//! 1e-5 relative to the map's maximum; EDT and edge maps exact.

use std::collections::HashMap;

use eval::canny::canny;
use eval::distance_transform::distance_to_features;
use eval::edges::{extract_edges, sobel_magnitude};
use eval::kitti::KittiSplit;
use eval::opencv_filters::gaussian_blur_3x3;
use eval::pose::{
    Pose, compute_ate, dump_xyz, gt_relative_poses, incremental_poses, mean_std, separation_table,
    snippet_ates,
};
use eval::resize::resize_linear;
use eval::{
    DepthMap, EdgeRecipe, KittiProtocol, Scaling, SynsProtocol, evaluate_kitti_image,
    evaluate_syns_image,
};
use safetensors::SafeTensors;
use serde_json::Value;

const DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/fixtures/eval/");
const METRIC_RTOL: f64 = 1e-6;
const METRIC_ATOL: f64 = 1e-9;

enum Arr {
    F32(Vec<f32>),
    F64(Vec<f64>),
    U8(Vec<u8>),
}

struct Fixtures {
    arrays: HashMap<String, (Vec<usize>, Arr)>,
    expected: Value,
}

fn load() -> Fixtures {
    let bytes = std::fs::read(format!("{DIR}eval_fixtures.safetensors"))
        .expect("read eval_fixtures.safetensors");
    let st = SafeTensors::deserialize(&bytes).expect("parse eval_fixtures.safetensors");
    let mut arrays = HashMap::new();
    for (name, view) in st.tensors() {
        let d = view.data();
        let arr = match view.dtype() {
            safetensors::Dtype::F32 => Arr::F32(
                d.chunks_exact(4)
                    .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
                    .collect(),
            ),
            safetensors::Dtype::F64 => Arr::F64(
                d.chunks_exact(8)
                    .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
                    .collect(),
            ),
            safetensors::Dtype::U8 => Arr::U8(d.to_vec()),
            other => panic!("{name}: unexpected dtype {other:?}"),
        };
        arrays.insert(name, (view.shape().to_vec(), arr));
    }
    let expected = serde_json::from_str(
        &std::fs::read_to_string(format!("{DIR}eval_expected.json")).expect("read json"),
    )
    .expect("parse json");
    Fixtures { arrays, expected }
}

impl Fixtures {
    fn map(&self, name: &str) -> DepthMap {
        match &self.arrays[name] {
            (s, Arr::F32(v)) => DepthMap::new(name, s[1], s[0], v.clone()).unwrap(),
            _ => panic!("{name} is not f32"),
        }
    }
    fn f64s(&self, name: &str) -> Vec<f64> {
        match &self.arrays[name] {
            (_, Arr::F64(v)) => v.clone(),
            _ => panic!("{name} is not f64"),
        }
    }
    fn flags(&self, name: &str) -> Vec<bool> {
        match &self.arrays[name] {
            (_, Arr::U8(v)) => v.iter().map(|&b| b != 0).collect(),
            _ => panic!("{name} is not u8"),
        }
    }
    fn poses(&self, name: &str) -> Vec<Pose> {
        self.f64s(name)
            .chunks_exact(16)
            .map(eval::pose::pose_from_row_major)
            .collect()
    }
}

fn close(got: f64, want: f64, what: &str) {
    let tol = METRIC_ATOL.max(METRIC_RTOL * want.abs());
    assert!(
        (got - want).abs() <= tol,
        "{what}: got {got:e}, want {want:e} (diff {:e})",
        (got - want).abs()
    );
}

/// `a` and `b` element by element, after checking that they have the same, non-zero length (a
/// zip over an empty or shorter output would let any tolerance check pass).
fn paired<'a, A, B>(what: &str, a: &'a [A], b: &'a [B]) -> impl Iterator<Item = (&'a A, &'a B)> {
    assert!(
        !b.is_empty() && a.len() == b.len(),
        "{what}: {} values against {} expected",
        a.len(),
        b.len()
    );
    a.iter().zip(b)
}

fn mismatches(a: &[bool], b: &[bool]) -> usize {
    paired("edge map", a, b).filter(|(x, y)| x != y).count()
}

#[test]
fn resize_matches_cv2() {
    let f = load();
    for name in ["synth", "moto", "kitti"] {
        let gt = f.map(&format!("{name}_gt"));
        let want = f.map(&format!("{name}_resized_disp"));
        let got = resize_linear(&f.map(&format!("{name}_pred_disp")), gt.width, gt.height);
        let worst = paired(name, &got.data, &want.data)
            .map(|(a, b)| ((a - b) / b).abs())
            .fold(0f32, f32::max);
        let differing = paired(name, &got.data, &want.data)
            .filter(|(a, b)| a != b)
            .count();
        eprintln!(
            "{name}: resize worst relative error {worst:e}, {differing} of {} values differ",
            want.data.len()
        );
        assert!(
            worst <= 1e-6,
            "{name}: resize worst relative error {worst:e}"
        );
    }
}

#[test]
fn gaussian_and_sobel_match_opencv() {
    let f = load();
    for name in ["synth", "moto"] {
        let log = f.map(&format!("{name}_log_gt"));
        let g = gaussian_blur_3x3(&log.data, log.width, log.height);
        let want = f.map(&format!("{name}_gauss_gt"));
        let worst = paired(name, &g, &want.data)
            .map(|(a, b)| (a - b).abs())
            .fold(0f32, f32::max);
        assert!(
            worst <= 1e-5,
            "{name}: GaussianBlur worst abs error {worst:e}"
        );
        let mag = sobel_magnitude(&log.data, log.width, log.height);
        let want = f.f64s(&format!("{name}_sobel_mag_gt"));
        let max = want.iter().copied().fold(0f64, f64::max);
        let worst = paired(name, &mag, &want)
            .map(|(a, b)| (a - b).abs())
            .fold(0f64, f64::max);
        assert!(
            worst <= 1e-5 * max,
            "{name}: Sobel magnitude worst error {worst:e} (max {max})"
        );
    }
}

#[test]
fn edge_maps_match_the_reference() {
    let f = load();
    for name in ["synth", "moto"] {
        let gt = f.map(&format!("{name}_gt"));
        let depth =
            resize_linear(&f.map(&format!("{name}_pred_disp")), gt.width, gt.height).reciprocal();
        for recipe in [EdgeRecipe::BbdSobel, EdgeRecipe::MdbCanny] {
            let r = recipe.name();
            let e_gt = extract_edges(&gt, recipe, true);
            let e_pred = extract_edges(&depth, recipe, false);
            let m_gt = mismatches(&e_gt.data, &f.flags(&format!("{name}_{r}_gt_edges")));
            let m_pred = mismatches(&e_pred.data, &f.flags(&format!("{name}_{r}_pred_edges")));
            assert_eq!(
                (m_gt, m_pred),
                (0, 0),
                "{name} {r}: edge pixels differing (gt, pred)"
            );
        }
        // Canny alone on the reference's own log depth.
        let log = f.map(&format!("{name}_log_gt"));
        let c = canny(&log.data, log.width, log.height);
        assert_eq!(
            mismatches(&c, &f.flags(&format!("{name}_canny_log_gt"))),
            0,
            "{name}: canny vs skimage"
        );
    }
}

#[test]
fn edt_equals_scipy_exactly() {
    let f = load();
    for name in ["synth", "moto"] {
        let gt = f.map(&format!("{name}_gt"));
        let edges = f.flags(&format!("{name}_bbd-sobel_gt_edges"));
        let valid: Vec<bool> = paired(name, &gt.data, &edges)
            .map(|(&g, &e)| e && g > 1e-3 && g < 125.0)
            .collect();
        let got = distance_to_features(&valid, gt.width, gt.height);
        assert_eq!(got, f.f64s(&format!("{name}_edt_gt_edges")), "{name}: EDT");
    }
}

#[test]
fn syns_metrics_match_the_reference() {
    let f = load();
    for name in ["synth", "moto"] {
        let gt = f.map(&format!("{name}_gt"));
        let disp = f.map(&format!("{name}_pred_disp"));
        let cases = f.expected[name].as_object().unwrap();
        for (key, want) in cases {
            let (protocol, pred) = if key == "perfect" {
                let perfect: Vec<f32> = gt
                    .data
                    .iter()
                    .map(|&g| 1.0 / if g > 0.0 { g } else { 1.0 })
                    .collect();
                let p = SynsProtocol {
                    scaling: Scaling::None,
                    ..SynsProtocol::default()
                };
                (
                    p,
                    DepthMap::new("perfect", gt.width, gt.height, perfect).unwrap(),
                )
            } else {
                let parts: Vec<&str> = key.split('/').collect();
                let p = SynsProtocol {
                    edges: EdgeRecipe::parse(parts[0]).unwrap(),
                    max_depth: parts[1].parse().unwrap(),
                    scaling: Scaling::parse(parts[2]).unwrap(),
                    ..SynsProtocol::default()
                };
                (p, disp.clone())
            };
            let r = evaluate_syns_image(key, &pred, &gt, None, &protocol, None).unwrap();
            let pc = r.point_cloud.unwrap();
            let what = |m: &str| format!("{name} {key} {m}");
            for (m, got) in [
                ("abs_rel", r.image.abs_rel),
                ("mae", r.image.mae),
                ("sq_rel", r.image.sq_rel),
                ("rmse", r.image.rmse),
                ("rmse_log", r.image.rmse_log),
                ("edge_acc", r.edges.acc),
                ("edge_comp", r.edges.comp),
                ("chamfer", pc.chamfer),
                ("precision", pc.precision),
                ("recall", pc.recall),
                ("f_score", pc.f_score),
                ("iou", pc.iou),
            ] {
                close(got, want[m].as_f64().unwrap(), &what(m));
            }
            assert_eq!(
                r.valid_pixels as u64,
                want["valid_pixels"].as_u64().unwrap(),
                "{}",
                what("valid_pixels")
            );
            match (r.ratio, want["ratio"].as_f64()) {
                (Some(a), Some(b)) => close(f64::from(a), b, &what("ratio")),
                (None, None) => {}
                other => panic!("{}: {other:?}", what("ratio")),
            }
        }
    }
}

#[test]
fn kitti_metrics_match_the_reference() {
    let f = load();
    let cases = f.expected["kitti"].as_object().unwrap();
    for (key, want) in cases {
        let parts: Vec<&str> = key.split('/').collect();
        let (scene, rest) = if parts[0] == "synth" || parts[0] == "moto" {
            (parts[0], &parts[1..])
        } else {
            ("kitti", &parts[..])
        };
        let split = match rest[1] {
            "eigen" => KittiSplit::Eigen,
            _ => KittiSplit::EigenBenchmark,
        };
        let mut protocol =
            KittiProtocol::from_name(rest[0], split, Scaling::parse(rest[2]).unwrap()).unwrap();
        if rest.get(3) == Some(&"crop") {
            protocol = protocol.with_garg_crop(true);
        }
        let gt = f.map(&format!("{scene}_gt"));
        let disp = f.map(&format!("{scene}_pred_disp"));
        let r = evaluate_kitti_image(key, &disp, &gt, &protocol).unwrap();
        let m = r.metrics;
        for (name, got) in [
            ("abs_rel", m.abs_rel),
            ("sq_rel", m.sq_rel),
            ("rmse", m.rmse),
            ("rmse_log", m.rmse_log),
            ("a1", m.a1),
            ("a2", m.a2),
            ("a3", m.a3),
        ] {
            close(
                got,
                want[name].as_f64().unwrap(),
                &format!("kitti {key} {name}"),
            );
        }
        assert_eq!(
            r.valid_pixels as u64,
            want["valid_pixels"].as_u64().unwrap(),
            "kitti {key} valid pixels"
        );
    }
}

#[test]
fn pose_matches_the_reference() {
    let f = load();
    let want = &f.expected["pose"];
    let global = f.poses("pose_gt_global");
    let steps = f.poses("pose_steps");
    let direct2 = f.poses("pose_direct2");
    // Monodepth2: k = 1, 5-frame snippets.
    let gt1 = gt_relative_poses(&global, 1).unwrap();
    let ates = snippet_ates(&steps, &gt1, 1, 5).unwrap();
    let (m, s) = mean_std(&ates);
    close(m, want["md2_ate_mean"].as_f64().unwrap(), "md2 ate mean");
    close(s, want["md2_ate_std"].as_f64().unwrap(), "md2 ate std");
    for (a, b) in paired("md2 ates", &ates, want["md2_ates"].as_array().unwrap()) {
        close(*a, b.as_f64().unwrap(), "md2 per-snippet ate");
    }
    // BaseBoostDepth: k = 2, track_length 1 (2-frame snippets), direct vs incremental.
    let gt2 = gt_relative_poses(&global, 2).unwrap();
    let (dm, ds) = mean_std(&snippet_ates(&direct2, &gt2, 2, 2).unwrap());
    let inc2 = incremental_poses(&steps, 2);
    let (im, is) = mean_std(&snippet_ates(&inc2, &gt2, 2, 2).unwrap());
    close(
        dm,
        want["bbd_direct_mean"].as_f64().unwrap(),
        "bbd direct mean",
    );
    close(
        ds,
        want["bbd_direct_std"].as_f64().unwrap(),
        "bbd direct std",
    );
    close(
        im,
        want["bbd_incremental_mean"].as_f64().unwrap(),
        "bbd incremental mean",
    );
    close(
        is,
        want["bbd_incremental_std"].as_f64().unwrap(),
        "bbd incremental std",
    );
    // Separation table.
    let rep = separation_table("synthetic", &steps, &[None, Some(direct2)], &global, 3, 5).unwrap();
    for (row, w) in paired(
        "separation table",
        &rep.rows,
        want["table"].as_array().unwrap(),
    ) {
        close(
            row.incremental_mean,
            w["mean"].as_f64().unwrap(),
            "table mean",
        );
        close(row.incremental_std, w["std"].as_f64().unwrap(), "table std");
        assert_eq!(row.snippets as u64, w["n"].as_u64().unwrap());
    }
    assert!(rep.rows[1].direct_mean.is_some() && rep.rows[0].direct_mean.is_none());
    // dump_xyz / compute_ate sanity: a trajectory against itself.
    let xyz = dump_xyz(&gt1[..4]);
    assert!(compute_ate(&xyz, &xyz).abs() < 1e-15);
}
