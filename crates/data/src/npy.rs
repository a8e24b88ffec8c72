//! NumPy `.npy` and `.npz` files, through [`npyz`] (headers, element decoding, writing) and
//! [`zip`] (archives, plain or compressed as `np.savez` / `np.savez_compressed` write them).
//!
//! Read: dtypes `u1`, `f4` and `f8` in either byte order, C or Fortran order (Fortran arrays are
//! transposed to row-major on read), and object arrays whose elements are such arrays, which is
//! how Monodepth2's `gt_depths.npz` stores maps of different sizes. Object arrays are pickled; a
//! small pickle reader that knows only numpy's array layout decodes them and refuses anything
//! else (it never imports or calls anything). Values keep their dtype: an `f8` file reads as
//! [`NpyData::F64`], and [`NpyArray::into_f32`] is the explicit conversion.
//!
//! Written: C-order `f4` arrays ([`write_f32`]) and compressed archives of them ([`write_npz_f32`]).

mod pickle;

use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::Path;

use npyz::WriterBuilder as _;

use crate::error::{DataError, Result};

/// First bytes of every `.npy` file.
const MAGIC: &[u8] = b"\x93NUMPY";
/// numpy's own limit on the header length (`np.load(max_header_size=10000)`): real headers are
/// under 200 bytes, and a corrupt length must not make the reader allocate gigabytes.
const MAX_HEADER_LEN: usize = 10_000;
/// The most uncompressed bytes an `.npz` may declare over all its members, checked before any
/// is decompressed (a few-MB archive can claim gigabytes). KITTI's Eigen `gt_depths.npz`
/// holds 1.3 GB; the limit leaves room for twice that.
pub const MAX_NPZ_BYTES: u64 = 3 << 30;

/// An array read from `.npy` / `.npz`, in row-major (C) order.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    /// Shape as stored.
    pub shape: Vec<usize>,
    /// Values in row-major order, in the file's dtype.
    pub data: NpyData,
}

/// Values of an [`NpyArray`], in the dtype the file stores.
#[derive(Debug, Clone, PartialEq)]
pub enum NpyData {
    /// `u1` (images, masks).
    U8(Vec<u8>),
    /// `f4`.
    F32(Vec<f32>),
    /// `f8`, kept in double precision.
    F64(Vec<f64>),
    /// An object array (dtype `O`) whose elements are numeric arrays.
    Objects(Vec<NpyArray>),
}

impl NpyData {
    /// numpy's name of the dtype (`uint8`, `float32`, `float64`, `object`), for messages.
    pub fn dtype_name(&self) -> &'static str {
        match self {
            NpyData::U8(_) => "uint8",
            NpyData::F32(_) => "float32",
            NpyData::F64(_) => "float64",
            NpyData::Objects(_) => "object",
        }
    }
}

impl NpyArray {
    /// The values as f32, for callers that ask for single precision: `u1` and `f4` exactly,
    /// `f8` rounded to nearest. `None` for object arrays.
    pub fn into_f32(self) -> Option<Vec<f32>> {
        match self.data {
            NpyData::U8(v) => Some(v.into_iter().map(f32::from).collect()),
            NpyData::F32(v) => Some(v),
            NpyData::F64(v) => Some(v.into_iter().map(|x| x as f32).collect()),
            NpyData::Objects(_) => None,
        }
    }
}

/// Reads an `.npy` file (dtypes and orders in the module doc).
pub fn read(path: &Path) -> Result<NpyArray> {
    let file = File::open(path).map_err(|e| DataError::io(path, e))?;
    let len = file.metadata().map_err(|e| DataError::io(path, e))?.len();
    read_array(BufReader::new(file), len, true).map_err(|e| e.at(path, None))
}

/// Reads every array of an `.npz` archive (plain or compressed), in archive order, named as
/// numpy names them (the member name without `.npy`). Members that are not `.npy` are skipped.
pub fn read_npz(path: &Path) -> Result<Vec<(String, NpyArray)>> {
    let file = File::open(path).map_err(|e| DataError::io(path, e))?;
    let mut zip = zip::ZipArchive::new(BufReader::new(file))
        .map_err(|e| DataError::format(path, format!("not a readable .npz (zip) archive: {e}")))?;
    let mut declared = 0u64;
    for i in 0..zip.len() {
        let member = zip
            .by_index_raw(i)
            .map_err(|e| DataError::format(path, format!("zip member {i}: {e}")))?;
        declared = declared.saturating_add(member.size());
    }
    if declared > MAX_NPZ_BYTES {
        return Err(DataError::format(
            path,
            format!(
                "the archive's members declare {declared} bytes uncompressed, above the limit \
                 of {MAX_NPZ_BYTES} bytes (3 GiB); refusing to decompress"
            ),
        ));
    }
    let mut out = Vec::new();
    for i in 0..zip.len() {
        let member = zip
            .by_index(i)
            .map_err(|e| DataError::format(path, format!("zip member {i}: {e}")))?;
        let name = member
            .name()
            .map_err(|e| DataError::format(path, format!("zip member {i}: {e}")))?
            .to_string();
        let Some(key) = name.strip_suffix(".npy") else {
            continue;
        };
        let key = key.to_string();
        let len = member.size();
        // The archive's CRC is checked when the member has been read to its end.
        let array =
            read_array(BufReader::new(member), len, false).map_err(|e| e.at(path, Some(&name)))?;
        out.push((key, array));
    }
    Ok(out)
}

/// Writes a C-order `<f4` array of the given shape, as `np.save` does.
pub fn write_f32(path: &Path, shape: &[usize], data: &[f32]) -> Result<()> {
    check_len(path, shape, data)?;
    let mut bytes = Vec::with_capacity(128 + 4 * data.len());
    write_array(&mut bytes, shape, data).map_err(|e| DataError::io(path, e))?;
    crate::write_atomic(path, &bytes)
}

/// Writes `<f4` arrays into a compressed archive, as `np.savez_compressed(path, name=array, ...)`
/// does: one `<name>.npy` member per array.
pub fn write_npz_f32(path: &Path, arrays: &[(&str, &[usize], &[f32])]) -> Result<()> {
    for (_, shape, data) in arrays {
        check_len(path, shape, data)?;
    }
    create_parent(path)?;
    let file = File::create(path).map_err(|e| DataError::io(path, e))?;
    let mut zip = zip::ZipWriter::new(BufWriter::new(file));
    let options = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        // numpy sets zip64 on every member, so members over 4 GiB work.
        .large_file(true);
    let zip_err = |e: zip::result::ZipError| DataError::format(path, format!("writing zip: {e}"));
    for (name, shape, data) in arrays {
        zip.start_file(format!("{name}.npy"), options)
            .map_err(zip_err)?;
        write_array(&mut zip, shape, data).map_err(|e| DataError::io(path, e))?;
    }
    let mut inner = zip.finish().map_err(zip_err)?;
    inner.flush().map_err(|e| DataError::io(path, e))
}

fn check_len(path: &Path, shape: &[usize], data: &[f32]) -> Result<()> {
    let n: usize = shape.iter().product();
    if n != data.len() {
        return Err(DataError::format(
            path,
            format!("shape {shape:?} needs {n} values, got {}", data.len()),
        ));
    }
    Ok(())
}

fn create_parent(path: &Path) -> Result<()> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| DataError::io(parent, e))?;
    }
    Ok(())
}

fn write_array(w: &mut impl Write, shape: &[usize], data: &[f32]) -> std::io::Result<()> {
    let shape: Vec<u64> = shape.iter().map(|&d| d as u64).collect();
    let mut writer = npyz::WriteOptions::<f32>::new()
        .default_dtype()
        .shape(&shape)
        .writer(w)
        .begin_nd()?;
    writer.extend(data.iter().copied())?;
    writer.finish()
}

/// A read failure before the file (and archive member) is known to the message.
enum ReadError {
    Io(std::io::Error),
    Format(String),
}

impl ReadError {
    fn at(self, path: &Path, member: Option<&str>) -> DataError {
        match (self, member) {
            (ReadError::Io(e), None) => DataError::io(path, e),
            (ReadError::Io(e), Some(m)) => DataError::format(path, format!("member {m}: {e}")),
            (ReadError::Format(msg), None) => DataError::format(path, msg),
            (ReadError::Format(msg), Some(m)) => {
                DataError::format(path, format!("member {m}: {msg}"))
            }
        }
    }
}

impl From<std::io::Error> for ReadError {
    fn from(e: std::io::Error) -> Self {
        ReadError::Io(e)
    }
}

fn bad(msg: impl Into<String>) -> ReadError {
    ReadError::Format(msg.into())
}

/// Reads one `.npy` stream of `len` bytes. `exact`: the stream must end with the data (a file);
/// archive members are only checked for length.
fn read_array(mut r: impl Read, len: u64, exact: bool) -> std::result::Result<NpyArray, ReadError> {
    let header = read_header_bytes(&mut r)?;
    let (shape, fortran, descr) = check_header(&header)?;
    let body_len = len
        .checked_sub(header.len() as u64)
        .ok_or_else(|| bad("truncated .npy (shorter than its header)"))?;
    let header = npyz::NpyHeader::from_reader(&header[..])
        .map_err(|e| bad(format!("bad .npy header: {e}")))?;
    let n: usize = shape.iter().product();
    let array = if descr.type_char() == npyz::TypeChar::Object {
        let items = pickle::read_object_array(&mut r, body_len)
            .map_err(|m| bad(format!("object array (pickle): {m}")))?;
        if items.shape != shape {
            return Err(bad(format!(
                "header says shape {shape:?}, the pickled array has {:?}",
                items.shape
            )));
        }
        items
    } else {
        // Checked in check_header: the product with the item size fits.
        let needed = (n * descr.num_bytes().unwrap_or(0)) as u64;
        if body_len < needed || (exact && body_len != needed) {
            return Err(bad(format!(
                "shape {shape:?} needs {needed} data bytes, file has {body_len}"
            )));
        }
        let file = npyz::NpyFile::with_header(header, &mut r);
        let decode = |e: std::io::Error| ReadError::Format(format!("reading data: {e}"));
        let data = match (descr.type_char(), descr.size_field()) {
            (npyz::TypeChar::Float, 4) => NpyData::F32(file.into_vec().map_err(decode)?),
            (npyz::TypeChar::Float, 8) => NpyData::F64(file.into_vec().map_err(decode)?),
            (npyz::TypeChar::Uint, 1) => NpyData::U8(file.into_vec().map_err(decode)?),
            _ => {
                return Err(bad(format!(
                    "unsupported dtype {descr} (u1, f4, f8 and object arrays are read)"
                )));
            }
        };
        let data = if fortran {
            match data {
                NpyData::F32(v) => NpyData::F32(fortran_to_c(&shape, &v)),
                NpyData::F64(v) => NpyData::F64(fortran_to_c(&shape, &v)),
                NpyData::U8(v) => NpyData::U8(fortran_to_c(&shape, &v)),
                NpyData::Objects(v) => NpyData::Objects(v),
            }
        } else {
            data
        };
        NpyArray { shape, data }
    };
    // Reading to the end lets zip check the member's CRC.
    let mut rest = Vec::new();
    r.take(1 << 20).read_to_end(&mut rest)?;
    if exact && !rest.is_empty() {
        return Err(bad(format!("{} bytes after the data", rest.len())));
    }
    Ok(array)
}

/// The magic, version, length and header text, as one buffer for [`npyz::NpyHeader`].
fn read_header_bytes(r: &mut impl Read) -> std::result::Result<Vec<u8>, ReadError> {
    let mut pre = [0u8; 8];
    read_exact_or(r, &mut pre, "not an .npy file (too short)")?;
    if &pre[..6] != MAGIC {
        return Err(bad("not an .npy file (bad magic)"));
    }
    let mut out = pre.to_vec();
    let hlen = match pre[6] {
        1 => {
            let mut b = [0u8; 2];
            read_exact_or(r, &mut b, "truncated .npy header")?;
            out.extend_from_slice(&b);
            u16::from_le_bytes(b) as usize
        }
        2 | 3 => {
            let mut b = [0u8; 4];
            read_exact_or(r, &mut b, "truncated .npy header")?;
            out.extend_from_slice(&b);
            u32::from_le_bytes(b) as usize
        }
        v => return Err(bad(format!("unsupported .npy version {v}"))),
    };
    if hlen > MAX_HEADER_LEN {
        return Err(bad(format!(
            ".npy header of {hlen} bytes (numpy's limit is {MAX_HEADER_LEN})"
        )));
    }
    let start = out.len();
    out.resize(start + hlen, 0);
    read_exact_or(r, &mut out[start..], "truncated .npy header")?;
    Ok(out)
}

fn read_exact_or(
    r: &mut impl Read,
    buf: &mut [u8],
    msg: &str,
) -> std::result::Result<(), ReadError> {
    r.read_exact(buf).map_err(|e| match e.kind() {
        std::io::ErrorKind::UnexpectedEof => bad(msg),
        _ => ReadError::Io(e),
    })
}

/// Shape, order and dtype from the header dict, with the shape's byte size checked, before
/// npyz sees it (npyz multiplies the dimensions unchecked).
fn check_header(
    header: &[u8],
) -> std::result::Result<(Vec<usize>, bool, npyz::TypeStr), ReadError> {
    use py_literal::Value;
    let text_start = if header[6] == 1 { 10 } else { 12 };
    let text =
        std::str::from_utf8(&header[text_start..]).map_err(|_| bad("non-UTF-8 .npy header"))?;
    let dict = match text.trim_end().parse::<Value>() {
        Ok(Value::Dict(d)) => d,
        _ => return Err(bad(format!("bad .npy header {:?}", clip(text)))),
    };
    let get = |key: &str| {
        dict.iter()
            .find(|(k, _)| matches!(k, Value::String(s) if s == key))
            .map(|(_, v)| v)
            .ok_or_else(|| bad(format!(".npy header has no '{key}'")))
    };
    let descr = match get("descr")? {
        Value::String(s) => s
            .parse::<npyz::TypeStr>()
            .map_err(|e| bad(format!("unsupported dtype {s:?}: {e}")))?,
        other => {
            return Err(bad(format!(
                "unsupported dtype {} (structured arrays are not read)",
                clip(&other.to_string())
            )));
        }
    };
    let fortran = match get("fortran_order")? {
        Value::Boolean(b) => *b,
        _ => return Err(bad("'fortran_order' is not True or False")),
    };
    let Value::Tuple(dims) = get("shape")? else {
        return Err(bad("'shape' is not a tuple"));
    };
    let shape = dims
        .iter()
        .map(|d| match d {
            Value::Integer(i) => usize::try_from(i).ok(),
            _ => None,
        })
        .collect::<Option<Vec<usize>>>()
        .ok_or_else(|| {
            bad(format!(
                "bad shape {}",
                clip(&Value::Tuple(dims.clone()).to_string())
            ))
        })?;
    // Object arrays hold a pickle, not items of a fixed size: only the count is bounded then.
    let item = match descr.type_char() {
        npyz::TypeChar::Object => 1,
        _ => descr.num_bytes().unwrap_or(usize::MAX),
    };
    shape
        .iter()
        .try_fold(item.max(1), |acc, &d| acc.checked_mul(d))
        .ok_or_else(|| bad(format!("shape {shape:?} is too large")))?;
    Ok((shape, fortran, descr))
}

/// At most 80 characters of a corrupt header, for the message.
fn clip(s: &str) -> String {
    s.chars().take(80).collect()
}

/// Row-major copy of `data`, stored column-major (Fortran) with `shape`.
fn fortran_to_c<T: Clone>(shape: &[usize], data: &[T]) -> Vec<T> {
    let n = data.len();
    if shape.len() < 2 || n == 0 {
        return data.to_vec();
    }
    // Fortran strides: the first index is the fastest.
    let mut strides = vec![1usize; shape.len()];
    for k in 1..shape.len() {
        strides[k] = strides[k - 1] * shape[k - 1];
    }
    let mut out = Vec::with_capacity(n);
    let mut idx = vec![0usize; shape.len()];
    let mut off = 0usize;
    for _ in 0..n {
        out.push(data[off].clone());
        // Odometer over C order: the last index is the fastest.
        for k in (0..shape.len()).rev() {
            idx[k] += 1;
            off += strides[k];
            if idx[k] < shape[k] {
                break;
            }
            off -= strides[k] * shape[k];
            idx[k] = 0;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header_file(dict: &str, body: &[u8]) -> Vec<u8> {
        let mut bytes = MAGIC.to_vec();
        bytes.extend_from_slice(&[1, 0]);
        bytes.extend_from_slice(&(dict.len() as u16).to_le_bytes());
        bytes.extend_from_slice(dict.as_bytes());
        bytes.extend_from_slice(body);
        bytes
    }

    /// Found by the parser fuzzing (`tests/it/fuzz_parsers.rs`): a shape whose product overflows
    /// and a shape without its opening parenthesis panicked instead of being refused.
    #[test]
    fn corrupt_shapes_are_refused_with_the_file_named() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.npy");
        for shape in [
            "(18446744073709551615, 3)",
            "(4294967296, 4294967296)",
            ")",
            "(4, 4",
            "(-1, 4)",
        ] {
            let dict = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape}, }}");
            std::fs::write(&p, header_file(&dict, &[0; 16])).unwrap();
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
        assert_eq!((bytes.len() - 48) % 64, 0);
        let a = read(&p).unwrap();
        assert_eq!(a.shape, vec![3, 4]);
        assert_eq!(a.data, NpyData::F32(data));
    }

    #[test]
    fn npz_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("gt.npz");
        let a: Vec<f32> = (0..6).map(|i| i as f32 / 7.0).collect();
        let b = [f32::MAX, f32::MIN_POSITIVE, 0.0, -1.5];
        write_npz_f32(&p, &[("data", &[1, 2, 3], &a), ("b", &[4], &b)]).unwrap();
        let got = read_npz(&p).unwrap();
        assert_eq!(got.len(), 2);
        assert_eq!(got[0].0, "data");
        assert_eq!(got[0].1.shape, vec![1, 2, 3]);
        assert_eq!(got[0].1.data, NpyData::F32(a));
        assert_eq!(got[1].0, "b");
        assert_eq!(got[1].1.data, NpyData::F32(b.to_vec()));
    }

    /// Issue 29: an archive whose member declares 4.3 GB uncompressed (a zip bomb, or a lie) is
    /// refused before anything is decompressed or allocated.
    #[test]
    fn an_archive_declaring_more_than_the_limit_is_refused_before_reading() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bomb.npz");
        write_npz_f32(&p, &[("data", &[2], &[1.0, 2.0])]).unwrap();
        let mut bytes = std::fs::read(&p).unwrap();
        // The central directory entry's 32-bit uncompressed size (offset 24), or its zip64
        // extra field's first 8 bytes, set to 0xFFFF_FFF0.
        let cd = bytes
            .windows(4)
            .position(|w| w == b"PK\x01\x02")
            .expect("central directory");
        let size = u32::from_le_bytes(bytes[cd + 24..cd + 28].try_into().unwrap());
        if size == u32::MAX {
            let name_len = u16::from_le_bytes([bytes[cd + 28], bytes[cd + 29]]) as usize;
            let extra = cd + 46 + name_len;
            assert_eq!(&bytes[extra..extra + 2], &[1, 0], "zip64 extra field");
            bytes[extra + 4..extra + 12].copy_from_slice(&0xFFFF_FFF0u64.to_le_bytes());
        } else {
            bytes[cd + 24..cd + 28].copy_from_slice(&0xFFFF_FFF0u32.to_le_bytes());
        }
        std::fs::write(&p, &bytes).unwrap();
        let e = read_npz(&p).unwrap_err().to_string();
        assert!(
            e.contains("bomb.npz") && e.contains("4294967280 bytes") && e.contains("limit"),
            "{e}"
        );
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
        let e = read(&p).unwrap_err();
        assert!(matches!(e, DataError::Format { .. }), "{e}");
        assert!(
            e.to_string().contains("needs 16 data bytes, file has 15"),
            "{e}"
        );
        b.extend_from_slice(&[0, 0]);
        std::fs::write(&p, &b).unwrap();
        assert!(read(&p).unwrap_err().to_string().contains("file has 17"));
        let dict = "{'descr': '<i8', 'fortran_order': False, 'shape': (1,), }";
        std::fs::write(&p, header_file(dict, &[0; 8])).unwrap();
        let e = read(&p).unwrap_err().to_string();
        assert!(
            e.contains("bad.npy") && e.contains("unsupported dtype <i8"),
            "{e}"
        );
        let z = dir.path().join("bad.npz");
        std::fs::write(&z, b"PK\x03\x04 not really").unwrap();
        let e = read_npz(&z).unwrap_err().to_string();
        assert!(e.contains("bad.npz") && e.contains("zip"), "{e}");
    }

    /// The `p{protocol}.npy` member of the numpy-made fixture, as bytes.
    fn pickled_member(protocol: u8) -> Vec<u8> {
        let path = Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../tests/fixtures/npz/pickle_protocols.npz"
        ));
        let mut zip = zip::ZipArchive::new(File::open(path).unwrap()).unwrap();
        let mut m = zip.by_name(&format!("p{protocol}.npy")).unwrap();
        let mut out = Vec::new();
        m.read_to_end(&mut out).unwrap();
        out
    }

    fn replace(b: &[u8], from: &[u8], to: &[u8]) -> Vec<u8> {
        let at = b.windows(from.len()).position(|w| w == from).unwrap();
        [&b[..at], to, &b[at + from.len()..]].concat()
    }

    /// numpy 1 names the module `numpy.core` (numpy 2: `numpy._core`); both are read.
    #[test]
    fn numpy_1_module_names_are_read() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("np1.npy");
        let b = pickled_member(3);
        std::fs::write(
            &p,
            replace(&b, b"numpy._core.multiarray", b"numpy.core.multiarray"),
        )
        .unwrap();
        let a = read(&p).unwrap();
        assert!(matches!(&a.data, NpyData::Objects(v) if v.len() == 2));
        std::fs::write(&p, &b).unwrap();
        assert_eq!(read(&p).unwrap(), a);
    }

    /// Nothing outside numpy's array layout is imported or called: other globals, opcodes and
    /// calls are refused by name, with the file named.
    #[test]
    fn pickles_other_than_numpy_arrays_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("evil.npy");
        let b = pickled_member(3);
        let cases: [(Vec<u8>, &str); 4] = [
            (
                replace(&b, b"numpy\nndarray\n", b"os\nsystem\n"),
                "global os.system",
            ),
            (
                replace(&b, b"numpy\ndtype\n", b"builtins\neval\n"),
                "global builtins.eval",
            ),
            // REDUCE of `_reconstruct` with a dtype where the ndarray class belongs.
            (
                replace(&b, b"numpy\nndarray\n", b"numpy\ndtype\n"),
                "not part of a numpy",
            ),
            // PERSID ('P'): an opcode numpy never writes.
            (replace(&b, b"\x80\x03", b"\x80\x03P1\n"), "opcode 0x50"),
        ];
        for (bytes, want) in cases {
            std::fs::write(&p, bytes).unwrap();
            let e = read(&p).unwrap_err().to_string();
            assert!(e.contains("evil.npy") && e.contains(want), "{want}: {e}");
        }
    }

    /// Every truncation and a thousand byte flips of each protocol's pickle give an error or
    /// an array, never a panic; deep nesting is not recursed into. (In memory: the file path
    /// in messages is tested above.)
    #[test]
    fn damaged_pickles_never_panic() {
        let parse = |b: &[u8]| read_array(b, b.len() as u64, true).map(drop);
        let mut seed = 0x9E37_79B9_7F4A_7C15u64;
        for protocol in 2..=5 {
            let b = pickled_member(protocol);
            for len in 0..b.len() {
                assert!(parse(&b[..len]).is_err(), "p{protocol} cut at {len}");
            }
            for _ in 0..1000 {
                seed = seed
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let mut m = b.clone();
                let at = 128 + (seed >> 33) as usize % (m.len() - 128);
                m[at] = (seed >> 8) as u8;
                let _ = parse(&m);
            }
        }
        // A million nested one-tuples: refused (not an ndarray) without recursing.
        let dict = "{'descr': '|O', 'fortran_order': False, 'shape': (1,), }";
        let mut body = b"\x80\x02N".to_vec();
        body.extend(std::iter::repeat_n(0x85u8, 1_000_000));
        body.push(b'.');
        let Err(ReadError::Format(e)) = parse(&header_file(dict, &body)) else {
            panic!("nested tuples read as an array");
        };
        assert!(e.contains("a tuple, not an ndarray"), "{e}");
    }

    #[test]
    fn fortran_order_is_transposed_to_row_major() {
        // 2x3 stored column-major: columns (0, 3), (1, 4), (2, 5).
        assert_eq!(
            fortran_to_c(&[2, 3], &[0, 3, 1, 4, 2, 5]),
            vec![0, 1, 2, 3, 4, 5]
        );
        // 2x2x2: value = 4i + 2j + k, stored with i fastest.
        let f: Vec<i32> = (0..8)
            .map(|o| {
                let (i, j, k) = (o % 2, (o / 2) % 2, o / 4);
                4 * i + 2 * j + k
            })
            .collect();
        assert_eq!(fortran_to_c(&[2, 2, 2], &f), (0..8).collect::<Vec<_>>());
    }
}
