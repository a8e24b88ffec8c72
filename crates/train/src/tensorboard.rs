//! TensorBoard event files (`events.out.tfevents.*`) in the run folder, so `tensorboard --logdir
//! runs/` (and W&B or MLflow, which ingest them) show a run as they show Monodepth2's.
//!
//! The format is small and stable: a file of TFRecords, each `u64` length, masked CRC-32C of the
//! length, the bytes of one `Event` protocol buffer and their masked CRC-32C. The first event
//! carries `file_version = "brain.Event:2"`; the others one `Summary` of scalars or PNG images,
//! or the `SessionLog` that marks a resume.
//! Only the protobuf fields written here are encoded (field numbers from TensorFlow's
//! `event.proto` and `summary.proto`). `tests/fixtures/make_tfevents_fixture.py` writes the same
//! events with the `tensorboard` package's own writer; the test compares the bytes.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{Result, TrainError};
use crate::metrics::StepRecord;
use crate::validate::SplitScore;

/// Appends events to one event file.
#[derive(Debug)]
pub struct EventWriter {
    path: PathBuf,
    file: std::fs::File,
}

impl EventWriter {
    /// Creates `dir/events.out.tfevents.<unix seconds>.baseboost` (a resumed run starts a new
    /// file beside the old ones: TensorBoard reads them all) and writes the version event.
    pub fn create(dir: &Path, wall_time: f64) -> Result<Self> {
        let stem = format!("events.out.tfevents.{}.baseboost", wall_time as u64);
        let mut name = stem.clone();
        // Two writers within one second (a quick resume) must not share a file.
        let mut n = 1;
        while dir.join(&name).exists() {
            name = format!("{stem}.{n}");
            n += 1;
        }
        let path = dir.join(name);
        let file = std::fs::OpenOptions::new()
            .create_new(true)
            .write(true)
            .open(&path)
            .map_err(|e| TrainError::io(&path, e))?;
        let mut w = Self { path, file };
        let mut event = event_header(wall_time, 0);
        put_bytes(&mut event, 3, b"brain.Event:2");
        w.record(&event)?;
        Ok(w)
    }

    /// Marks a resume at `first_step` (`SessionLog.START`): TensorBoard then drops what an
    /// earlier file logged from that step on, as the run trains those steps again.
    pub fn session_start(&mut self, wall_time: f64, first_step: u64) -> Result<()> {
        // `SessionLog.status` (field 1) = START (1); the log is `Event.session_log` (field 7).
        let mut log = Vec::new();
        put_key(&mut log, 1, 0);
        put_varint(&mut log, 1);
        let mut event = event_header(wall_time, first_step);
        put_bytes(&mut event, 7, &log);
        self.record(&event)
    }

    /// Writes scalars `(tag, value)` at `step` as one event.
    pub fn scalars(&mut self, wall_time: f64, step: u64, values: &[(&str, f64)]) -> Result<()> {
        let mut summary = Vec::new();
        for (tag, v) in values {
            let mut value = Vec::new();
            put_bytes(&mut value, 1, tag.as_bytes());
            // simple_value is a float32 in the proto.
            put_key(&mut value, 2, 5);
            value.extend_from_slice(&(*v as f32).to_le_bytes());
            put_bytes(&mut summary, 1, &value);
        }
        self.summary(wall_time, step, &summary)
    }

    /// Writes one PNG image (`height` x `width`, `channels` 1, 3 or 4) under `tag` at `step`.
    pub fn image(
        &mut self,
        wall_time: f64,
        step: u64,
        tag: &str,
        (height, width, channels): (u32, u32, u32),
        png: &[u8],
    ) -> Result<()> {
        let mut image = Vec::new();
        for (field, v) in [(1, height), (2, width), (3, channels)] {
            put_key(&mut image, field, 0);
            put_varint(&mut image, u64::from(v));
        }
        put_bytes(&mut image, 4, png);
        let mut value = Vec::new();
        put_bytes(&mut value, 1, tag.as_bytes());
        put_bytes(&mut value, 4, &image);
        let mut summary = Vec::new();
        put_bytes(&mut summary, 1, &value);
        self.summary(wall_time, step, &summary)
    }

    /// A training step's scalars: the total loss and, per active scale (`scales`, in the
    /// order of the record's per-scale lists), its photometric and smoothness terms; learning
    /// rate, τ, the automask share, the collapse signals and the step time.
    pub fn step(&mut self, r: &StepRecord, scales: &[usize]) -> Result<()> {
        let mut values: Vec<(String, f64)> = vec![
            ("loss/total".into(), f64::from(r.loss)),
            ("train/learning_rate".into(), r.lr),
            ("train/tau".into(), r.tau),
            ("train/automask_share".into(), f64::from(r.automask_share)),
            (
                "train/depth_limit_share".into(),
                r.signals.depth_limit_share,
            ),
            ("train/disp_spread".into(), r.signals.disp_spread),
            ("time/step_ms".into(), r.step_ms),
        ];
        for (i, &s) in scales.iter().enumerate() {
            for (name, list) in [
                ("loss", &r.loss_per_scale),
                ("photometric", &r.photometric),
                ("smoothness", &r.smoothness),
            ] {
                if let Some(&v) = list.get(i) {
                    values.push((format!("{name}/scale_{s}"), f64::from(v)));
                }
            }
        }
        let values: Vec<(&str, f64)> = values.iter().map(|(t, v)| (t.as_str(), *v)).collect();
        self.scalars(r.wall_time, r.step as u64, &values)
    }

    /// A validation's metrics (`val/…`, the constant floor's AbsRel beside them) and its
    /// previews as magma disparity images (`val/disp_<i>`), at the global `step`.
    pub fn validation(&mut self, wall_time: f64, step: u64, score: &SplitScore) -> Result<()> {
        let (m, f) = (&score.model, &score.constant_floor);
        self.scalars(
            wall_time,
            step,
            &[
                ("val/abs_rel", m.abs_rel),
                ("val/sq_rel", m.sq_rel),
                ("val/rmse", m.rmse),
                ("val/rmse_log", m.rmse_log),
                ("val/a1", m.a1),
                ("val/a2", m.a2),
                ("val/a3", m.a3),
                ("val/floor_abs_rel", f.abs_rel),
                ("val/depth_limit_share", score.signals.depth_limit_share),
                ("val/disp_spread", score.signals.disp_spread),
            ],
        )?;
        for (i, disp) in score.previews.iter().enumerate() {
            let img = eval::colormap::colorize(disp);
            let dims = (img.height(), img.width(), 3);
            let mut png = Vec::new();
            image::DynamicImage::ImageRgb8(img)
                .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
                .map_err(|e| TrainError::io(&self.path, e))?;
            self.image(wall_time, step, &format!("val/disp_{i}"), dims, &png)?;
        }
        Ok(())
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn summary(&mut self, wall_time: f64, step: u64, summary: &[u8]) -> Result<()> {
        let mut event = event_header(wall_time, step);
        put_bytes(&mut event, 5, summary);
        self.record(&event)
    }

    /// One TFRecord, flushed so that a live TensorBoard sees it and a kill loses nothing.
    fn record(&mut self, data: &[u8]) -> Result<()> {
        let len = (data.len() as u64).to_le_bytes();
        let mut out = Vec::with_capacity(data.len() + 16);
        out.extend_from_slice(&len);
        out.extend_from_slice(&masked_crc32c(&len).to_le_bytes());
        out.extend_from_slice(data);
        out.extend_from_slice(&masked_crc32c(data).to_le_bytes());
        self.file
            .write_all(&out)
            .and_then(|()| self.file.flush())
            .map_err(|e| TrainError::io(&self.path, e))
    }
}

/// `Event.wall_time` (field 1, double) and `Event.step` (field 2, int64; left out when 0, as
/// proto3 does).
fn event_header(wall_time: f64, step: u64) -> Vec<u8> {
    let mut event = Vec::new();
    put_key(&mut event, 1, 1);
    event.extend_from_slice(&wall_time.to_le_bytes());
    if step != 0 {
        put_key(&mut event, 2, 0);
        put_varint(&mut event, step);
    }
    event
}

fn put_varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

/// A field key: number and wire type (0 varint, 1 64-bit, 2 length-delimited, 5 32-bit).
fn put_key(out: &mut Vec<u8>, field: u32, wire: u8) {
    put_varint(out, (u64::from(field) << 3) | u64::from(wire));
}

fn put_bytes(out: &mut Vec<u8>, field: u32, bytes: &[u8]) {
    put_key(out, field, 2);
    put_varint(out, bytes.len() as u64);
    out.extend_from_slice(bytes);
}

/// CRC-32C (Castagnoli, reflected polynomial 0x82F63B78), bitwise: records are small.
fn crc32c(data: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in data {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 == 1 {
                (crc >> 1) ^ 0x82F6_3B78
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

/// TFRecord's masking of a CRC (so that a CRC of data holding CRCs stays well spread).
fn masked_crc32c(data: &[u8]) -> u32 {
    let crc = crc32c(data);
    (crc.rotate_right(15)).wrapping_add(0xa282_ead8)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32c_matches_the_standard_check_value() {
        // The check value of CRC-32C (RFC 3720, appendix B.4).
        assert_eq!(crc32c(b"123456789"), 0xE306_9283);
        assert_eq!(crc32c(&[0u8; 32]), 0x8A91_36AA);
    }

    #[test]
    fn events_match_the_tensorboard_writer_byte_for_byte() {
        let fixtures =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/tensorboard");
        let expected = std::fs::read(fixtures.join("expected.tfevents")).expect("fixture");
        let png = std::fs::read(fixtures.join("image.png")).expect("fixture");
        let dir = tempfile::tempdir().unwrap();
        let mut w = EventWriter::create(dir.path(), 1_700_000_000.25).unwrap();
        w.scalars(1_700_000_001.5, 1, &[("loss/total", 0.125), ("lr", 5e-4)])
            .unwrap();
        w.scalars(1_700_000_002.75, 300, &[("val/abs_rel", 0.3)])
            .unwrap();
        w.image(1_700_000_003.0, 300, "val/disp_0", (2, 3, 3), &png)
            .unwrap();
        w.session_start(1_700_000_004.0, 201).unwrap();
        assert_eq!(
            w.path().file_name().unwrap().to_str().unwrap(),
            "events.out.tfevents.1700000000.baseboost"
        );
        let written = std::fs::read(w.path()).unwrap();
        assert_eq!(written.len(), expected.len());
        assert!(written == expected, "event bytes differ from tensorboard's");
        // A second writer in the same second gets its own file.
        let w2 = EventWriter::create(dir.path(), 1_700_000_000.5).unwrap();
        assert_ne!(w2.path(), w.path());
    }
}
