//! Minimal NumPy `.npy` (format version 1.0 written; 1.0 / 2.0 read) for 2-D C-order arrays of
//! little-endian `f32` (`<f4`), `f64` (`<f8`, read as f32) or `u8` (`|u1`), which is what SYNS
//! depth maps and the test fixtures use.

use std::path::Path;

use crate::error::{DataError, Result, write_file};

const MAGIC: &[u8] = b"\x93NUMPY";
/// Header (magic + version + length + dict) is padded to a multiple of this many bytes.
const HEADER_ALIGN: usize = 64;

/// A 2-D (or 1-D / 3-D, flattened) array read from `.npy`, converted to f32.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    /// Shape as stored.
    pub shape: Vec<usize>,
    /// Values in C order.
    pub data: Vec<f32>,
}

/// Writes a C-order `<f4` array of the given shape.
pub fn write_f32(path: &Path, shape: &[usize], data: &[f32]) -> Result<()> {
    let n: usize = shape.iter().product();
    if n != data.len() {
        return Err(DataError::format(
            path,
            format!("shape {shape:?} needs {n} values, got {}", data.len()),
        ));
    }
    let shape_str = match shape.len() {
        1 => format!("({},)", shape[0]),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let mut dict = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape_str}, }}");
    let unpadded = MAGIC.len() + 2 + 2 + dict.len() + 1;
    dict.push_str(&" ".repeat((HEADER_ALIGN - unpadded % HEADER_ALIGN) % HEADER_ALIGN));
    dict.push('\n');
    let mut bytes = Vec::with_capacity(MAGIC.len() + 4 + dict.len() + 4 * n);
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&[1, 0]);
    bytes.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    bytes.extend_from_slice(dict.as_bytes());
    for v in data {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    write_file(path, &bytes)
}

fn dict_value<'a>(dict: &'a str, key: &str) -> Option<&'a str> {
    let pos = dict.find(&format!("'{key}'"))?;
    let rest = dict[pos + key.len() + 2..]
        .trim_start()
        .strip_prefix(':')?
        .trim_start();
    Some(rest)
}

/// Reads an `.npy` file of dtype `<f4`, `<f8` or `|u1` (C order) into f32.
pub fn read(path: &Path) -> Result<NpyArray> {
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    if bytes.len() < 10 || &bytes[..6] != MAGIC {
        return Err(DataError::format(path, "not an .npy file (bad magic)"));
    }
    let (hlen, hstart) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
        v => {
            return Err(DataError::format(
                path,
                format!("unsupported .npy version {v}"),
            ));
        }
    };
    let header = bytes
        .get(hstart..hstart + hlen)
        .and_then(|h| std::str::from_utf8(h).ok())
        .ok_or_else(|| DataError::format(path, "truncated or non-UTF-8 .npy header"))?;
    let descr = dict_value(header, "descr")
        .ok_or_else(|| DataError::format(path, "header has no 'descr'"))?;
    let descr = descr.trim_start_matches(['\'', '"']);
    let (elem, kind) = if descr.starts_with("<f4") {
        (4, 'f')
    } else if descr.starts_with("<f8") {
        (8, 'd')
    } else if descr.starts_with("|u1") {
        (1, 'u')
    } else {
        return Err(DataError::format(
            path,
            format!("unsupported dtype {descr:.8}"),
        ));
    };
    let fortran = dict_value(header, "fortran_order")
        .ok_or_else(|| DataError::format(path, "header has no 'fortran_order'"))?;
    if fortran.starts_with("True") {
        return Err(DataError::format(
            path,
            "Fortran-order arrays are not supported",
        ));
    }
    let shape_s = dict_value(header, "shape")
        .ok_or_else(|| DataError::format(path, "header has no 'shape'"))?;
    let inner = shape_s
        .strip_prefix('(')
        .and_then(|s| s.split_once(')'))
        .map(|(inner, _)| inner)
        .ok_or_else(|| DataError::format(path, "bad shape in header"))?;
    let shape: Vec<usize> = inner
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| {
            s.parse::<usize>()
                .map_err(|_| DataError::format(path, format!("bad shape entry {s:?}")))
        })
        .collect::<Result<_>>()?;
    // Checked: a corrupt header must not overflow into a size that happens to match.
    let needed = shape
        .iter()
        .try_fold(elem, |acc: usize, &d| acc.checked_mul(d))
        .ok_or_else(|| DataError::format(path, format!("shape {shape:?} is too large")))?;
    let body = &bytes[hstart + hlen..];
    if body.len() != needed {
        return Err(DataError::format(
            path,
            format!(
                "shape {shape:?} needs {needed} data bytes, file has {}",
                body.len()
            ),
        ));
    }
    let data = match kind {
        'f' => body
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect(),
        'd' => body
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]) as f32)
            .collect(),
        _ => body.iter().map(|&v| f32::from(v)).collect(),
    };
    Ok(NpyArray { shape, data })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Found by the parser fuzzing (`tests/it/fuzz_parsers.rs`): a shape whose product overflows
    /// and a shape without its opening parenthesis panicked instead of being refused.
    #[test]
    fn corrupt_shapes_are_refused_with_the_file_named() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.npy");
        for shape in ["(18446744073709551615, 3)", ")", "(4, 4"] {
            let dict = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape}, }}");
            let mut bytes = MAGIC.to_vec();
            bytes.extend_from_slice(&[1, 0]);
            bytes.extend_from_slice(&(dict.len() as u16).to_le_bytes());
            bytes.extend_from_slice(dict.as_bytes());
            bytes.extend_from_slice(&[0; 16]);
            std::fs::write(&p, &bytes).unwrap();
            let e = read(&p).expect_err(shape).to_string();
            assert!(e.contains("bad.npy") && e.contains("shape"), "{shape}: {e}");
        }
    }

    #[test]
    fn round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("d.npy");
        let data: Vec<f32> = (0..12).map(|i| i as f32 * 0.5).collect();
        write_f32(&p, &[3, 4], &data).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        // Header + data is aligned as numpy writes it.
        assert_eq!((bytes.len() - 48) % HEADER_ALIGN, 0);
        let a = read(&p).unwrap();
        assert_eq!(a.shape, vec![3, 4]);
        assert_eq!(a.data, data);
    }

    #[test]
    fn bad_files() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.npy");
        std::fs::write(&p, b"hello world").unwrap();
        assert!(read(&p).unwrap_err().to_string().contains("bad.npy"));
        write_f32(&p, &[2, 2], &[1.0; 4]).unwrap();
        let mut b = std::fs::read(&p).unwrap();
        b.pop();
        std::fs::write(&p, &b).unwrap();
        assert!(matches!(read(&p), Err(DataError::Format { .. })));
    }
}
