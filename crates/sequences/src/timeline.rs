//! When things happen in a sequence of `n` frames: a still start, then smooth motion; a window
//! of defocus, one of heavy noise, the instrument's pass and the cut. Positions scale with
//! `n` so that a short test sequence has every event too.

/// Frame windows `[start, end)` and the cut frame of one sequence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Timeline {
    pub frames: usize,
    /// Frames `0 .. still` show the source view unchanged (for the still-frame criterion).
    pub still: usize,
    pub blur: (usize, usize),
    pub noise: (usize, usize),
    /// The instrument's sweep; empty when there is none.
    pub instrument: (usize, usize),
    /// The first frame after the cut; `None` without a cut.
    pub cut: Option<usize>,
}

impl Timeline {
    /// The default layout: still for the first 10 %, the instrument from 40 % for
    /// `instrument_frames`, defocus over 55–65 %, the cut at 75 %, heavy noise over 85–95 %.
    pub fn new(frames: usize, instrument_frames: usize, cut: bool) -> Timeline {
        let at = |f: f64| ((frames as f64 * f).round() as usize).min(frames);
        let start = at(0.4);
        Timeline {
            frames,
            still: at(0.1).max(1).min(frames),
            blur: (at(0.55), at(0.65)),
            noise: (at(0.85), at(0.95)),
            instrument: (start, (start + instrument_frames).min(frames)),
            cut: (cut && frames >= 4).then(|| at(0.75).max(1)),
        }
    }

    pub fn in_instrument(&self, i: usize) -> Option<(usize, usize)> {
        let (s, e) = self.instrument;
        (s <= i && i < e).then(|| (i - s, e - s))
    }

    pub fn after_cut(&self, i: usize) -> bool {
        self.cut.is_some_and(|c| i >= c)
    }
}

/// 0 at `x ≤ 0`, 1 at `x ≥ 1`, smooth in between (3x² − 2x³): motion starts without a jerk.
pub fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn events_are_ordered_and_inside_the_sequence() {
        for n in [20, 60, 300, 1000] {
            let t = Timeline::new(n, 15.min(n / 5), true);
            let c = t.cut.unwrap();
            assert!(t.still >= 1 && t.still < t.instrument.0);
            assert!(t.instrument.1 <= t.blur.0 || n < 100, "{t:?}");
            assert!(t.blur.1 <= c && c < t.noise.0 && t.noise.1 <= n, "{t:?}");
        }
        assert_eq!(Timeline::new(300, 15, true).instrument, (120, 135));
        assert_eq!(Timeline::new(300, 15, true).cut, Some(225));
    }
}
