//! Known answers on synthetic ground truth: perfect predictions and exact perturbations.
//! Tolerances: 1e-6 (the f32 round trip `1 / (1 / d)` is off by at most an ulp).

use eval::kitti::KittiSplit;
use eval::{
    DepthMap, EdgeRecipe, EvalError, KittiProtocol, Scaling, SynsProtocol, evaluate_kitti_image,
    evaluate_syns_image,
};

const TOL: f64 = 1e-6;

/// A dense scene with depth edges, every pixel valid (0.5..60 m).
fn scene(w: usize, h: usize) -> DepthMap {
    let data = (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            if (h / 4..h / 2).contains(&y) && (w / 3..w / 2).contains(&x) {
                6.0
            } else {
                4.0 + 50.0 * (1.0 - y as f32 / h as f32).powi(2) + (x as f32 / 7.0).sin()
            }
        })
        .collect();
    DepthMap::new("scene", w, h, data).unwrap()
}

fn disparity_of(depth: &DepthMap, factor: f32) -> DepthMap {
    DepthMap::new(
        "pred",
        depth.width,
        depth.height,
        depth.data.iter().map(|d| 1.0 / (d * factor)).collect(),
    )
    .unwrap()
}

#[test]
fn kitti_perfect_prediction() {
    let gt = scene(120, 40);
    for scaling in [Scaling::None, Scaling::Median] {
        let p = KittiProtocol::bbd(KittiSplit::Eigen, scaling);
        let m = evaluate_kitti_image("perfect", &disparity_of(&gt, 1.0), &gt, &p)
            .unwrap()
            .metrics;
        assert!(
            m.abs_rel < TOL && m.sq_rel < TOL && m.rmse < TOL && m.rmse_log < TOL,
            "{m:?}"
        );
        assert_eq!((m.a1, m.a2, m.a3), (1.0, 1.0, 1.0));
    }
    // Median scaling removes any global scale; the stereo factor removes 1/5.4.
    let p = KittiProtocol::md2(KittiSplit::Eigen, Scaling::Median);
    let m = evaluate_kitti_image("x3", &disparity_of(&gt, 3.0), &gt, &p)
        .unwrap()
        .metrics;
    assert!(m.abs_rel < TOL, "{m:?}");
    let p = KittiProtocol::md2(KittiSplit::Eigen, Scaling::Stereo);
    let m = evaluate_kitti_image("stereo", &disparity_of(&gt, 1.0 / 5.4), &gt, &p)
        .unwrap()
        .metrics;
    assert!(m.abs_rel < TOL, "{m:?}");
}

#[test]
fn kitti_ten_percent_perturbation() {
    let gt = scene(120, 40);
    let p = KittiProtocol::md2(KittiSplit::Eigen, Scaling::None);
    let r = evaluate_kitti_image("x1.1", &disparity_of(&gt, 1.1), &gt, &p).unwrap();
    let m = r.metrics;
    assert!((m.abs_rel - 0.1).abs() < TOL, "abs_rel {}", m.abs_rel);
    assert!(
        (m.rmse_log - 1.1f64.ln()).abs() < TOL,
        "rmse_log {}",
        m.rmse_log
    );
    assert_eq!((m.a1, m.a2, m.a3), (1.0, 1.0, 1.0));
    // sq_rel = mean(0.01 * gt) over the Garg-cropped pixels.
    let rect = eval::kitti::garg_crop_rect(gt.width, gt.height);
    let mut s = 0.0;
    let mut n = 0.0;
    for y in rect[0]..rect[1] {
        for x in rect[2]..rect[3] {
            s += 0.01 * f64::from(gt.at(x, y));
            n += 1.0;
        }
    }
    assert_eq!(r.valid_pixels as f64, n);
    assert!(
        (m.sq_rel - s / n).abs() < 1e-5 * (s / n),
        "sq_rel {} vs {}",
        m.sq_rel,
        s / n
    );
    // 1.3x: every pixel fails δ < 1.25 but passes 1.25².
    let m = evaluate_kitti_image("x1.3", &disparity_of(&gt, 1.3), &gt, &p)
        .unwrap()
        .metrics;
    assert_eq!((m.a1, m.a2, m.a3), (0.0, 1.0, 1.0));
}

#[test]
fn syns_perfect_prediction() {
    let gt = scene(160, 60);
    for recipe in [EdgeRecipe::BbdSobel, EdgeRecipe::MdbCanny] {
        for (scaling, factor) in [
            (Scaling::None, 1.0),
            (Scaling::Median, 2.5),
            (Scaling::Stereo, 1.0 / 5.4),
        ] {
            let p = SynsProtocol {
                scaling,
                edges: recipe,
                ..SynsProtocol::default()
            };
            let r = evaluate_syns_image("perfect", &disparity_of(&gt, factor), &gt, None, &p, None)
                .unwrap();
            let pc = r.point_cloud.unwrap();
            let what = format!("{} {}", recipe.name(), scaling.name());
            assert!(
                r.image.abs_rel < TOL && r.image.mae < 1e-5 && r.image.rmse_log < TOL,
                "{what}: {:?}",
                r.image
            );
            assert!(r.edges.gt_edges > 0, "{what}: the scene has edges");
            assert_eq!((r.edges.acc, r.edges.comp), (0.0, 0.0), "{what}");
            assert_eq!(
                (pc.precision, pc.recall, pc.f_score, pc.iou),
                (1.0, 1.0, 1.0, 1.0),
                "{what}"
            );
            assert!(pc.chamfer < 1e-4, "{what}: chamfer {}", pc.chamfer);
        }
    }
}

#[test]
fn syns_ten_percent_perturbation() {
    let gt = scene(160, 60);
    let p = SynsProtocol {
        scaling: Scaling::None,
        ..SynsProtocol::default()
    };
    let r = evaluate_syns_image("x1.1", &disparity_of(&gt, 1.1), &gt, None, &p, None).unwrap();
    assert!((r.image.abs_rel - 0.1).abs() < TOL);
    let mean_gt = gt.data.iter().map(|&d| f64::from(d)).sum::<f64>() / gt.len() as f64;
    assert!((r.image.mae - 0.1 * mean_gt).abs() < 1e-5 * mean_gt);
    // Log-space edges are scale invariant: same edges, Acc = Comp = 0.
    assert_eq!((r.edges.acc, r.edges.comp), (0.0, 0.0));
}

#[test]
fn bad_inputs_give_clear_errors() {
    let gt = scene(40, 20);
    let p = SynsProtocol::default();
    let mut nan = disparity_of(&gt, 1.0);
    nan.data[5] = f32::NAN;
    let e = evaluate_syns_image("img7", &nan, &gt, None, &p, None).unwrap_err();
    assert!(
        matches!(e, EvalError::InvalidValue { x: 5, y: 0, .. }),
        "{e}"
    );
    assert!(e.to_string().contains("img7"), "{e}");
    let empty = DepthMap::filled(40, 20, 0.0);
    let e =
        evaluate_syns_image("img8", &disparity_of(&gt, 1.0), &empty, None, &p, None).unwrap_err();
    assert!(matches!(e, EvalError::NoValidPixels { .. }), "{e}");
    let e = DepthMap::new("img9 gt", 4, 4, vec![1.0; 15]).unwrap_err();
    assert!(
        e.to_string().contains("img9 gt") && e.to_string().contains("16"),
        "{e}"
    );
}
