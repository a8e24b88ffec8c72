//! Parity of the Lanczos resize with Pillow and of the colour-jitter ops with torchvision, against
//! fixtures written by `tests/fixtures/make_data_fixtures.py` (Pillow 13.0.0, torchvision 0.29.2).

use std::path::PathBuf;

use data::color_jitter::{adjust_brightness, adjust_contrast, adjust_hue, adjust_saturation};
use data::lanczos::{resize_chain, resize_lanczos};
use data::{Image, Rgb8, npy};

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../tests/fixtures/data"
    ))
    .join(name)
}

fn load_u8(name: &str) -> (Vec<usize>, Vec<u8>) {
    let a = npy::read(&fixture(name)).unwrap();
    match a.data {
        npy::NpyData::U8(v) => (a.shape, v),
        other => panic!("{name}: uint8 expected, found {}", other.dtype_name()),
    }
}

/// Pillow's 8-bit resampling is integer arithmetic; the port is bit-exact (tolerance 0).
#[test]
fn lanczos_matches_pillow_exactly() {
    let src = Rgb8::load(&fixture("source.png")).unwrap();
    assert_eq!((src.width, src.height), (61, 37));
    for (w, h) in [(24, 15), (128, 80), (61, 19), (17, 37)] {
        let (shape, want) = load_u8(&format!("lanczos_{w}x{h}.npy"));
        assert_eq!(shape, vec![h, w, 3]);
        let got = resize_lanczos(&src, w, h);
        let diff = got.data.iter().zip(&want).filter(|(a, b)| a != b).count();
        assert_eq!(diff, 0, "{w}x{h}: {diff} of {} bytes differ", want.len());
    }
    let chain = resize_chain(&src, 40, 24, 4);
    for (s, img) in chain.iter().enumerate() {
        let (shape, want) = load_u8(&format!("lanczos_chain_s{s}.npy"));
        assert_eq!(shape, vec![24 >> s, 40 >> s, 3]);
        assert_eq!(img.data, want, "chained scale {s}");
    }
}

/// Real image sizes on both sides of Pillow's pass-order rule (vertical first when the height
/// loses more than twice as many pixels as the width): KITTI's 1242x375 to 640x192 and
/// 1200x150, and a 741x500 image down to 640x192, mixed to 1024x320 and up to 800x520.
#[test]
fn lanczos_follows_pillows_pass_order_on_real_sizes() {
    for (source, targets) in [
        (
            "real_1242x375",
            [(640, 192, false), (1200, 150, true)].as_slice(),
        ),
        (
            "real_741x500",
            [(640, 192, true), (1024, 320, true), (800, 520, false)].as_slice(),
        ),
    ] {
        let src = Rgb8::load(&fixture(&format!("{source}.png"))).unwrap();
        for &(w, h, vertical_first) in targets {
            let dw = src.width as i64 - w as i64;
            let dh = src.height as i64 - h as i64;
            assert_eq!(dh > 0 && dh > 2 * dw, vertical_first, "{source} -> {w}x{h}");
            let name = format!("lanczos_{}_to_{w}x{h}.png", &source[5..]);
            let want = Rgb8::load(&fixture(&name)).unwrap();
            let got = resize_lanczos(&src, w, h);
            assert_eq!((got.width, got.height), (w, h));
            let diff = got
                .data
                .iter()
                .zip(&want.data)
                .filter(|(a, b)| a != b)
                .count();
            assert_eq!(
                diff,
                0,
                "{name}: {diff} of {} bytes differ",
                want.data.len()
            );
        }
    }
}

fn check(name: &str, got: &Image) {
    let want = npy::read(&fixture(&format!("jitter_{name}.npy"))).unwrap();
    assert_eq!(want.shape, vec![3, got.height, got.width]);
    let npy::NpyData::F32(want) = want.data else {
        panic!("{name}: float32 expected, found {}", want.data.dtype_name());
    };
    let max = got
        .data
        .iter()
        .zip(&want)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    // f32 tensor ops; differences are float rounding only.
    assert!(max < 2e-5, "{name}: max abs diff {max}");
}

#[test]
fn colour_jitter_matches_torchvision() {
    let src = Rgb8::load(&fixture("source.png")).unwrap().to_image();
    let run = |f: &dyn Fn(&mut Image)| {
        let mut i = src.clone();
        f(&mut i);
        i
    };
    check("brightness", &run(&|i| adjust_brightness(i, 1.13)));
    check("contrast", &run(&|i| adjust_contrast(i, 0.87)));
    check("saturation", &run(&|i| adjust_saturation(i, 1.17)));
    check("hue_pos", &run(&|i| adjust_hue(i, 0.07)));
    check("hue_neg", &run(&|i| adjust_hue(i, -0.09)));
    check(
        "composed",
        &run(&|i| {
            adjust_contrast(i, 1.19);
            adjust_hue(i, -0.04);
            adjust_brightness(i, 0.83);
            adjust_saturation(i, 0.91);
        }),
    );
}
