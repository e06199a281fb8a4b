//! The sequence parameter set (H.264 §7.3.2.1.1, with the VUI of Annex E.1.1) up to the colour
//! description: enough to know a stream's frame size, chroma format, bit depth and YCbCr
//! matrix before the decoder allocates anything.

use super::colour::{ColourSpace, Matrix};

/// What this crate reads from an SPS.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sps {
    pub profile_idc: u8,
    /// 0 monochrome, 1 4:2:0, 2 4:2:2, 3 4:4:4.
    pub chroma_format_idc: u32,
    pub bit_depth_luma: u32,
    pub bit_depth_chroma: u32,
    /// False for interlaced coding (fields or MBAFF).
    pub frame_mbs_only: bool,
    /// Macroblocks per frame.
    pub macroblocks: u64,
    /// The frame size after cropping.
    pub width: u64,
    pub height: u64,
    pub colour: ColourSpace,
}

/// Parse an SPS NAL unit (with its one-byte header).
pub fn parse_sps(nal: &[u8]) -> Result<Sps, String> {
    if nal.first().map(|b| b & 0x1F) != Some(super::nal::NAL_SPS) {
        return Err("not a sequence parameter set".into());
    }
    let rbsp = unescape(&nal[1..]);
    let mut r = BitReader::new(&rbsp);
    let profile_idc = r.bits(8)? as u8;
    r.bits(8)?; // constraint flags
    r.bits(8)?; // level_idc
    r.ue()?; // seq_parameter_set_id
    let (mut chroma_format_idc, mut bit_depth_luma, mut bit_depth_chroma) = (1, 8, 8);
    if matches!(
        profile_idc,
        100 | 110 | 122 | 244 | 44 | 83 | 86 | 118 | 128 | 138 | 139 | 134 | 135
    ) {
        chroma_format_idc = r.ue()?;
        if chroma_format_idc > 3 {
            return Err(format!(
                "chroma_format_idc {chroma_format_idc} is out of range"
            ));
        }
        if chroma_format_idc == 3 {
            r.bits(1)?; // separate_colour_plane_flag
        }
        bit_depth_luma = r.ue()? + 8;
        bit_depth_chroma = r.ue()? + 8;
        r.bits(1)?; // qpprime_y_zero_transform_bypass_flag
        if r.bits(1)? == 1 {
            let lists = if chroma_format_idc == 3 { 12 } else { 8 };
            for i in 0..lists {
                if r.bits(1)? == 1 {
                    skip_scaling_list(&mut r, if i < 6 { 16 } else { 64 })?;
                }
            }
        }
    }
    r.ue()?; // log2_max_frame_num_minus4
    match r.ue()? {
        0 => {
            r.ue()?; // log2_max_pic_order_cnt_lsb_minus4
        }
        1 => {
            r.bits(1)?; // delta_pic_order_always_zero_flag
            r.se()?; // offset_for_non_ref_pic
            r.se()?; // offset_for_top_to_bottom_field
            let n = r.ue()?;
            if n > 255 {
                return Err(format!(
                    "{n} reference frames in the POC cycle (at most 255)"
                ));
            }
            for _ in 0..n {
                r.se()?;
            }
        }
        2 => {}
        t => return Err(format!("pic_order_cnt_type {t} is out of range")),
    }
    r.ue()?; // max_num_ref_frames
    r.bits(1)?; // gaps_in_frame_num_value_allowed_flag
    let width_mbs = r.ue()? as u64 + 1;
    let height_map_units = r.ue()? as u64 + 1;
    let frame_mbs_only = r.bits(1)? == 1;
    if !frame_mbs_only {
        r.bits(1)?; // mb_adaptive_frame_field_flag
    }
    r.bits(1)?; // direct_8x8_inference_flag
    let height_mbs = height_map_units * if frame_mbs_only { 1 } else { 2 };
    let (mut width, mut height) = (width_mbs * 16, height_mbs * 16);
    if r.bits(1)? == 1 {
        // Crop units (Table 6-1 and equations 7-19 to 7-22).
        let (sub_w, sub_h) = match chroma_format_idc {
            1 => (2, 2),
            2 => (2, 1),
            _ => (1, 1),
        };
        let (unit_x, unit_y) = if chroma_format_idc == 0 {
            (1, 2 - frame_mbs_only as u64)
        } else {
            (sub_w, sub_h * (2 - frame_mbs_only as u64))
        };
        let (l, rt, t, b) = (
            r.ue()? as u64,
            r.ue()? as u64,
            r.ue()? as u64,
            r.ue()? as u64,
        );
        let (cx, cy) = (unit_x * (l + rt), unit_y * (t + b));
        if cx >= width || cy >= height {
            return Err("the cropping window is empty".into());
        }
        width -= cx;
        height -= cy;
    }
    let mut colour = ColourSpace::default();
    if r.bits(1)? == 1 {
        // vui_parameters(): only up to the colour description.
        if r.bits(1)? == 1 && r.bits(8)? == 255 {
            r.bits(16)?; // sar_width
            r.bits(16)?; // sar_height
        }
        if r.bits(1)? == 1 {
            r.bits(1)?; // overscan_appropriate_flag
        }
        if r.bits(1)? == 1 {
            r.bits(3)?; // video_format
            colour.full_range = r.bits(1)? == 1;
            if r.bits(1)? == 1 {
                r.bits(8)?; // colour_primaries
                r.bits(8)?; // transfer_characteristics
                colour.matrix = Matrix::from_code(r.bits(8)? as u8);
            }
        }
    }
    Ok(Sps {
        profile_idc,
        chroma_format_idc,
        bit_depth_luma,
        bit_depth_chroma,
        frame_mbs_only,
        macroblocks: width_mbs * height_mbs,
        width,
        height,
        colour,
    })
}

/// §7.3.2.1.1.1: the delta-coded scaling list is read only to be skipped.
fn skip_scaling_list(r: &mut BitReader<'_>, size: usize) -> Result<(), String> {
    let (mut last, mut next) = (8i64, 8i64);
    for _ in 0..size {
        if next != 0 {
            next = (last + r.se()? + 256).rem_euclid(256);
        }
        last = if next == 0 { last } else { next };
    }
    Ok(())
}

/// The RBSP of a NAL unit's payload: every `00 00 03` loses its emulation-prevention `03`.
fn unescape(payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(payload.len());
    let mut zeros = 0;
    for &b in payload {
        if zeros >= 2 && b == 3 {
            zeros = 0;
            continue;
        }
        zeros = if b == 0 { zeros + 1 } else { 0 };
        out.push(b);
    }
    out
}

struct BitReader<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> BitReader<'a> {
    fn new(data: &'a [u8]) -> Self {
        BitReader { data, pos: 0 }
    }

    fn bits(&mut self, n: u32) -> Result<u32, String> {
        let mut v = 0u32;
        for _ in 0..n {
            let byte = *self
                .data
                .get(self.pos / 8)
                .ok_or("the sequence parameter set ends early")?;
            v = (v << 1) | ((byte >> (7 - self.pos % 8)) & 1) as u32;
            self.pos += 1;
        }
        Ok(v)
    }

    /// Unsigned Exp-Golomb (§9.1).
    fn ue(&mut self) -> Result<u32, String> {
        let mut zeros = 0;
        while self.bits(1)? == 0 {
            zeros += 1;
            if zeros > 31 {
                return Err("an Exp-Golomb code is longer than 32 bits".into());
            }
        }
        let rest = self.bits(zeros)? as u64;
        Ok(((1u64 << zeros) - 1 + rest) as u32)
    }

    /// Signed Exp-Golomb (§9.1.1).
    fn se(&mut self) -> Result<i64, String> {
        let k = self.ue()? as i64;
        Ok(if k % 2 == 1 { (k + 1) / 2 } else { -(k / 2) })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A Baseline SPS for 1920×1080 (120×68 macroblocks cropped by 8 rows), as encoders write it.
    fn baseline_1080p() -> Vec<u8> {
        let mut w = BitWriter::default();
        w.bits(66, 8); // profile_idc: Baseline
        w.bits(0xC0, 8);
        w.bits(40, 8); // level 4.0
        w.ue(0); // sps id
        w.ue(0); // log2_max_frame_num_minus4
        w.ue(2); // poc type 2
        w.ue(1); // max_num_ref_frames
        w.bits(0, 1);
        w.ue(119); // 120 macroblocks wide
        w.ue(67); // 68 high
        w.bits(1, 1); // frame_mbs_only
        w.bits(1, 1); // direct_8x8
        w.bits(1, 1); // cropping
        w.ue(0);
        w.ue(0);
        w.ue(0);
        w.ue(4); // 4 × 2 = 8 rows off the bottom
        w.bits(1, 1); // vui
        w.bits(0, 1); // no aspect ratio
        w.bits(0, 1); // no overscan
        w.bits(1, 1); // video signal type
        w.bits(5, 3);
        w.bits(1, 1); // full range
        w.bits(1, 1); // colour description
        w.bits(1, 8);
        w.bits(1, 8);
        w.bits(1, 8); // matrix: BT.709
        w.bits(1, 1); // stop bit
        let mut nal = vec![0x67];
        nal.extend(w.finish());
        nal
    }

    #[derive(Default)]
    struct BitWriter {
        bits: Vec<bool>,
    }

    impl BitWriter {
        fn bits(&mut self, v: u32, n: u32) {
            for i in (0..n).rev() {
                self.bits.push((v >> i) & 1 == 1);
            }
        }
        fn ue(&mut self, v: u32) {
            let x = v + 1;
            let n = 32 - x.leading_zeros();
            self.bits(0, n - 1);
            self.bits(x, n);
        }
        fn finish(self) -> Vec<u8> {
            self.bits
                .chunks(8)
                .map(|c| {
                    c.iter()
                        .enumerate()
                        .fold(0u8, |a, (i, &b)| a | ((b as u8) << (7 - i)))
                })
                .collect()
        }
    }

    #[test]
    fn size_cropping_and_colour_are_read() {
        let s = parse_sps(&baseline_1080p()).unwrap();
        assert_eq!((s.width, s.height), (1920, 1080));
        assert_eq!(s.macroblocks, 120 * 68);
        assert_eq!(s.chroma_format_idc, 1);
        assert_eq!(s.bit_depth_luma, 8);
        assert!(s.frame_mbs_only);
        assert_eq!(s.colour.matrix, Matrix::Bt709);
        assert!(s.colour.full_range);
    }

    #[test]
    fn emulation_prevention_bytes_are_removed() {
        assert_eq!(
            unescape(&[0, 0, 3, 1, 0, 0, 3, 0, 3]),
            [0, 0, 1, 0, 0, 0, 3]
        );
    }

    #[test]
    fn truncated_or_foreign_data_is_an_error() {
        let nal = baseline_1080p();
        assert!(parse_sps(&nal[..6]).is_err());
        assert!(parse_sps(&[0x68, 0xFF]).is_err());
        assert!(parse_sps(&[]).is_err());
    }
}
