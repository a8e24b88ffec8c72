//! In-memory images: 8-bit interleaved RGB as decoded from disk, and the f32 CHW images handed to
//! the networks (RGB in [0, 1], like `torchvision.transforms.ToTensor`).

use std::path::Path;

use crate::error::{DataError, Result};

/// 8-bit RGB image, interleaved `[r, g, b, r, g, b, ...]`, row-major, as PIL holds an `RGB` image.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Rgb8 {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `height * width * 3` bytes.
    pub data: Vec<u8>,
}

/// f32 RGB image in CHW layout with values in [0, 1].
///
/// # Shapes
/// `data` is `[3, height, width]` flattened row-major (channel, then row, then column).
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `3 * height * width` values.
    pub data: Vec<f32>,
}

impl Rgb8 {
    /// A black image.
    pub fn new(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            data: vec![0; width * height * 3],
        }
    }

    /// Decodes a PNG or JPEG file (any colour type is converted to RGB8).
    pub fn load(path: &Path) -> Result<Self> {
        if !path.exists() {
            return Err(DataError::MissingFrame {
                path: path.to_path_buf(),
                needed_by: "image load".into(),
            });
        }
        let img = image::ImageReader::open(path)
            .map_err(|e| DataError::io(path, e))?
            .with_guessed_format()
            .map_err(|e| DataError::io(path, e))?
            .decode()
            .map_err(|source| DataError::Image {
                path: path.to_path_buf(),
                source,
            })?
            .to_rgb8();
        let (w, h) = img.dimensions();
        Ok(Self {
            width: w as usize,
            height: h as usize,
            data: img.into_raw(),
        })
    }

    /// Encodes as PNG (format taken from the extension: `.png` or `.jpg`), creating parent dirs.
    pub fn save(&self, path: &Path) -> Result<()> {
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).map_err(|e| DataError::io(parent, e))?;
        }
        image::save_buffer(
            path,
            &self.data,
            self.width as u32,
            self.height as u32,
            image::ExtendedColorType::Rgb8,
        )
        .map_err(|source| DataError::Image {
            path: path.to_path_buf(),
            source,
        })
    }

    /// Mirror left-right (PIL `FLIP_LEFT_RIGHT`).
    pub fn flip_horizontal(&self) -> Self {
        let mut out = self.clone();
        let w = self.width;
        for y in 0..self.height {
            for x in 0..w {
                let src = (y * w + (w - 1 - x)) * 3;
                let dst = (y * w + x) * 3;
                out.data[dst..dst + 3].copy_from_slice(&self.data[src..src + 3]);
            }
        }
        out
    }

    /// Converts to f32 CHW in [0, 1] (value / 255, as `ToTensor`).
    pub fn to_image(&self) -> Image {
        let n = self.width * self.height;
        let mut data = vec![0.0f32; 3 * n];
        for i in 0..n {
            for c in 0..3 {
                data[c * n + i] = f32::from(self.data[i * 3 + c]) / 255.0;
            }
        }
        Image {
            width: self.width,
            height: self.height,
            data,
        }
    }
}

impl Image {
    /// Number of pixels per channel.
    pub fn pixels(&self) -> usize {
        self.width * self.height
    }

    /// Value of channel `c` at (`x`, `y`).
    pub fn get(&self, c: usize, x: usize, y: usize) -> f32 {
        self.data[c * self.pixels() + y * self.width + x]
    }

    /// Rounds to 8 bits (value * 255, round half away from zero, clamped).
    pub fn to_rgb8(&self) -> Rgb8 {
        let n = self.pixels();
        let mut out = Rgb8::new(self.width, self.height);
        for i in 0..n {
            for c in 0..3 {
                out.data[i * 3 + c] = (self.data[c * n + i].clamp(0.0, 1.0) * 255.0).round() as u8;
            }
        }
        out
    }
}

/// Reads only the header of an image file: `(width, height)`.
pub fn image_size(path: &Path) -> Result<(usize, usize)> {
    if !path.exists() {
        return Err(DataError::MissingFrame {
            path: path.to_path_buf(),
            needed_by: "image size".into(),
        });
    }
    let (w, h) = image::image_dimensions(path).map_err(|source| DataError::Image {
        path: path.to_path_buf(),
        source,
    })?;
    Ok((w as usize, h as usize))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn png_round_trip_and_flip() {
        let dir = tempfile::tempdir().unwrap();
        let mut img = Rgb8::new(5, 3);
        for (i, v) in img.data.iter_mut().enumerate() {
            *v = (i * 7 % 256) as u8;
        }
        let path = dir.path().join("a.png");
        img.save(&path).unwrap();
        let back = Rgb8::load(&path).unwrap();
        assert_eq!(back, img);
        assert_eq!(img.flip_horizontal().flip_horizontal(), img);
        assert_eq!(&img.flip_horizontal().data[0..3], &img.data[12..15]);
        assert_eq!(image_size(&path).unwrap(), (5, 3));
        let f = img.to_image();
        assert_eq!(f.to_rgb8(), img);
    }

    #[test]
    fn corrupt_image_names_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("0000000000.png");
        std::fs::write(&path, b"\x89PNG\r\n\x1a\nthis is not a png").unwrap();
        let err = Rgb8::load(&path).unwrap_err();
        assert!(matches!(err, DataError::Image { .. }), "{err}");
        assert!(err.to_string().contains("0000000000.png"));
    }
}
