//! RGB8 images: what the renderer returns and reports are made of.

use std::path::Path;

/// An 8-bit RGB image, rows top to bottom.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RgbImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height * 3` bytes.
    pub data: Vec<u8>,
}

/// Why an image could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum ImageFileError {
    /// Encoding or I/O failed.
    #[error("{}: cannot write the image: {cause} (fix: a writable file name ending in .png)", path.display())]
    Write {
        /// The file.
        path: std::path::PathBuf,
        /// The cause (shown in the message, not repeated as a source).
        cause: image::ImageError,
    },
    /// Decoding or I/O failed.
    #[error("{}: cannot read the PNG: {cause}", path.display())]
    Read {
        /// The file.
        path: std::path::PathBuf,
        /// The cause (shown in the message, not repeated as a source).
        cause: image::ImageError,
    },
}

impl RgbImage {
    /// A filled image.
    pub fn new(width: u32, height: u32, fill: [u8; 3]) -> Self {
        let mut data = Vec::with_capacity((width * height * 3) as usize);
        for _ in 0..width * height {
            data.extend_from_slice(&fill);
        }
        RgbImage {
            width,
            height,
            data,
        }
    }

    /// The pixel at (x, y).
    pub fn get(&self, x: u32, y: u32) -> [u8; 3] {
        let i = ((y * self.width + x) * 3) as usize;
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }

    /// Sets the pixel at (x, y); ignores points outside.
    pub fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x < 0 || y < 0 || x >= self.width as i64 || y >= self.height as i64 {
            return;
        }
        let i = ((y as u32 * self.width + x as u32) * 3) as usize;
        self.data[i..i + 3].copy_from_slice(&c);
    }

    /// Writes a PNG.
    pub fn save_png(&self, path: &Path) -> Result<(), ImageFileError> {
        image::save_buffer(
            path,
            &self.data,
            self.width,
            self.height,
            image::ExtendedColorType::Rgb8,
        )
        .map_err(|cause| ImageFileError::Write {
            path: path.to_path_buf(),
            cause,
        })
    }

    /// Reads a PNG (converted to RGB8).
    pub fn load_png(path: &Path) -> Result<Self, ImageFileError> {
        let img = image::open(path).map_err(|cause| ImageFileError::Read {
            path: path.to_path_buf(),
            cause,
        })?;
        let rgb = img.to_rgb8();
        Ok(RgbImage {
            width: rgb.width(),
            height: rgb.height(),
            data: rgb.into_raw(),
        })
    }

    /// Images side by side, top-aligned, on a background colour.
    pub fn hstack(images: &[&RgbImage], gap: u32, background: [u8; 3]) -> RgbImage {
        let w = images.iter().map(|i| i.width).sum::<u32>()
            + gap * images.len().saturating_sub(1) as u32;
        let h = images.iter().map(|i| i.height).max().unwrap_or(0);
        let mut out = RgbImage::new(w, h, background);
        let mut x0 = 0;
        for img in images {
            for y in 0..img.height {
                let src =
                    &img.data[(y * img.width * 3) as usize..((y + 1) * img.width * 3) as usize];
                let d = ((y * w + x0) * 3) as usize;
                out.data[d..d + src.len()].copy_from_slice(src);
            }
            x0 += img.width + gap;
        }
        out
    }

    /// Nearest-neighbour scaling to `width x height`.
    pub fn resized(&self, width: u32, height: u32) -> RgbImage {
        let mut out = RgbImage::new(width.max(1), height.max(1), [0, 0, 0]);
        for y in 0..out.height {
            let sy = (y as u64 * self.height as u64 / out.height as u64) as u32;
            for x in 0..out.width {
                let sx = (x as u64 * self.width as u64 / out.width as u64) as u32;
                let p = self.get(sx.min(self.width - 1), sy.min(self.height - 1));
                out.put(x as i64, y as i64, p);
            }
        }
        out
    }

    /// Largest per-channel difference and mean absolute difference to another image of the same size.
    pub fn difference(&self, other: &RgbImage) -> Option<(u8, f64)> {
        if self.width != other.width || self.height != other.height {
            return None;
        }
        let mut max = 0u8;
        let mut sum = 0u64;
        for (a, b) in self.data.iter().zip(&other.data) {
            let d = a.abs_diff(*b);
            max = max.max(d);
            sum += d as u64;
        }
        Some((max, sum as f64 / self.data.len().max(1) as f64))
    }
}
