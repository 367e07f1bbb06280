//! Image comparison for golden-image tests, plus contact sheets for review.

use image::{Rgba, RgbaImage};

/// Summary of the difference between two equally sized images.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImageDiff {
    /// Mean absolute channel difference over all pixels and all four channels, 0..255.
    pub mean_abs: f64,
    /// Fraction of pixels whose max channel difference > threshold.
    pub bad_fraction: f64,
    /// Largest single channel difference.
    pub max_abs: u8,
}

/// Why two images could not be compared.
#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    /// The images differ in size, so no pixel correspondence exists.
    #[error("image size mismatch: actual {actual:?}, reference {reference:?}")]
    SizeMismatch {
        /// Width and height of the actual image.
        actual: (u32, u32),
        /// Width and height of the reference image.
        reference: (u32, u32),
    },
}

/// Compares `actual` with `reference`; a pixel is "bad" when any channel
/// differs by more than `pixel_threshold`. Size mismatch is an error.
pub fn compare(
    actual: &RgbaImage,
    reference: &RgbaImage,
    pixel_threshold: u8,
) -> Result<ImageDiff, CompareError> {
    if actual.dimensions() != reference.dimensions() {
        return Err(CompareError::SizeMismatch {
            actual: actual.dimensions(),
            reference: reference.dimensions(),
        });
    }
    let mut sum: u64 = 0;
    let mut bad: u64 = 0;
    let mut max_abs = 0u8;
    for (a, r) in actual.pixels().zip(reference.pixels()) {
        let mut px_max = 0u8;
        for (ca, cr) in a.0.iter().zip(r.0.iter()) {
            let d = ca.abs_diff(*cr);
            sum += u64::from(d);
            px_max = px_max.max(d);
        }
        max_abs = max_abs.max(px_max);
        if px_max > pixel_threshold {
            bad += 1;
        }
    }
    let pixels = u64::from(actual.width()) * u64::from(actual.height());
    if pixels == 0 {
        return Ok(ImageDiff {
            mean_abs: 0.0,
            bad_fraction: 0.0,
            max_abs: 0,
        });
    }
    Ok(ImageDiff {
        mean_abs: sum as f64 / (pixels * 4) as f64,
        bad_fraction: bad as f64 / pixels as f64,
        max_abs,
    })
}

/// Gain applied to differences so small errors become visible.
const DIFF_GAIN: u16 = 8;

/// Amplified per-pixel difference for viewing: |a - r| * 8 per RGB channel on
/// black, opaque. Sizes may differ: the result covers both, and pixels present
/// in only one image are magenta.
pub fn difference_image(actual: &RgbaImage, reference: &RgbaImage) -> RgbaImage {
    let w = actual.width().max(reference.width());
    let h = actual.height().max(reference.height());
    RgbaImage::from_fn(w, h, |x, y| {
        let inside = |img: &RgbaImage| x < img.width() && y < img.height();
        if !(inside(actual) && inside(reference)) {
            return Rgba([255, 0, 255, 255]);
        }
        let a = actual.get_pixel(x, y).0;
        let r = reference.get_pixel(x, y).0;
        let amp = |c: usize| {
            let d = u16::from(a[c].abs_diff(r[c])) * DIFF_GAIN;
            d.min(255) as u8
        };
        // Alpha differences are folded into all channels, since alpha itself is forced opaque.
        let da = (u16::from(a[3].abs_diff(r[3])) * DIFF_GAIN).min(255) as u8;
        Rgba([amp(0).max(da), amp(1).max(da), amp(2).max(da), 255])
    })
}

/// Gap between thumbnails and around the sheet, in pixels.
const SHEET_GAP: u32 = 4;
/// Sheet background (dark grey, so black frames still show their borders).
const SHEET_BG: Rgba<u8> = Rgba([40, 40, 44, 255]);

/// Grid of frames (e.g. every k-th), each scaled down, for DIR/contact_sheet.png.
///
/// Frames are laid out row-major, `columns` per row (at least 1), each scaled to
/// `thumb_width` pixels wide (at least 1) keeping its aspect ratio; rows are as
/// tall as their tallest thumbnail. An empty `frames` gives a 1x1 background image.
pub fn contact_sheet(frames: &[RgbaImage], columns: u32, thumb_width: u32) -> RgbaImage {
    if frames.is_empty() {
        return RgbaImage::from_pixel(1, 1, SHEET_BG);
    }
    let columns = columns.max(1);
    let thumb_width = thumb_width.max(1);
    let thumb_height = |f: &RgbaImage| {
        if f.width() == 0 {
            1
        } else {
            let h = (u64::from(f.height()) * u64::from(thumb_width)).div_ceil(u64::from(f.width()));
            h.clamp(1, u64::from(u32::MAX)) as u32
        }
    };
    let rows: Vec<u32> = frames
        .chunks(columns as usize)
        .map(|row| row.iter().map(thumb_height).max().unwrap_or(1))
        .collect();
    let used_columns = columns.min(frames.len() as u32);
    let width = SHEET_GAP + used_columns * (thumb_width + SHEET_GAP);
    let height = SHEET_GAP + rows.iter().map(|h| h + SHEET_GAP).sum::<u32>();
    let mut sheet = RgbaImage::from_pixel(width, height, SHEET_BG);
    let mut y = SHEET_GAP;
    for (row_frames, row_h) in frames.chunks(columns as usize).zip(&rows) {
        let mut x = SHEET_GAP;
        for f in row_frames {
            if f.width() > 0 && f.height() > 0 {
                let th = thumb_height(f);
                let thumb = if (f.width(), f.height()) == (thumb_width, th) {
                    f.clone()
                } else {
                    image::imageops::resize(
                        f,
                        thumb_width,
                        th,
                        image::imageops::FilterType::Triangle,
                    )
                };
                image::imageops::overlay(&mut sheet, &thumb, i64::from(x), i64::from(y));
            }
            x += thumb_width + SHEET_GAP;
        }
        y += row_h + SHEET_GAP;
    }
    sheet
}

#[cfg(test)]
mod tests {
    use super::*;

    fn solid(w: u32, h: u32, c: [u8; 4]) -> RgbaImage {
        RgbaImage::from_pixel(w, h, Rgba(c))
    }

    #[test]
    fn identical_images_have_no_difference() {
        let a = solid(8, 4, [10, 20, 30, 255]);
        let d = compare(&a, &a, 0).expect("same size");
        assert_eq!(d.mean_abs, 0.0);
        assert_eq!(d.bad_fraction, 0.0);
        assert_eq!(d.max_abs, 0);
    }

    #[test]
    fn difference_statistics() {
        let r = solid(4, 4, [100, 100, 100, 255]);
        let mut a = r.clone();
        // One pixel off by 40 in red, one off by 3 in blue.
        a.put_pixel(0, 0, Rgba([140, 100, 100, 255]));
        a.put_pixel(1, 0, Rgba([100, 100, 103, 255]));
        let d = compare(&a, &r, 5).expect("same size");
        assert_eq!(d.max_abs, 40);
        assert!((d.bad_fraction - 1.0 / 16.0).abs() < 1e-12);
        assert!((d.mean_abs - 43.0 / 64.0).abs() < 1e-12);
        // A higher threshold forgives both pixels; a zero threshold counts both.
        assert_eq!(compare(&a, &r, 40).expect("same size").bad_fraction, 0.0);
        assert!((compare(&a, &r, 0).expect("same size").bad_fraction - 2.0 / 16.0).abs() < 1e-12);
    }

    #[test]
    fn size_mismatch_is_an_error() {
        let err = compare(&solid(4, 4, [0; 4]), &solid(4, 5, [0; 4]), 0);
        assert!(matches!(
            err,
            Err(CompareError::SizeMismatch {
                actual: (4, 4),
                reference: (4, 5)
            })
        ));
    }

    #[test]
    fn difference_image_amplifies_and_marks_missing() {
        let r = solid(2, 2, [100, 100, 100, 255]);
        let mut a = solid(3, 2, [100, 100, 100, 255]);
        a.put_pixel(0, 0, Rgba([110, 100, 90, 255]));
        let d = difference_image(&a, &r);
        assert_eq!(d.dimensions(), (3, 2));
        assert_eq!(d.get_pixel(0, 0).0, [80, 0, 80, 255]);
        assert_eq!(d.get_pixel(1, 1).0, [0, 0, 0, 255]);
        assert_eq!(d.get_pixel(2, 0).0, [255, 0, 255, 255]);
    }

    #[test]
    fn contact_sheet_layout() {
        let frames: Vec<RgbaImage> = (0..5u8)
            .map(|i| solid(40, 20, [i * 50, 0, 0, 255]))
            .collect();
        let sheet = contact_sheet(&frames, 3, 20);
        // 3 columns of 20 px, 2 rows of 10 px, 4 px gaps.
        assert_eq!(sheet.dimensions(), (4 + 3 * 24, 4 + 2 * 14));
        // Centre of the 5th thumbnail (row 1, column 1) carries frame 4's colour.
        let x = 4 + 24 + 10;
        let y = 4 + 14 + 5;
        assert_eq!(sheet.get_pixel(x, y).0, [200, 0, 0, 255]);
        // The unused 6th cell stays background.
        assert_eq!(sheet.get_pixel(4 + 2 * 24 + 10, y).0, SHEET_BG.0);
        // Gaps stay background.
        assert_eq!(sheet.get_pixel(1, 1).0, SHEET_BG.0);
    }

    #[test]
    fn contact_sheet_handles_degenerate_input() {
        assert_eq!(contact_sheet(&[], 4, 64).dimensions(), (1, 1));
        let one = contact_sheet(&[solid(10, 10, [1, 2, 3, 255])], 0, 0);
        assert_eq!(one.dimensions(), (4 + 1 + 4, 4 + 1 + 4));
    }
}
