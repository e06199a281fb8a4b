//! A one-line text banner across the top of a frame (the untrusted-pose warning of the AR
//! overlay), in a built-in 5 × 7 pixel font so that the overlay needs no font file. Lower case
//! is drawn in capitals; characters outside the font as `?`.

use image::RgbImage;

/// The banner's background and text colours.
pub const BANNER_BACKGROUND: [u8; 3] = [170, 0, 0];
pub const BANNER_TEXT: [u8; 3] = [255, 255, 255];

/// Rows of each glyph, top first, bit 4 the leftmost column.
fn glyph(c: char) -> [u8; 7] {
    match c.to_ascii_uppercase() {
        'A' => [0x0E, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'B' => [0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E],
        'C' => [0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E],
        'D' => [0x1E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x1E],
        'E' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F],
        'F' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10],
        'G' => [0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F],
        'H' => [0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'I' => [0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E],
        'J' => [0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C],
        'K' => [0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11],
        'L' => [0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F],
        'M' => [0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11],
        'N' => [0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11],
        'O' => [0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'P' => [0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10],
        'Q' => [0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D],
        'R' => [0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11],
        'S' => [0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E],
        'T' => [0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04],
        'U' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'V' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04],
        'W' => [0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A],
        'X' => [0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11],
        'Y' => [0x11, 0x11, 0x0A, 0x04, 0x04, 0x04, 0x04],
        'Z' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F],
        '0' => [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E],
        '1' => [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E],
        '2' => [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F],
        '3' => [0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E],
        '4' => [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02],
        '5' => [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E],
        '6' => [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E],
        '7' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08],
        '8' => [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E],
        '9' => [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C],
        ' ' => [0; 7],
        '.' => [0, 0, 0, 0, 0, 0x0C, 0x0C],
        ',' => [0, 0, 0, 0, 0x0C, 0x04, 0x08],
        ':' => [0, 0x0C, 0x0C, 0, 0x0C, 0x0C, 0],
        '-' | '–' | '−' => [0, 0, 0, 0x1F, 0, 0, 0],
        '+' => [0, 0x04, 0x04, 0x1F, 0x04, 0x04, 0],
        '%' => [0x18, 0x19, 0x02, 0x04, 0x08, 0x13, 0x03],
        '°' => [0x0C, 0x12, 0x12, 0x0C, 0, 0, 0],
        '(' => [0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02],
        ')' => [0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08],
        '/' => [0, 0x01, 0x02, 0x04, 0x08, 0x10, 0],
        '=' => [0, 0, 0x1F, 0, 0x1F, 0, 0],
        '<' => [0x02, 0x04, 0x08, 0x10, 0x08, 0x04, 0x02],
        '>' => [0x08, 0x04, 0x02, 0x01, 0x02, 0x04, 0x08],
        '\'' => [0x04, 0x04, 0x08, 0, 0, 0, 0],
        'σ' => [0, 0x0F, 0x12, 0x11, 0x11, 0x11, 0x0E],
        _ => [0x0E, 0x11, 0x01, 0x02, 0x04, 0, 0x04],
    }
}

/// Draw `text` in a banner across the top of `frame`, glyphs scaled so the banner is about 1/20
/// of the frame's height, smaller when the text would not fit the frame's width (at least 1 × 1
/// font pixels; only what does not fit even then is cut: a reason cut mid-word read as another).
/// Returns the banner's height (pixels).
pub fn draw_banner(frame: &mut RgbImage, text: &str) -> u32 {
    let (w, h) = frame.dimensions();
    // A glyph advances 6 font pixels, and the text starts one in.
    let chars = text.chars().count() as u32;
    let fits = w / (6 * chars + 1).max(1);
    let scale = (h / 20 / 9).min(fits).max(1);
    let height = (9 * scale).min(h);
    for y in 0..height {
        for x in 0..w {
            frame.put_pixel(x, y, image::Rgb(BANNER_BACKGROUND));
        }
    }
    let mut x0 = scale;
    for c in text.chars() {
        let rows = glyph(c);
        for (r, bits) in rows.iter().enumerate() {
            for col in 0..5u32 {
                if bits & (0x10 >> col) == 0 {
                    continue;
                }
                for dy in 0..scale {
                    for dx in 0..scale {
                        let (x, y) = (x0 + col * scale + dx, scale + r as u32 * scale + dy);
                        if x < w && y < height {
                            frame.put_pixel(x, y, image::Rgb(BANNER_TEXT));
                        }
                    }
                }
            }
        }
        x0 += 6 * scale;
        if x0 >= w {
            break;
        }
    }
    height
}

/// Outline the box `[x, y, w, h]` (frame pixels) `width` pixels wide in `color`, clipped to the
/// frame.
pub fn draw_box(frame: &mut RgbImage, bbox: [f64; 4], color: [u8; 3], width: u32) {
    let (fw, fh) = frame.dimensions();
    let clamp = |v: f64, hi: u32| v.round().clamp(0.0, hi.saturating_sub(1) as f64) as u32;
    let (x0, y0) = (clamp(bbox[0], fw), clamp(bbox[1], fh));
    let (x1, y1) = (clamp(bbox[0] + bbox[2], fw), clamp(bbox[1] + bbox[3], fh));
    for k in 0..width {
        for x in x0..=x1 {
            for y in [y0.saturating_add(k).min(y1), y1.saturating_sub(k).max(y0)] {
                frame.put_pixel(x, y, image::Rgb(color));
            }
        }
        for y in y0..=y1 {
            for x in [x0.saturating_add(k).min(x1), x1.saturating_sub(k).max(x0)] {
                frame.put_pixel(x, y, image::Rgb(color));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_banner_writes_its_text_on_its_background_only() {
        let mut f = RgbImage::from_pixel(400, 300, image::Rgb([0, 0, 0]));
        let h = draw_banner(&mut f, "POSE NOT TRUSTED");
        assert!(h >= 9);
        let text = f.pixels().filter(|p| p.0 == BANNER_TEXT).count();
        assert!(text > 50, "{text}");
        // Below the banner nothing changed.
        assert!(
            f.enumerate_pixels()
                .filter(|(_, y, _)| *y >= h)
                .all(|(_, _, p)| p.0 == [0, 0, 0])
        );
    }

    /// A reason longer than the frame is wide at the usual size is drawn smaller, whole: its last
    /// glyph's pixels are in the frame.
    #[test]
    fn a_long_reason_is_drawn_smaller_not_cut() {
        let text = "pose not trusted: the model carries no trust calibration";
        let mut f = RgbImage::from_pixel(1920, 1080, image::Rgb([0, 0, 0]));
        let h = draw_banner(&mut f, text);
        let scale = h / 9;
        assert!(scale < 1080 / 20 / 9, "{scale}");
        let n = text.chars().count() as u32;
        // The last glyph, 'n', spans font columns 0–4 of the last cell.
        let last = (scale + (n - 1) * 6 * scale)..(scale + (n - 1) * 6 * scale + 5 * scale);
        assert!(last.end <= 1920);
        assert!(
            f.enumerate_pixels()
                .any(|(x, y, p)| last.contains(&x) && y < h && p.0 == BANNER_TEXT)
        );
    }

    #[test]
    fn a_box_is_outlined_and_clipped() {
        let mut f = RgbImage::from_pixel(50, 40, image::Rgb([0, 0, 0]));
        draw_box(&mut f, [10.0, 10.0, 100.0, 5.0], [0, 255, 0], 1);
        assert_eq!(f.get_pixel(10, 10).0, [0, 255, 0]);
        assert_eq!(f.get_pixel(49, 15).0, [0, 255, 0]);
        assert_eq!(f.get_pixel(20, 12).0, [0, 0, 0]);
    }
}
