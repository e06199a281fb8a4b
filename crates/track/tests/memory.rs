//! The tracker's memory does not grow with the sequence: the heap this process holds (a counting
//! allocator over every Rust allocation) is the same after 10 and after 40 tracked frames, the
//! frames and their results dropped as a streaming caller drops them. ONNX Runtime's own arena is
//! outside the count; it is sized by the crop, not the sequence.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicIsize, Ordering};

use common::{Motion, case, estimator, frame, skip_reason};
use incusreg_infer::Hint;
use incusreg_track::{Start, TrackState, Tracker};

struct Counting;

static LIVE: AtomicIsize = AtomicIsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LIVE.fetch_add(layout.size() as isize, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size() as isize, Ordering::Relaxed);
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LIVE.fetch_add(
            new_size as isize - layout.size() as isize,
            Ordering::Relaxed,
        );
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

#[test]
fn memory_does_not_grow_with_the_number_of_frames() {
    if let Some(why) = skip_reason() {
        eprintln!("skipping: {why}");
        return;
    }
    let case = case("5997");
    let (mut est, patient, options) = estimator(&case);
    let motion = Motion {
        roll_deg: 0.1,
        pan_deg: 0.001,
        cut_at: None,
        cut_deg: 0.0,
    };
    let first = frame(&case, &motion, 0);
    let mut tracker = Tracker::new(Start::Mask(first.mask.clone()), options);
    let mut live_at = Vec::new();
    for i in 0..40 {
        let f = frame(&case, &motion, i);
        let hint = f.mask_bbox.map(Hint::BBox);
        let out = tracker
            .update_hinted(&mut est, &f.image, &patient, &case.k, hint)
            .unwrap();
        assert!(
            out.pose.is_some() || out.state == TrackState::Lost,
            "frame {i}: {:?}",
            out.state
        );
        drop(out);
        drop(f);
        live_at.push(LIVE.load(Ordering::Relaxed));
    }
    let (at10, at40) = (live_at[9], live_at[39]);
    eprintln!("live heap after frame 10: {at10} B, after frame 40: {at40} B");
    // A per-frame leak of even one 64 × 64 plane of f32 (16 KiB) would add 480 KiB over 30 frames.
    assert!(
        (at40 - at10).abs() < 64 * 1024,
        "the heap grew by {} B over 30 frames",
        at40 - at10
    );
}
