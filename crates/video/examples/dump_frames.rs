//! Write the frames of any input as PNGs, to see what a reader gets:
//! `cargo run --release -p incusreg-video --example dump_frames -- INPUT... --out DIR`
//! (prints the source's info and each frame's index and timestamp).

use std::path::PathBuf;
use std::process::ExitCode;

use incusreg_video::{FrameSource, SourceOptions};

fn main() -> ExitCode {
    let mut inputs = Vec::new();
    let mut out = PathBuf::from("frames");
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        if a == "--out" {
            match args.next() {
                Some(o) => out = PathBuf::from(o),
                None => {
                    eprintln!("dump_frames: error: --out needs a folder");
                    return ExitCode::from(2);
                }
            }
        } else {
            inputs.push(PathBuf::from(a));
        }
    }
    let source = match FrameSource::open(&inputs, SourceOptions::default()) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("dump_frames: error: {e}");
            return ExitCode::from(if e.is_bad_input() { 2 } else { 1 });
        }
    };
    println!("{:?}", source.info());
    if let Err(e) = std::fs::create_dir_all(&out) {
        eprintln!(
            "dump_frames: error: {}: cannot create the folder ({e})",
            out.display()
        );
        return ExitCode::from(1);
    }
    let mut failed = false;
    for frame in source {
        match frame {
            Ok(f) => {
                println!("{} {:.6}", f.index, f.timestamp_s);
                let path = out.join(format!("{:06}.png", f.index));
                if let Err(e) = f.image.save(&path) {
                    eprintln!("dump_frames: error: {}: {e}", path.display());
                    return ExitCode::from(1);
                }
            }
            Err(e) => {
                eprintln!("dump_frames: error: {e}");
                failed = true;
            }
        }
    }
    if failed {
        ExitCode::from(2)
    } else {
        ExitCode::SUCCESS
    }
}
