//! What a file is, from its first bytes (never its name): an image the `image` crate reads, an
//! MP4/QuickTime file, or a container this crate names in its error so the user knows what to
//! convert.

use std::io::Read;
use std::path::Path;

use crate::VideoError;

/// The kinds of file an input can be.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FileKind {
    /// PNG, JPEG, TIFF or BMP.
    Image,
    /// ISO base media (MP4, MOV, M4V): read by the MP4 demuxer.
    IsoMedia,
    /// A container recognised but not read, with its name.
    Other(String),
}

/// Sniff the kind of `path` from its first 512 bytes.
pub fn probe(path: &Path) -> Result<FileKind, VideoError> {
    let mut head = Vec::with_capacity(512);
    std::fs::File::open(path)
        .and_then(|f| f.take(512).read_to_end(&mut head))
        .map_err(|e| VideoError::read_io(path, e))?;
    Ok(kind_of(&head))
}

pub(crate) fn kind_of(h: &[u8]) -> FileKind {
    let other = |name: &str| FileKind::Other(name.to_string());
    let at = |i: usize, m: &[u8]| h.len() >= i + m.len() && &h[i..i + m.len()] == m;
    if at(0, b"\x89PNG\r\n\x1a\n")
        || at(0, b"\xFF\xD8\xFF")
        || at(0, b"II*\0")
        || at(0, b"MM\0*")
        || at(0, b"BM")
    {
        return FileKind::Image;
    }
    // ISO base media files start with a box: 4-byte size then its type.
    if [
        b"ftyp", b"moov", b"mdat", b"free", b"skip", b"wide", b"pnot",
    ]
    .iter()
    .any(|t| at(4, *t))
    {
        return FileKind::IsoMedia;
    }
    if at(0, b"\x1A\x45\xDF\xA3") {
        return other(if h.windows(4).any(|w| w == b"webm") {
            "WebM"
        } else {
            "Matroska (MKV)"
        });
    }
    if at(0, b"RIFF") && at(8, b"AVI ") {
        return other("AVI");
    }
    if h.len() >= 189 && h[0] == 0x47 && h[188] == 0x47 {
        return other("MPEG transport stream (TS)");
    }
    if at(0, b"\0\0\x01\xBA") {
        return other("MPEG program stream");
    }
    if at(0, b"\0\0\0\x01") || at(0, b"\0\0\x01") {
        return other("raw H.264/H.265 elementary stream");
    }
    if at(0, b"FLV") {
        return other("FLV");
    }
    if at(0, b"OggS") {
        return other("Ogg");
    }
    if at(0, b"GIF8") {
        return other("GIF");
    }
    if at(0, b"RIFF") && at(8, b"WEBP") {
        return other("WebP");
    }
    if at(0, b"\x30\x26\xB2\x75\x8E\x66\xCF\x11") {
        return other("ASF/WMV");
    }
    other("an unrecognised file (neither an image nor an MP4 video)")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn magic_bytes_name_the_container() {
        assert_eq!(kind_of(b"\x89PNG\r\n\x1a\n...."), FileKind::Image);
        assert_eq!(kind_of(b"\0\0\0\x20ftypisom...."), FileKind::IsoMedia);
        assert_eq!(kind_of(b"\0\0\0\x14ftypqt  ...."), FileKind::IsoMedia);
        assert_eq!(
            kind_of(b"\x1A\x45\xDF\xA3\x01\0\0\0\0\0\0\x1fB\x82\x84webm"),
            FileKind::Other("WebM".into())
        );
        assert_eq!(
            kind_of(b"RIFF\0\0\0\0AVI LIST"),
            FileKind::Other("AVI".into())
        );
        let mut ts = vec![0u8; 400];
        ts[0] = 0x47;
        ts[188] = 0x47;
        assert_eq!(
            kind_of(&ts),
            FileKind::Other("MPEG transport stream (TS)".into())
        );
        assert!(matches!(kind_of(b"hello world"), FileKind::Other(_)));
        assert!(matches!(kind_of(b""), FileKind::Other(_)));
    }
}
