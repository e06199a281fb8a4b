//! Frames of the H.264 video track of an MP4 file, decoded one sample at a time by OpenH264.
//!
//! Only the `moov` box (the sample tables: a few bytes a frame) is read up front; each sample is
//! then read into one reused buffer, converted from MP4's length-prefixed NAL units to the
//! Annex B stream the decoder reads, and decoded. A decoded picture is converted to RGB with the
//! matrix its SPS names. Pictures come out of the decoder in presentation order (it reorders B
//! frames itself); each gets the smallest presentation time among the samples fed and not yet
//! shown, so the timestamps follow `ctts` and not the decoding order.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, VecDeque};
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use image::RgbImage;
use openh264::decoder::{DecodedYUV, Decoder, DecoderConfig, Flush};
use openh264::formats::YUVSource;

use super::samples::SampleCursor;
use crate::h264::MAX_MACROBLOCKS;
use crate::h264::colour::{ColourSpace, Yuv420, yuv420_to_rgb};
use crate::h264::nal::{NAL_SPS, append_annex_b, nal_type, split_length_prefixed};
use crate::h264::sps::{Sps, parse_sps};
use crate::{Frame, MAX_HELD_FRAMES, MAX_SIDE, VideoError};

/// What the header of an MP4 file says about its video track.
#[derive(Debug, Clone, PartialEq)]
pub struct Mp4Info {
    pub width: u32,
    pub height: u32,
    pub frame_count: u32,
    /// Frames per second from the track's duration (`None` when it has none).
    pub fps: Option<f64>,
    pub colour: ColourSpace,
    pub profile_idc: u8,
}

pub(crate) struct Mp4Frames {
    path: PathBuf,
    file: BufReader<File>,
    cursor: SampleCursor,
    timescale: u32,
    length_size: usize,
    /// SPS and PPS from `avcC`, in Annex B, fed before the first sample.
    parameter_sets: Option<Vec<u8>>,
    decoder: Decoder,
    sps: Sps,
    sample: Vec<u8>,
    annex_b: Vec<u8>,
    pending_pts: BinaryHeap<Reverse<i64>>,
    first_pts: Option<i64>,
    /// Pictures flushed from the decoder after the last sample.
    flushed: VecDeque<Result<Frame, VideoError>>,
    samples_done: bool,
    shown: usize,
    pub(crate) info: Mp4Info,
}

impl Mp4Frames {
    pub(crate) fn open(path: &Path) -> Result<Mp4Frames, VideoError> {
        let malformed = |m: String| VideoError::Malformed {
            path: path.to_path_buf(),
            message: m,
        };
        let file = File::open(path).map_err(|e| VideoError::read_io(path, e))?;
        let size = file
            .metadata()
            .map_err(|e| VideoError::read_io(path, e))?
            .len();
        let mp4 = mp4::Mp4Reader::read_header(BufReader::new(file), size)
            .map_err(|e| malformed(e.to_string()))?;
        if !mp4.moofs.is_empty() {
            return Err(VideoError::UnsupportedStream {
                path: path.to_path_buf(),
                message:
                    "fragmented MP4 is not read (`ffmpeg -i INPUT -c copy OUT.mp4` remuxes it \
                          without re-encoding)"
                        .into(),
            });
        }
        let mut tracks: Vec<&mp4::Mp4Track> = mp4
            .tracks()
            .values()
            .filter(|t| matches!(t.track_type(), Ok(mp4::TrackType::Video)))
            .collect();
        tracks.sort_by_key(|t| t.track_id());
        let Some(track) = tracks.first() else {
            return Err(VideoError::NoVideoTrack {
                path: path.to_path_buf(),
            });
        };
        let stsd = &track.trak.mdia.minf.stbl.stsd;
        let Some(avc1) = stsd.avc1.as_ref() else {
            let codec = if stsd.hev1.is_some() {
                "H.265/HEVC"
            } else if stsd.vp09.is_some() {
                "VP9"
            } else {
                "not H.264 (its sample entry is not avc1)"
            };
            return Err(VideoError::UnsupportedCodec {
                path: path.to_path_buf(),
                codec: codec.to_string(),
            });
        };
        let avcc = &avc1.avcc;
        let sps_nal = avcc
            .sequence_parameter_sets
            .first()
            .ok_or_else(|| malformed("the avcC box holds no sequence parameter set".into()))?;
        let sps = parse_sps(&sps_nal.bytes)
            .map_err(|m| malformed(format!("sequence parameter set: {m}")))?;
        check_sps(path, &sps)?;
        let mut parameter_sets = Vec::new();
        append_annex_b(
            &mut parameter_sets,
            avcc.sequence_parameter_sets
                .iter()
                .chain(&avcc.picture_parameter_sets)
                .map(|n| n.bytes.as_slice()),
        );
        let cursor = SampleCursor::new(track, size).map_err(malformed)?;
        let timescale = track.timescale();
        if timescale == 0 {
            return Err(malformed("the track's timescale is 0".into()));
        }
        let duration = track.trak.mdia.mdhd.duration;
        let fps = (duration > 0 && cursor.sample_count() > 0)
            .then(|| cursor.sample_count() as f64 * timescale as f64 / duration as f64);
        let info = Mp4Info {
            width: sps.width as u32,
            height: sps.height as u32,
            frame_count: cursor.sample_count(),
            fps,
            colour: sps.colour,
            profile_idc: sps.profile_idc,
        };
        let config = DecoderConfig::new().flush_after_decode(Flush::NoFlush);
        let decoder = Decoder::with_api_config(openh264::OpenH264API::from_source(), config)
            .map_err(|e| VideoError::Decode {
                path: path.to_path_buf(),
                frame: 0,
                message: format!("cannot start the decoder: {e}"),
            })?;
        // A second handle for the samples: the header reader is dropped with `mp4`.
        let file = File::open(path).map_err(|e| VideoError::read_io(path, e))?;
        Ok(Mp4Frames {
            path: path.to_path_buf(),
            file: BufReader::new(file),
            cursor,
            timescale,
            length_size: avcc.length_size_minus_one as usize % 4 + 1,
            parameter_sets: Some(parameter_sets),
            decoder,
            sps,
            sample: Vec::new(),
            annex_b: Vec::new(),
            pending_pts: BinaryHeap::new(),
            first_pts: None,
            flushed: VecDeque::new(),
            samples_done: false,
            shown: 0,
            info,
        })
    }

    /// Pictures fed to the decoder and not yet returned: the ones it holds back to reorder
    /// (one a sample fed without a picture out) and those flushed after the last sample.
    pub(crate) fn frames_held(&self) -> usize {
        self.pending_pts.len() + self.flushed.len()
    }

    /// Frames not yet returned (samples left plus pictures held by the decoder).
    pub(crate) fn remaining(&self) -> usize {
        self.cursor.remaining() as usize + self.pending_pts.len() + self.flushed.len()
    }

    pub(crate) fn next_frame(&mut self) -> Option<Result<Frame, VideoError>> {
        while !self.samples_done {
            match self.cursor.next_sample() {
                None => {
                    self.samples_done = true;
                    self.flush();
                }
                Some(Err(m)) => {
                    // The tables were checked; only a file that changed since can get here.
                    self.samples_done = true;
                    return Some(Err(VideoError::Malformed {
                        path: self.path.clone(),
                        message: m,
                    }));
                }
                Some(Ok(s)) => {
                    if let Some(r) = self.decode_sample(s.offset, s.size, s.pts) {
                        return Some(r);
                    }
                }
            }
        }
        self.flushed.pop_front()
    }

    fn decode_error(&self, message: String) -> VideoError {
        VideoError::Decode {
            path: self.path.clone(),
            frame: self.cursor.sample_count() as usize - self.cursor.remaining() as usize,
            message,
        }
    }

    /// Feed one sample; a picture if one came out.
    fn decode_sample(
        &mut self,
        offset: u64,
        size: u32,
        pts: i64,
    ) -> Option<Result<Frame, VideoError>> {
        self.sample.resize(size as usize, 0);
        if let Err(e) = self
            .file
            .seek(SeekFrom::Start(offset))
            .and_then(|_| self.file.read_exact(&mut self.sample))
        {
            self.samples_done = true;
            return Some(Err(VideoError::read_io(&self.path, e)));
        }
        let nals = match split_length_prefixed(&self.sample, self.length_size) {
            Ok(n) => n,
            Err(m) => return Some(Err(self.decode_error(m))),
        };
        for nal in &nals {
            if nal_type(nal) == Some(NAL_SPS) {
                // A new SPS mid-stream: held to the same checks, and to the same size.
                let checked = parse_sps(nal)
                    .map_err(|m| format!("sequence parameter set: {m}"))
                    .and_then(|s| {
                        check_sps(&self.path, &s).map_err(|e| e.to_string())?;
                        if (s.width, s.height) != (self.sps.width, self.sps.height) {
                            return Err(format!(
                                "the frame size changes to {}×{} from {}×{}",
                                s.width, s.height, self.sps.width, self.sps.height
                            ));
                        }
                        Ok(())
                    });
                if let Err(m) = checked {
                    let e = self.decode_error(m);
                    return Some(Err(e));
                }
            }
        }
        self.annex_b.clear();
        if let Some(ps) = self.parameter_sets.take() {
            self.annex_b.extend_from_slice(&ps);
        }
        append_annex_b(&mut self.annex_b, nals.iter().copied());
        let (expected, colour) = (self.frame_size(), self.sps.colour);
        let picture = match self.decoder.decode(&self.annex_b) {
            Ok(p) => p.map(|yuv| to_rgb(&yuv, expected, colour)),
            Err(e) => {
                let e = self.decode_error(e.to_string());
                return Some(Err(e));
            }
        };
        self.pending_pts.push(Reverse(pts));
        let out = picture.map(|p| self.frame(p));
        // A decoder holds at most a DPB of pictures back; more samples without a picture mean
        // pictures it dropped (a damaged stream): their times are let go, oldest first, so
        // that the reader's state stays bounded whatever the length of the video.
        while self.pending_pts.len() > MAX_HELD_FRAMES {
            self.pending_pts.pop();
        }
        out
    }

    fn frame_size(&self) -> (u32, u32) {
        (self.sps.width as u32, self.sps.height as u32)
    }

    fn frame(&mut self, picture: Result<RgbImage, String>) -> Result<Frame, VideoError> {
        let pts = self.pending_pts.pop().map_or(0, |Reverse(p)| p);
        let first = *self.first_pts.get_or_insert(pts);
        let index = self.shown;
        self.shown += 1;
        let image = picture.map_err(|m| VideoError::Decode {
            path: self.path.clone(),
            frame: index,
            message: m,
        })?;
        Ok(Frame {
            index,
            timestamp_s: (pts - first) as f64 / self.timescale as f64,
            image,
            name: format!("{}: frame {index}", self.path.display()),
        })
    }

    fn flush(&mut self) {
        let (expected, colour) = (self.frame_size(), self.sps.colour);
        let pictures: Result<Vec<Result<RgbImage, String>>, String> = self
            .decoder
            .flush_remaining()
            .map(|v| v.iter().map(|yuv| to_rgb(yuv, expected, colour)).collect())
            .map_err(|e| e.to_string());
        match pictures {
            Ok(pictures) => {
                for p in pictures {
                    let f = self.frame(p);
                    self.flushed.push_back(f);
                }
            }
            Err(m) => {
                let e = self.decode_error(m);
                self.flushed.push_back(Err(e));
            }
        }
    }
}

/// A decoded picture as RGB, if it has the size the SPS announced.
fn to_rgb(
    yuv: &DecodedYUV<'_>,
    expected: (u32, u32),
    colour: ColourSpace,
) -> Result<RgbImage, String> {
    let (w, h) = yuv.dimensions();
    if (w as u32, h as u32) != expected {
        return Err(format!(
            "the decoder gave a {w}×{h} picture, the stream announced {}×{}",
            expected.0, expected.1
        ));
    }
    let (ys, us, vs) = yuv.strides();
    if us != vs {
        return Err("the chroma planes have different strides".into());
    }
    let mut rgb = vec![0u8; 3 * w * h];
    yuv420_to_rgb(
        &Yuv420 {
            y: yuv.y(),
            u: yuv.u(),
            v: yuv.v(),
            y_stride: ys,
            c_stride: us,
            width: w,
            height: h,
        },
        colour,
        &mut rgb,
    );
    RgbImage::from_raw(w as u32, h as u32, rgb).ok_or_else(|| "picture buffer size".to_string())
}

/// What OpenH264 decodes and this crate accepts: 8-bit 4:2:0, progressive, within the size limits.
fn check_sps(path: &Path, s: &Sps) -> Result<(), VideoError> {
    if s.width > MAX_SIDE as u64 || s.height > MAX_SIDE as u64 {
        return Err(VideoError::TooLarge {
            path: path.to_path_buf(),
            width: s.width,
            height: s.height,
        });
    }
    let unsupported = |m: String| VideoError::UnsupportedStream {
        path: path.to_path_buf(),
        message: m,
    };
    if s.macroblocks > MAX_MACROBLOCKS {
        return Err(unsupported(format!(
            "the {}×{} frame is {} macroblocks, more than the {MAX_MACROBLOCKS} (e.g. 4096×2304) \
             OpenH264 decodes",
            s.width, s.height, s.macroblocks
        )));
    }
    if s.chroma_format_idc != 1 || s.bit_depth_luma != 8 || s.bit_depth_chroma != 8 {
        return Err(unsupported(format!(
            "H.264 with {} chroma at {} bits is not decoded (8-bit 4:2:0 only)",
            ["monochrome", "4:2:0", "4:2:2", "4:4:4"][s.chroma_format_idc as usize],
            s.bit_depth_luma
        )));
    }
    if !s.frame_mbs_only {
        return Err(unsupported(
            "interlaced H.264 is not decoded (add `-vf yadif` to the ffmpeg command to deinterlace)"
                .into(),
        ));
    }
    Ok(())
}
