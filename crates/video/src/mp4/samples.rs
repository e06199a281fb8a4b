//! The samples of an MP4 track in decoding order, walked from its sample tables (ISO/IEC
//! 14496-12 §8.6–8.7: `stsz` sizes, `stsc` samples per chunk, `stco`/`co64` chunk offsets,
//! `stts` decoding times, `ctts` composition offsets) in O(1) per sample.
//!
//! The `mp4` crate parses the boxes; this cursor replaces its per-sample lookup, which walks the
//! tables from the start for every sample (quadratic in the length of a variable-rate video)
//! and panics on some malformed tables, and every entry is checked against the file's size
//! before a sample buffer is sized from it.

/// Where one sample lies and when it is shown, in the track's timescale.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SampleRef {
    pub offset: u64,
    pub size: u32,
    /// Decoding time.
    pub dts: u64,
    /// Presentation (composition) time: `dts` plus the `ctts` offset.
    pub pts: i64,
}

pub struct SampleCursor {
    sample_count: u32,
    fixed_size: u32,
    sizes: Vec<u32>,
    chunk_offsets: Vec<u64>,
    /// (first chunk, 1-based; samples per chunk).
    stsc: Vec<(u32, u32)>,
    stts: Vec<(u32, u32)>,
    ctts: Vec<(u32, i32)>,
    file_size: u64,
    // Position.
    sample: u32,
    chunk: usize,
    stsc_entry: usize,
    in_chunk: u32,
    offset: u64,
    stts_entry: usize,
    stts_left: u32,
    ctts_entry: usize,
    ctts_left: u32,
    dts: u64,
}

impl SampleCursor {
    /// Check the tables of a track (all within a file of `file_size` bytes) and start at the
    /// first sample. `Err` says what is inconsistent.
    pub fn new(track: &mp4::Mp4Track, file_size: u64) -> Result<SampleCursor, String> {
        let stbl = &track.trak.mdia.minf.stbl;
        let stsz = &stbl.stsz;
        let sample_count = stsz.sample_count;
        if stsz.sample_size == 0 && stsz.sample_sizes.len() != sample_count as usize {
            return Err(format!(
                "stsz lists {} sizes for {sample_count} samples",
                stsz.sample_sizes.len()
            ));
        }
        if stsz.sample_size as u64 > file_size
            || stsz.sample_sizes.iter().any(|&s| s as u64 > file_size)
        {
            return Err("a sample is larger than the file".into());
        }
        let chunk_offsets: Vec<u64> = match (&stbl.stco, &stbl.co64) {
            (Some(stco), _) => stco.entries.iter().map(|&o| o as u64).collect(),
            (None, Some(co64)) => co64.entries.clone(),
            (None, None) => return Err("no chunk offsets (stco/co64)".into()),
        };
        let stsc: Vec<(u32, u32)> = stbl
            .stsc
            .entries
            .iter()
            .map(|e| (e.first_chunk, e.samples_per_chunk))
            .collect();
        if sample_count > 0 && (stsc.is_empty() || stsc[0].0 != 1) {
            return Err("stsc does not start at the first chunk".into());
        }
        if stsc.windows(2).any(|w| w[1].0 <= w[0].0) {
            return Err("stsc's chunks are not increasing".into());
        }
        // Every sample must lie in a listed chunk.
        let mut placed: u64 = 0;
        for (i, &(first, per_chunk)) in stsc.iter().enumerate() {
            let last = stsc
                .get(i + 1)
                .map_or(chunk_offsets.len() as u64, |n| n.0 as u64 - 1);
            placed += (last + 1).saturating_sub(first as u64) * per_chunk as u64;
        }
        if placed < sample_count as u64 {
            return Err(format!(
                "the chunks hold {placed} samples, stsz lists {sample_count}"
            ));
        }
        let stts: Vec<(u32, u32)> = stbl
            .stts
            .entries
            .iter()
            .map(|e| (e.sample_count, e.sample_delta))
            .collect();
        let timed: u64 = stts.iter().map(|e| e.0 as u64).sum();
        if timed < sample_count as u64 {
            return Err(format!("stts times {timed} samples of {sample_count}"));
        }
        let ctts: Vec<(u32, i32)> = stbl
            .ctts
            .as_ref()
            .map(|c| {
                c.entries
                    .iter()
                    .map(|e| (e.sample_count, e.sample_offset))
                    .collect()
            })
            .unwrap_or_default();
        let mut cursor = SampleCursor {
            sample_count,
            fixed_size: stsz.sample_size,
            sizes: stsz.sample_sizes.clone(),
            chunk_offsets,
            stsc,
            stts,
            ctts,
            file_size,
            sample: 0,
            chunk: 0,
            stsc_entry: 0,
            in_chunk: 0,
            offset: 0,
            stts_entry: 0,
            stts_left: 0,
            ctts_entry: 0,
            ctts_left: 0,
            dts: 0,
        };
        cursor.offset = cursor.chunk_offsets.first().copied().unwrap_or(0);
        cursor.stts_left = cursor.stts.first().map_or(0, |e| e.0);
        cursor.ctts_left = cursor.ctts.first().map_or(0, |e| e.0);
        Ok(cursor)
    }

    pub fn sample_count(&self) -> u32 {
        self.sample_count
    }

    /// Samples not yet returned.
    pub fn remaining(&self) -> u32 {
        self.sample_count - self.sample
    }

    fn samples_per_chunk(&self) -> u32 {
        self.stsc[self.stsc_entry].1
    }

    /// The next sample, `None` after the last; `Err` for a sample outside the file.
    pub fn next_sample(&mut self) -> Option<Result<SampleRef, String>> {
        if self.sample >= self.sample_count {
            return None;
        }
        // Skip chunks that hold no (more) samples.
        while self.in_chunk >= self.samples_per_chunk() {
            self.chunk += 1;
            self.in_chunk = 0;
            if self.chunk >= self.chunk_offsets.len() {
                return Some(Err("a sample lies past the last chunk".into()));
            }
            self.offset = self.chunk_offsets[self.chunk];
            if self
                .stsc
                .get(self.stsc_entry + 1)
                .is_some_and(|n| n.0 as usize == self.chunk + 1)
            {
                self.stsc_entry += 1;
            }
        }
        let size = if self.fixed_size > 0 {
            self.fixed_size
        } else {
            self.sizes[self.sample as usize]
        };
        while self.stts_left == 0 {
            self.stts_entry += 1;
            self.stts_left = self.stts[self.stts_entry].0;
        }
        let delta = self.stts[self.stts_entry].1;
        let mut composition = 0i64;
        if !self.ctts.is_empty() {
            while self.ctts_left == 0 && self.ctts_entry + 1 < self.ctts.len() {
                self.ctts_entry += 1;
                self.ctts_left = self.ctts[self.ctts_entry].0;
            }
            composition = self.ctts[self.ctts_entry].1 as i64;
            self.ctts_left = self.ctts_left.saturating_sub(1);
        }
        let s = SampleRef {
            offset: self.offset,
            size,
            dts: self.dts,
            pts: self.dts as i64 + composition,
        };
        if s.offset
            .checked_add(size as u64)
            .is_none_or(|end| end > self.file_size)
        {
            return Some(Err(format!(
                "sample {} ({size} bytes at offset {}) runs past the end of the file",
                self.sample + 1,
                s.offset
            )));
        }
        self.sample += 1;
        self.in_chunk += 1;
        self.offset += size as u64;
        self.stts_left -= 1;
        self.dts += delta as u64;
        Some(Ok(s))
    }
}
