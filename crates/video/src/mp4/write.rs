//! RGB frames to an H.264 (Constrained Baseline, OpenH264) video track in an MP4 file: what the
//! test sequences are written as, so that tests and benchmarks need no outside tool.
//!
//! The frames are converted to BT.601 limited-range 4:2:0 (and the SPS's VUI says so); the
//! encoder's parameter sets go into the `avcC` box, its NAL units into length-prefixed samples.
//! The `mp4` crate writes the media data first and the `moov` box at the end.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use image::RgbImage;
use openh264::encoder::{
    BitRate, Encoder, EncoderConfig, FrameRate, FrameType, IntraFramePeriod, QpRange,
    RateControlMode, UsageType, VuiConfig,
};
use openh264::formats::YUVBuffer;

use crate::VideoError;
use crate::h264::colour::{ColourSpace, rgb_to_yuv420};
use crate::h264::nal::{NAL_PPS, NAL_SPS, append_length_prefixed, nal_type, split_annex_b};

/// OpenH264's encoder limit (Level 5.2): 3840×2160 either way round.
pub const MAX_ENCODED_LONG_SIDE: u32 = 3840;
pub const MAX_ENCODED_SHORT_SIDE: u32 = 2160;

/// Settings of [`Mp4Writer`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EncodeOptions {
    /// Frames per second (the track's timescale, so that timestamps are exact).
    pub fps: u32,
    /// The quantiser of every macroblock (0–51, lower is better): a constant quantiser makes
    /// the loss independent of the content's motion, which is what tests of decoding want.
    /// (OpenH264's rate control cannot hold a bit rate without dropping frames, which a test
    /// sequence must not do.)
    pub qp: u8,
    /// An IDR frame every this many frames (0: only the first).
    pub keyframe_interval: u32,
}

impl Default for EncodeOptions {
    fn default() -> Self {
        EncodeOptions {
            fps: 30,
            qp: 20,
            keyframe_interval: 60,
        }
    }
}

/// What [`Mp4Writer::finish`] reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WriteSummary {
    pub frames: u32,
    pub bytes: u64,
}

/// Writes RGB frames of one size to an H.264 MP4 file.
pub struct Mp4Writer {
    path: PathBuf,
    mp4: mp4::Mp4Writer<BufWriter<File>>,
    encoder: Encoder,
    options: EncodeOptions,
    width: u32,
    height: u32,
    frames: u32,
    track_added: bool,
    sample: Vec<u8>,
}

impl Mp4Writer {
    /// Create (or replace) `path` for `width × height` frames: both even, at most 3840×2160.
    pub fn create(
        path: impl AsRef<Path>,
        width: u32,
        height: u32,
        options: EncodeOptions,
    ) -> Result<Mp4Writer, VideoError> {
        let path = path.as_ref().to_path_buf();
        if width == 0 || height == 0 || width % 2 == 1 || height % 2 == 1 {
            return Err(VideoError::InvalidArgument(format!(
                "{}: H.264 4:2:0 frames need even sides, not {width}×{height}",
                path.display()
            )));
        }
        if width.max(height) > MAX_ENCODED_LONG_SIDE || width.min(height) > MAX_ENCODED_SHORT_SIDE {
            return Err(VideoError::InvalidArgument(format!(
                "{}: OpenH264 encodes frames up to 3840×2160, not {width}×{height}",
                path.display()
            )));
        }
        if options.fps == 0 {
            return Err(VideoError::InvalidArgument(format!(
                "{}: the frame rate must be at least 1 per second",
                path.display()
            )));
        }
        let qp = options.qp;
        if qp > 51 {
            return Err(VideoError::InvalidArgument(format!(
                "{}: the quantiser {qp} is above H.264's 51",
                path.display()
            )));
        }
        // OpenH264's "rate control off" keeps its default quantiser whatever the range; its
        // quality mode pinned to one quantiser (and a bit rate it never reaches) is constant-QP
        // coding.
        let config = EncoderConfig::new()
            .max_frame_rate(FrameRate::from_hz(options.fps as f32))
            .usage_type(UsageType::CameraVideoRealTime)
            .skip_frames(false)
            .vui(VuiConfig::bt601())
            .intra_frame_period(IntraFramePeriod::from_num_frames(options.keyframe_interval))
            .rate_control_mode(RateControlMode::Quality)
            .bitrate(BitRate::from_bps(100_000_000))
            .qp(QpRange::new(qp, qp));
        let encoder = Encoder::with_api_config(openh264::OpenH264API::from_source(), config)
            .map_err(|e| VideoError::Encode {
                path: path.clone(),
                message: format!("cannot start the encoder: {e}"),
            })?;
        let file = File::create(&path).map_err(|e| VideoError::write_io(&path, e))?;
        let mp4_config = mp4::Mp4Config {
            major_brand: "isom".parse().expect("a four-character code"),
            minor_version: 512,
            compatible_brands: ["isom", "iso2", "avc1", "mp41"]
                .iter()
                .map(|b| b.parse().expect("a four-character code"))
                .collect(),
            timescale: options.fps,
        };
        let mp4 = mp4::Mp4Writer::write_start(BufWriter::new(file), &mp4_config)
            .map_err(|e| VideoError::write_io(&path, e))?;
        Ok(Mp4Writer {
            path,
            mp4,
            encoder,
            options,
            width,
            height,
            frames: 0,
            track_added: false,
            sample: Vec::new(),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Encode and append one frame (of the size given to [`Mp4Writer::create`]).
    pub fn write(&mut self, frame: &RgbImage) -> Result<(), VideoError> {
        if frame.dimensions() != (self.width, self.height) {
            return Err(VideoError::InvalidArgument(format!(
                "{}: frame {} is {}×{}, the video is {}×{}",
                self.path.display(),
                self.frames,
                frame.width(),
                frame.height(),
                self.width,
                self.height
            )));
        }
        let (w, h) = (self.width as usize, self.height as usize);
        // The encoder takes its input by value: one 4:2:0 buffer a frame.
        let mut yuv = Vec::with_capacity(w * h * 3 / 2);
        rgb_to_yuv420(frame.as_raw(), w, h, ColourSpace::default(), &mut yuv);
        let source = YUVBuffer::from_vec(yuv, w, h);
        let encode_err = |e: openh264::Error| VideoError::Encode {
            path: self.path.clone(),
            message: format!("frame {}: {e}", self.frames),
        };
        let bitstream = self.encoder.encode(&source).map_err(encode_err)?;
        let frame_type = bitstream.frame_type();
        let annex_b = bitstream.to_vec();
        if matches!(frame_type, FrameType::Skip | FrameType::Invalid) {
            return Err(VideoError::Encode {
                path: self.path.clone(),
                message: format!("the encoder dropped frame {} ({frame_type:?})", self.frames),
            });
        }
        let nals = split_annex_b(&annex_b);
        if !self.track_added {
            let find = |t| {
                nals.iter()
                    .find(|n| nal_type(n) == Some(t))
                    .map(|n| n.to_vec())
            };
            let (Some(sps), Some(pps)) = (find(NAL_SPS), find(NAL_PPS)) else {
                return Err(VideoError::Encode {
                    path: self.path.clone(),
                    message: "the first encoded frame carries no SPS/PPS".into(),
                });
            };
            let track = mp4::TrackConfig {
                track_type: mp4::TrackType::Video,
                timescale: self.options.fps,
                language: "und".into(),
                media_conf: mp4::MediaConfig::AvcConfig(mp4::AvcConfig {
                    width: self.width as u16,
                    height: self.height as u16,
                    seq_param_set: sps,
                    pic_param_set: pps,
                }),
            };
            self.mp4
                .add_track(&track)
                .map_err(|e| VideoError::write_io(&self.path, e))?;
            self.track_added = true;
        }
        // Parameter sets live in avcC; repeating them in the samples is allowed but not needed.
        self.sample.clear();
        append_length_prefixed(
            &mut self.sample,
            nals.iter()
                .copied()
                .filter(|n| !matches!(nal_type(n), Some(NAL_SPS) | Some(NAL_PPS))),
        );
        let sample = mp4::Mp4Sample {
            start_time: self.frames as u64,
            duration: 1,
            rendering_offset: 0,
            is_sync: frame_type == FrameType::IDR,
            bytes: mp4::Bytes::copy_from_slice(&self.sample),
        };
        self.mp4
            .write_sample(1, &sample)
            .map_err(|e| VideoError::write_io(&self.path, e))?;
        self.frames += 1;
        Ok(())
    }

    /// Write the sample tables and close the file.
    pub fn finish(mut self) -> Result<WriteSummary, VideoError> {
        if self.frames == 0 {
            return Err(VideoError::InvalidArgument(format!(
                "{}: no frames were written",
                self.path.display()
            )));
        }
        self.mp4
            .write_end()
            .map_err(|e| VideoError::write_io(&self.path, e))?;
        let mut out = self.mp4.into_writer();
        std::io::Write::flush(&mut out).map_err(|e| VideoError::write_io(&self.path, e))?;
        drop(out);
        let bytes = std::fs::metadata(&self.path)
            .map_err(|e| VideoError::write_io(&self.path, e))?
            .len();
        Ok(WriteSummary {
            frames: self.frames,
            bytes,
        })
    }
}
