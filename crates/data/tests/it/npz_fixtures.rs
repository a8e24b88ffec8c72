//! `.npy` / `.npz` reading against files numpy wrote (`tests/fixtures/make_npz_fixtures.py`,
//! numpy 2.4.6), Monodepth2's `gt_depths.npz` layout included. The values are closed formulas
//! recomputed here; every comparison is exact (tolerance 0), f32 and f64 alike.

use std::path::{Path, PathBuf};

use data::gt_export::{GtSource, read_gt_for_split};
use data::npy::{self, NpyArray, NpyData};

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../tests/fixtures/npz"
    ))
    .join(name)
}

/// The script's `md2(k, i, j)`: 100 k + i + j / 8 in f32, 0 where (i + j + k) % 4 == 0.
fn md2(k: usize, h: usize, w: usize) -> Vec<f32> {
    let mut v = Vec::with_capacity(h * w);
    for i in 0..h {
        for j in 0..w {
            v.push(if (i + j + k).is_multiple_of(4) {
                0.0
            } else {
                (100 * k + i) as f32 + j as f32 / 8.0
            });
        }
    }
    v
}

/// The script's `grid(i, j)`: i + j / 3 in f64.
fn grid(h: usize, w: usize) -> Vec<f64> {
    (0..h)
        .flat_map(|i| (0..w).map(move |j| i as f64 + j as f64 / 3.0))
        .collect()
}

fn f32s(a: &NpyArray) -> &[f32] {
    match &a.data {
        NpyData::F32(v) => v,
        d => panic!("float32 expected, found {}", d.dtype_name()),
    }
}

fn objects(a: &NpyArray) -> &[NpyArray] {
    match &a.data {
        NpyData::Objects(v) => v,
        d => panic!("object array expected, found {}", d.dtype_name()),
    }
}

/// The one array of `path` named `key`.
fn member(path: &Path, key: &str) -> NpyArray {
    npy::read_npz(path)
        .unwrap()
        .into_iter()
        .find(|(k, _)| k == key)
        .unwrap_or_else(|| panic!("{key} in {}", path.display()))
        .1
}

#[test]
fn monodepth2_gt_depths_npz_is_an_object_array_of_maps() {
    let data = member(&fixture("md2_gt_depths.npz"), "data");
    assert_eq!(data.shape, vec![3]);
    let maps = objects(&data);
    for (k, (h, w)) in [(7, 5), (6, 4), (8, 3)].into_iter().enumerate() {
        assert_eq!(maps[k].shape, vec![h, w], "map {k}");
        assert_eq!(f32s(&maps[k]), md2(k, h, w), "map {k}");
    }
}

#[test]
fn same_size_gt_depths_npz_is_a_plain_3d_array() {
    let data = member(&fixture("same_size_gt_depths.npz"), "data");
    assert_eq!(data.shape, vec![3, 4, 6]);
    let want: Vec<f32> = (0..3).flat_map(|k| md2(k, 4, 6)).collect();
    assert_eq!(f32s(&data), want);
}

/// Issue 31: `np.array(maps, dtype=object)` of equal-size maps pickles plain floats; it reads
/// as the numbers it holds (f64, as numpy's `astype(float)`), not as an opcode error.
#[test]
fn an_object_array_of_plain_numbers_reads_as_its_values() {
    let data = member(&fixture("same_size_object.npz"), "data");
    assert_eq!(data.shape, vec![3, 4, 6]);
    let want: Vec<f64> = (0..3).flat_map(|k| md2(k, 4, 6)).map(f64::from).collect();
    assert_eq!(data.data, NpyData::F64(want));
}

#[test]
fn npy_in_c_and_fortran_order_reads_row_major_in_its_dtype() {
    let f = npy::read(&fixture("fortran_f64.npy")).unwrap();
    assert_eq!(f.shape, vec![3, 4]);
    assert_eq!(f.data, NpyData::F64(grid(3, 4)), "f64 kept, transposed");
    // The explicit conversion rounds.
    let rounded: Vec<f32> = grid(3, 4).iter().map(|&x| x as f32).collect();
    assert_eq!(f.into_f32(), Some(rounded));
    let c = npy::read(&fixture("c_f32.npy")).unwrap();
    assert_eq!(c.shape, vec![2, 3]);
    assert_eq!(c.data, NpyData::F32(md2(1, 2, 3)));
}

#[test]
fn plain_npz_keeps_every_array_in_order() {
    let arrays = npy::read_npz(&fixture("plain.npz")).unwrap();
    let names: Vec<&str> = arrays.iter().map(|(k, _)| k.as_str()).collect();
    assert_eq!(names, ["depth", "mask"]);
    assert_eq!(arrays[0].1.shape, vec![3, 2]);
    assert_eq!(f32s(&arrays[0].1), md2(2, 3, 2));
    let mask: Vec<u8> = (0..3)
        .flat_map(|i| (0..2).map(move |j| ((i + j) % 2) as u8))
        .collect();
    assert_eq!(arrays[1].1.data, NpyData::U8(mask));
}

/// Protocols 2 (bytes through `_codecs.encode`), 3 (numpy 1's `np.save`), 4 (numpy 2's, with
/// frames) and 5 (`_frombuffer` with in-band buffers); a Fortran-order f64 map and a
/// big-endian f32 map in each.
#[test]
fn object_arrays_of_every_pickle_protocol() {
    let arrays = npy::read_npz(&fixture("pickle_protocols.npz")).unwrap();
    assert_eq!(arrays.len(), 4);
    for (name, a) in &arrays {
        assert_eq!(a.shape, vec![2], "{name}");
        let items = objects(a);
        assert_eq!(items[0].shape, vec![2, 3], "{name}");
        assert_eq!(items[0].data, NpyData::F64(grid(2, 3)), "{name}");
        assert_eq!(items[1].shape, vec![3, 2], "{name}");
        assert_eq!(f32s(&items[1]), md2(3, 3, 2), "{name}");
    }
}

#[test]
fn gt_npz_takes_the_split_lines_in_order_and_the_counts_must_agree() {
    let dir = tempfile::tempdir().unwrap();
    let lines = [
        "2011_09_26/2011_09_26_drive_0002_sync 69 l",
        "2011_09_26/2011_09_26_drive_0002_sync 54 l",
        "2011_09_29/2011_09_29_drive_0071_sync 2 l",
    ];
    let split = dir.path().join("test_files.txt");
    std::fs::write(&split, lines.join("\n") + "\n").unwrap();
    let gt = read_gt_for_split(&fixture("md2_gt_depths.npz"), &split, GtSource::Velodyne).unwrap();
    assert_eq!(gt.source, GtSource::Velodyne);
    let got: Vec<String> = gt.lines.iter().map(ToString::to_string).collect();
    assert_eq!(got, lines);
    for (k, (h, w)) in [(7, 5), (6, 4), (8, 3)].into_iter().enumerate() {
        let d = &gt.depths[k];
        assert_eq!((d.height, d.width), (h, w));
        assert_eq!(d.data, md2(k, h, w));
    }
    let same = read_gt_for_split(
        &fixture("same_size_gt_depths.npz"),
        &split,
        GtSource::Improved,
    )
    .unwrap();
    assert_eq!(same.depths.len(), 3);
    assert_eq!(same.depths[2].data, md2(2, 4, 6));

    let short = dir.path().join("two_files.txt");
    std::fs::write(&short, lines[..2].join("\n")).unwrap();
    let e = read_gt_for_split(&fixture("md2_gt_depths.npz"), &short, GtSource::Velodyne)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("md2_gt_depths.npz")
            && e.contains("two_files.txt")
            && e.contains("3 depth maps")
            && e.contains("lists 2 images"),
        "{e}"
    );
    // Not ground truth: no `data`.
    let e = read_gt_for_split(&fixture("plain.npz"), &split, GtSource::Velodyne)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("plain.npz") && e.contains("no array `data`"),
        "{e}"
    );
}
