//! NAL unit framing: MP4 stores each access unit as NAL units prefixed by their length
//! (ISO/IEC 14496-15 §5.3), the decoder reads the Annex B byte stream (start codes).

/// NAL unit types used here (H.264 Table 7-1).
pub const NAL_IDR: u8 = 5;
pub const NAL_SPS: u8 = 7;
pub const NAL_PPS: u8 = 8;

const START_CODE: [u8; 4] = [0, 0, 0, 1];

/// The NAL unit type of a NAL unit's first byte.
pub fn nal_type(nal: &[u8]) -> Option<u8> {
    nal.first().map(|b| b & 0x1F)
}

/// Split a length-prefixed access unit into its NAL units; `Err` names what is wrong.
pub fn split_length_prefixed(data: &[u8], length_size: usize) -> Result<Vec<&[u8]>, String> {
    if !(1..=4).contains(&length_size) {
        return Err(format!("NAL length size {length_size} is not 1 to 4 bytes"));
    }
    let mut out = Vec::new();
    let mut rest = data;
    while !rest.is_empty() {
        if rest.len() < length_size {
            return Err(format!(
                "{} trailing bytes are too few for a NAL length",
                rest.len()
            ));
        }
        let n = rest[..length_size]
            .iter()
            .fold(0usize, |a, &b| (a << 8) | b as usize);
        rest = &rest[length_size..];
        if n > rest.len() {
            return Err(format!(
                "a NAL unit of {n} bytes runs past the end of its {}-byte sample",
                data.len()
            ));
        }
        if n > 0 {
            out.push(&rest[..n]);
        }
        rest = &rest[n..];
    }
    Ok(out)
}

/// Append NAL units to an Annex B byte stream.
pub fn append_annex_b<'a>(out: &mut Vec<u8>, nals: impl IntoIterator<Item = &'a [u8]>) {
    for nal in nals {
        out.extend_from_slice(&START_CODE);
        out.extend_from_slice(nal);
    }
}

/// Split an Annex B byte stream (what the encoder writes) into NAL units.
pub fn split_annex_b(data: &[u8]) -> Vec<&[u8]> {
    let mut starts = Vec::new();
    let mut i = 0;
    while i + 3 <= data.len() {
        if data[i] == 0 && data[i + 1] == 0 && data[i + 2] == 1 {
            starts.push(i + 3);
            i += 3;
        } else {
            i += 1;
        }
    }
    let mut out = Vec::with_capacity(starts.len());
    for (k, &s) in starts.iter().enumerate() {
        let mut end = starts.get(k + 1).map_or(data.len(), |&n| n - 3);
        // A four-byte start code leaves a zero before the next three-byte one; trailing zeros
        // are never part of a NAL unit (its last byte holds the stop bit).
        while end > s && data[end - 1] == 0 {
            end -= 1;
        }
        if end > s {
            out.push(&data[s..end]);
        }
    }
    out
}

/// Append NAL units to an MP4 sample with four-byte lengths.
pub fn append_length_prefixed<'a>(out: &mut Vec<u8>, nals: impl IntoIterator<Item = &'a [u8]>) {
    for nal in nals {
        out.extend_from_slice(&(nal.len() as u32).to_be_bytes());
        out.extend_from_slice(nal);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn framings_round_trip() {
        let nals: [&[u8]; 3] = [
            &[0x67, 1, 2, 3],
            &[0x68, 0, 0, 3, 1],
            &[0x65, 9, 8, 7, 0x80],
        ];
        let mut annex_b = Vec::new();
        append_annex_b(&mut annex_b, nals);
        assert_eq!(split_annex_b(&annex_b), nals);
        let mut sample = Vec::new();
        append_length_prefixed(&mut sample, nals);
        assert_eq!(split_length_prefixed(&sample, 4).unwrap(), nals);
        // Three-byte start codes too.
        let three = [0, 0, 1, 0x67, 5, 0, 0, 1, 0x68, 6];
        assert_eq!(split_annex_b(&three), [&[0x67u8, 5][..], &[0x68, 6]]);
    }

    #[test]
    fn a_length_past_the_sample_is_an_error() {
        assert!(split_length_prefixed(&[0, 0, 0, 9, 1, 2], 4).is_err());
        assert!(split_length_prefixed(&[0, 0], 4).is_err());
        assert!(split_length_prefixed(&[0, 2, 1, 2], 2).is_ok());
    }
}
