//! Writing PyTorch `.pth` files without PyTorch: the zip serialization `torch.save` has used since
//! 1.6, holding a state dict (an `OrderedDict` of names to tensors, plus plain `int` / `bool`
//! entries such as Monodepth2's `height`, `width`, `use_stereo`).
//!
//! # Layout (what `torch.save` writes, minus the random `.data/serialization_id`)
//! ```text
//! <archive>/data.pkl             pickle protocol 2 of the OrderedDict
//! <archive>/.format_version      "1"
//! <archive>/.storage_alignment   "64"
//! <archive>/byteorder            "little"
//! <archive>/data/<i>             raw little-endian bytes of storage i (one per tensor)
//! <archive>/version              "3\n"
//! ```
//! Every record is stored uncompressed with its data 64-byte aligned, as torch's writer does (and
//! `torch.load(..., mmap=True)` needs). A tensor is pickled as torch pickles it:
//! `torch._utils._rebuild_tensor_v2(storage, 0, size, stride, False, OrderedDict())`, the storage
//! a persistent id `('storage', torch.FloatStorage | torch.LongStorage, '<i>', 'cpu', numel)`.
//! The files load with `torch.load` (also with `weights_only=True`) and with burn-store's reader.

use std::io::{Cursor, Write};

use zip::CompressionMethod;
use zip::write::{SimpleFileOptions, ZipWriter};

/// Errors of building a `.pth` file.
#[derive(Debug, thiserror::Error)]
pub enum PthError {
    /// Two entries share a name (a state dict's keys are unique).
    #[error("state dict key {key:?} appears twice")]
    DuplicateKey {
        /// The repeated key.
        key: String,
    },
    /// A tensor's bytes do not match its shape and element type.
    #[error("{key}: {found} bytes, but shape {shape:?} of {dtype:?} needs {expected}")]
    DataSize {
        /// The entry.
        key: String,
        /// The shape.
        shape: Vec<usize>,
        /// The element type.
        dtype: PthDtype,
        /// Bytes the shape needs.
        expected: usize,
        /// Bytes given.
        found: usize,
    },
    /// The archive name is empty or holds a `/`.
    #[error("archive name {0:?} must be non-empty and hold no '/'")]
    ArchiveName(String),
    /// The zip writer failed.
    #[error("writing the zip archive: {0}")]
    Zip(String),
}

/// Element type of a tensor entry.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PthDtype {
    /// `torch.float32` (`FloatStorage`).
    F32,
    /// `torch.int64` (`LongStorage`), e.g. BatchNorm's `num_batches_tracked`.
    I64,
}

impl PthDtype {
    /// Bytes per element.
    pub fn size(self) -> usize {
        match self {
            Self::F32 => 4,
            Self::I64 => 8,
        }
    }

    /// torch's storage class of this type.
    fn storage_class(self) -> &'static str {
        match self {
            Self::F32 => "FloatStorage",
            Self::I64 => "LongStorage",
        }
    }
}

/// A dense, contiguous (row-major) tensor with its raw little-endian bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct PthTensor {
    /// Element type.
    pub dtype: PthDtype,
    /// Shape (empty for a 0-d tensor such as `num_batches_tracked`).
    pub shape: Vec<usize>,
    /// `shape.iter().product() * dtype.size()` bytes, little-endian.
    pub bytes: Vec<u8>,
}

impl PthTensor {
    /// A float32 tensor of `shape` from its values (row-major).
    pub fn f32(shape: Vec<usize>, values: &[f32]) -> Self {
        Self {
            dtype: PthDtype::F32,
            shape,
            bytes: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        }
    }

    /// An int64 tensor of `shape` from its values (row-major).
    pub fn i64(shape: Vec<usize>, values: &[i64]) -> Self {
        Self {
            dtype: PthDtype::I64,
            shape,
            bytes: values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        }
    }

    /// Number of elements (1 for a 0-d tensor).
    pub fn numel(&self) -> usize {
        self.shape.iter().product()
    }
}

/// One value of a state dict.
#[derive(Debug, Clone, PartialEq)]
pub enum PthValue {
    /// A tensor.
    Tensor(PthTensor),
    /// A Python `int`.
    Int(i64),
    /// A Python `bool`.
    Bool(bool),
}

/// A state dict in insertion order (what `OrderedDict` keeps).
pub type StateDict = Vec<(String, PthValue)>;

/// The bytes of a `.pth` file holding `entries` as an `OrderedDict`; `archive` is the zip's
/// top folder (torch uses the file name without its extension).
pub fn pth_bytes(archive: &str, entries: &[(String, PthValue)]) -> Result<Vec<u8>, PthError> {
    if archive.is_empty() || archive.contains('/') {
        return Err(PthError::ArchiveName(archive.to_string()));
    }
    let mut seen = std::collections::HashSet::new();
    for (key, value) in entries {
        if !seen.insert(key.as_str()) {
            return Err(PthError::DuplicateKey { key: key.clone() });
        }
        if let PthValue::Tensor(t) = value {
            let expected = t.numel() * t.dtype.size();
            if t.bytes.len() != expected {
                return Err(PthError::DataSize {
                    key: key.clone(),
                    shape: t.shape.clone(),
                    dtype: t.dtype,
                    expected,
                    found: t.bytes.len(),
                });
            }
        }
    }
    let (pickle, storages) = pickle_state_dict(entries);

    let zip_err = |e: zip::result::ZipError| PthError::Zip(e.to_string());
    let mut zip = ZipWriter::new(Cursor::new(Vec::new()));
    // Stored, 64-byte aligned, a fixed timestamp (1980-01-01, also when another crate turns on
    // zip's `time` feature, which would stamp the current time): equal networks give equal
    // files. Large records switch to zip64 entries, as torch's writer does.
    let options = SimpleFileOptions::default()
        .compression_method(CompressionMethod::Stored)
        .last_modified_time(zip::DateTime::default())
        .with_alignment(64);
    let mut record = |name: String, data: &[u8]| -> Result<(), PthError> {
        let opts = options.large_file(data.len() as u64 >= u32::MAX as u64);
        zip.start_file(name, opts).map_err(zip_err)?;
        zip.write_all(data)
            .map_err(|e| PthError::Zip(e.to_string()))
    };
    record(format!("{archive}/data.pkl"), &pickle)?;
    record(format!("{archive}/.format_version"), b"1")?;
    record(format!("{archive}/.storage_alignment"), b"64")?;
    record(format!("{archive}/byteorder"), b"little")?;
    for (i, bytes) in storages.iter().enumerate() {
        record(format!("{archive}/data/{i}"), bytes)?;
    }
    record(format!("{archive}/version"), b"3\n")?;
    Ok(zip.finish().map_err(zip_err)?.into_inner())
}

/// Pickle opcodes used (protocol 2).
mod op {
    pub const PROTO: u8 = 0x80;
    pub const GLOBAL: u8 = b'c';
    pub const EMPTY_TUPLE: u8 = b')';
    pub const REDUCE: u8 = b'R';
    pub const MARK: u8 = b'(';
    pub const SETITEMS: u8 = b'u';
    pub const BINUNICODE: u8 = b'X';
    pub const BININT: u8 = b'J';
    pub const BININT1: u8 = b'K';
    pub const BININT2: u8 = b'M';
    pub const LONG1: u8 = 0x8a;
    pub const TUPLE: u8 = b't';
    pub const TUPLE1: u8 = 0x85;
    pub const TUPLE2: u8 = 0x86;
    pub const TUPLE3: u8 = 0x87;
    pub const BINPERSID: u8 = b'Q';
    pub const NEWTRUE: u8 = 0x88;
    pub const NEWFALSE: u8 = 0x89;
    pub const STOP: u8 = b'.';
}

/// A pickle stream under construction (no memo: every object is written in full, which the
/// unpicklers accept and keeps the writer simple).
struct Pickler(Vec<u8>);

impl Pickler {
    fn global(&mut self, module: &str, name: &str) {
        self.0.push(op::GLOBAL);
        self.0
            .extend_from_slice(format!("{module}\n{name}\n").as_bytes());
    }

    fn str(&mut self, s: &str) {
        self.0.push(op::BINUNICODE);
        self.0.extend_from_slice(&(s.len() as u32).to_le_bytes());
        self.0.extend_from_slice(s.as_bytes());
    }

    /// An `int` the way Python's pickler chooses the opcode.
    fn int(&mut self, v: i64) {
        if (0..256).contains(&v) {
            self.0.extend_from_slice(&[op::BININT1, v as u8]);
        } else if (0..65536).contains(&v) {
            self.0.push(op::BININT2);
            self.0.extend_from_slice(&(v as u16).to_le_bytes());
        } else if i32::try_from(v).is_ok() {
            self.0.push(op::BININT);
            self.0.extend_from_slice(&(v as i32).to_le_bytes());
        } else {
            // LONG1: the shortest two's-complement little-endian form.
            let mut bytes = v.to_le_bytes().to_vec();
            while bytes.len() > 1 {
                let (last, prev) = (bytes[bytes.len() - 1], bytes[bytes.len() - 2]);
                let redundant =
                    (last == 0 && prev & 0x80 == 0) || (last == 0xff && prev & 0x80 != 0);
                if !redundant {
                    break;
                }
                bytes.pop();
            }
            self.0.extend_from_slice(&[op::LONG1, bytes.len() as u8]);
            self.0.extend_from_slice(&bytes);
        }
    }

    fn bool(&mut self, v: bool) {
        self.0.push(if v { op::NEWTRUE } else { op::NEWFALSE });
    }

    /// A tuple of ints (a size or a stride).
    fn int_tuple(&mut self, values: &[usize]) {
        if values.is_empty() {
            self.0.push(op::EMPTY_TUPLE);
            return;
        }
        if values.len() > 3 {
            self.0.push(op::MARK);
        }
        for &v in values {
            self.int(v as i64);
        }
        self.0.push(match values.len() {
            1 => op::TUPLE1,
            2 => op::TUPLE2,
            3 => op::TUPLE3,
            _ => op::TUPLE,
        });
    }

    /// `collections.OrderedDict()`.
    fn empty_ordered_dict(&mut self) {
        self.global("collections", "OrderedDict");
        self.0.extend_from_slice(&[op::EMPTY_TUPLE, op::REDUCE]);
    }

    /// `_rebuild_tensor_v2(storage i, 0, size, contiguous stride, False, OrderedDict())`.
    fn tensor(&mut self, t: &PthTensor, storage: usize) {
        self.global("torch._utils", "_rebuild_tensor_v2");
        self.0.push(op::MARK);
        // The persistent id torch's `persistent_id` gives a typed storage.
        self.0.push(op::MARK);
        self.str("storage");
        self.global("torch", t.dtype.storage_class());
        self.str(&storage.to_string());
        self.str("cpu");
        self.int(t.numel() as i64);
        self.0.extend_from_slice(&[op::TUPLE, op::BINPERSID]);
        self.int(0);
        self.int_tuple(&t.shape);
        let mut stride = vec![1usize; t.shape.len()];
        for d in (0..t.shape.len().saturating_sub(1)).rev() {
            stride[d] = stride[d + 1] * t.shape[d + 1];
        }
        self.int_tuple(&stride);
        self.bool(false);
        self.empty_ordered_dict();
        self.0.extend_from_slice(&[op::TUPLE, op::REDUCE]);
    }
}

/// The pickle of the `OrderedDict` and the storages its tensors refer to, in order.
fn pickle_state_dict(entries: &[(String, PthValue)]) -> (Vec<u8>, Vec<&[u8]>) {
    let mut p = Pickler(vec![op::PROTO, 2]);
    let mut storages = Vec::new();
    p.empty_ordered_dict();
    if !entries.is_empty() {
        p.0.push(op::MARK);
        for (key, value) in entries {
            p.str(key);
            match value {
                PthValue::Tensor(t) => {
                    p.tensor(t, storages.len());
                    storages.push(t.bytes.as_slice());
                }
                PthValue::Int(v) => p.int(*v),
                PthValue::Bool(v) => p.bool(*v),
            }
        }
        p.0.push(op::SETITEMS);
    }
    p.0.push(op::STOP);
    (p.0, storages)
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::store::pytorch_reader::{PickleValue, PytorchReader};

    fn sample() -> StateDict {
        vec![
            (
                "a.weight".into(),
                PthValue::Tensor(PthTensor::f32(
                    vec![2, 3],
                    &[1.0, -2.0, 3.5, 0.0, 5.0, 6.25],
                )),
            ),
            (
                "a.num_batches_tracked".into(),
                PthValue::Tensor(PthTensor::i64(vec![], &[1000])),
            ),
            (
                "b.bias".into(),
                PthValue::Tensor(PthTensor::f32(vec![5], &[0.5; 5])),
            ),
            ("height".into(), PthValue::Int(192)),
            ("width".into(), PthValue::Int(70000)),
            ("big".into(), PthValue::Int(-(1 << 40))),
            ("use_stereo".into(), PthValue::Bool(true)),
        ]
    }

    #[test]
    fn burn_store_reads_back_tensors_and_plain_values() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("sample.pth");
        std::fs::write(&path, pth_bytes("sample", &sample()).expect("bytes")).expect("write");
        let reader = PytorchReader::new(&path).expect("readable");
        let mut keys = reader.keys();
        keys.sort();
        assert_eq!(keys, ["a.num_batches_tracked", "a.weight", "b.bias"]);
        let w = reader.get("a.weight").expect("a.weight");
        assert_eq!(w.shape().to_vec(), vec![2, 3]);
        let bytes = w.read().expect("data");
        let v: Vec<f32> = bytes
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        assert_eq!(v, [1.0, -2.0, 3.5, 0.0, 5.0, 6.25]);
        let n = reader.get("a.num_batches_tracked").expect("counter");
        assert!(n.shape().is_empty());
        assert_eq!(n.read().expect("data").to_vec(), 1000i64.to_le_bytes());
        let PickleValue::Dict(d) = PytorchReader::read_pickle_data(&path, None).expect("pickle")
        else {
            panic!("not a dict");
        };
        assert!(matches!(d.get("height"), Some(PickleValue::Int(192))));
        assert!(matches!(d.get("width"), Some(PickleValue::Int(70000))));
        assert!(matches!(d.get("big"), Some(PickleValue::Int(v)) if *v == -(1 << 40)));
        assert!(matches!(d.get("use_stereo"), Some(PickleValue::Bool(true))));
    }

    #[test]
    fn records_are_aligned_and_stored_like_torch_writes_them() {
        let bytes = pth_bytes("enc", &sample()).expect("bytes");
        let mut zip = zip::ZipArchive::new(Cursor::new(bytes)).expect("a zip");
        let names: Vec<String> = (0..zip.len())
            .map(|i| {
                zip.by_index(i)
                    .expect("entry")
                    .name()
                    .expect("utf-8")
                    .to_string()
            })
            .collect();
        assert_eq!(
            names,
            [
                "enc/data.pkl",
                "enc/.format_version",
                "enc/.storage_alignment",
                "enc/byteorder",
                "enc/data/0",
                "enc/data/1",
                "enc/data/2",
                "enc/version"
            ]
        );
        for i in 0..zip.len() {
            let f = zip.by_index(i).expect("entry");
            assert_eq!(f.compression(), CompressionMethod::Stored);
            assert_eq!(f.data_start().expect("offset") % 64, 0, "{:?}", f.name());
        }
    }

    #[test]
    fn bad_entries_are_refused() {
        let mut dup = sample();
        dup.push(("height".into(), PthValue::Int(1)));
        assert!(matches!(
            pth_bytes("x", &dup),
            Err(PthError::DuplicateKey { key }) if key == "height"
        ));
        let short = vec![(
            "t".into(),
            PthValue::Tensor(PthTensor {
                dtype: PthDtype::F32,
                shape: vec![2],
                bytes: vec![0; 4],
            }),
        )];
        assert!(matches!(
            pth_bytes("x", &short),
            Err(PthError::DataSize {
                expected: 8,
                found: 4,
                ..
            })
        ));
        assert!(matches!(
            pth_bytes("a/b", &[]),
            Err(PthError::ArchiveName(_))
        ));
    }
}
