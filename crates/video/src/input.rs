//! From what a user typed (`INPUT...`) to an ordered list of image files or one video file.
//!
//! - several inputs: image files, in the order given (a video must be the only input);
//! - one folder: its image files (by extension), in natural order;
//! - one glob (`*`, `?` or `[...]` in the file-name part, the folders literal): the matching image
//!   files, in natural order (quote it so that the shell does not expand it first);
//! - one file: an image (a one-frame sequence) or a video, told apart by its first bytes.

use std::path::{Path, PathBuf};

use crate::VideoError;
use crate::natural::natural_cmp;
use crate::probe::{FileKind, probe};

/// Extensions taken from a folder or a glob (case-insensitive).
pub const IMAGE_EXTENSIONS: [&str; 6] = ["png", "jpg", "jpeg", "tif", "tiff", "bmp"];

/// What the inputs resolve to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Input {
    /// Image files, one frame each, in order.
    Images(Vec<PathBuf>),
    /// One MP4 (ISO base media) file.
    Mp4(PathBuf),
}

/// Resolve the inputs (see the module documentation).
pub fn resolve<P: AsRef<Path>>(inputs: &[P]) -> Result<Input, VideoError> {
    match inputs {
        [] => Err(VideoError::NoInput),
        [one] => resolve_one(one.as_ref()),
        many => {
            let mut files = Vec::with_capacity(many.len());
            for p in many {
                let p = p.as_ref();
                utf8_name(p)?;
                if !p.exists() {
                    return Err(VideoError::NotFound {
                        path: p.to_path_buf(),
                    });
                }
                if p.is_dir() {
                    return Err(VideoError::InvalidArgument(format!(
                        "{}: a folder of frames must be the only input",
                        p.display()
                    )));
                }
                match probe(p)? {
                    FileKind::Image => files.push(p.to_path_buf()),
                    FileKind::IsoMedia => {
                        return Err(VideoError::InvalidArgument(format!(
                            "{}: a video must be the only input",
                            p.display()
                        )));
                    }
                    FileKind::Other(container) => {
                        return Err(VideoError::UnsupportedContainer {
                            path: p.to_path_buf(),
                            container,
                        });
                    }
                }
            }
            Ok(Input::Images(files))
        }
    }
}

fn resolve_one(p: &Path) -> Result<Input, VideoError> {
    utf8_name(p)?;
    if p.is_dir() {
        let files = image_files_in(p, |_| true)?;
        return if files.is_empty() {
            Err(VideoError::NoFrames {
                path: p.to_path_buf(),
                what: "in the folder",
            })
        } else {
            Ok(Input::Images(files))
        };
    }
    if p.is_file() {
        return match probe(p)? {
            FileKind::Image => Ok(Input::Images(vec![p.to_path_buf()])),
            FileKind::IsoMedia => Ok(Input::Mp4(p.to_path_buf())),
            FileKind::Other(container) => Err(VideoError::UnsupportedContainer {
                path: p.to_path_buf(),
                container,
            }),
        };
    }
    let name = p.file_name().map(|n| n.to_string_lossy().into_owned());
    match name {
        Some(pattern) if is_glob(&pattern) => {
            let dir = match p.parent() {
                Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
                _ => PathBuf::from("."),
            };
            if is_glob(&dir.to_string_lossy()) {
                return Err(VideoError::InvalidArgument(format!(
                    "{}: wildcards are read in the file name only, not in its folders",
                    p.display()
                )));
            }
            if !dir.is_dir() {
                return Err(VideoError::NotFound { path: dir });
            }
            let pat: Vec<char> = pattern.chars().collect();
            let files = image_files_in(&dir, |name| glob_match(&pat, name))?;
            if files.is_empty() {
                Err(VideoError::NoFrames {
                    path: p.to_path_buf(),
                    what: "match the pattern",
                })
            } else {
                Ok(Input::Images(files))
            }
        }
        _ => Err(VideoError::NotFound {
            path: p.to_path_buf(),
        }),
    }
}

/// Refuse a path that is not UTF-8: the output names every frame by its path, and a name
/// written with replacement characters would name a file that does not exist.
pub fn utf8_name(p: &Path) -> Result<(), VideoError> {
    match p.to_str() {
        Some(_) => Ok(()),
        None => Err(VideoError::InvalidArgument(format!(
            "{}: the path is not valid UTF-8 (the output names each frame by its path): rename it",
            p.display()
        ))),
    }
}

fn is_glob(s: &str) -> bool {
    s.contains(['*', '?', '['])
}

/// The image files of `dir` whose names pass `keep`, naturally sorted.
fn image_files_in(dir: &Path, keep: impl Fn(&str) -> bool) -> Result<Vec<PathBuf>, VideoError> {
    let entries = std::fs::read_dir(dir).map_err(|e| VideoError::read_io(dir, e))?;
    let mut named = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| VideoError::read_io(dir, e))?;
        let path = entry.path();
        let is_image = path.extension().is_some_and(|e| {
            IMAGE_EXTENSIONS.contains(&e.to_string_lossy().to_ascii_lowercase().as_str())
        });
        if !is_image {
            continue;
        }
        // A frame left out for its name would be a silent hole in the sequence.
        utf8_name(&path)?;
        let name = path
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or_default();
        if path.is_file() && keep(name) {
            named.push((name.to_string(), path));
        }
    }
    named.sort_by(|a, b| natural_cmp(&a.0, &b.0));
    Ok(named.into_iter().map(|(_, p)| p).collect())
}

/// Shell-style wildcard match of a whole file name: `*` any run, `?` one character, `[abc]`,
/// `[a-z]` and `[!a-z]` one character of (or not of) a set.
fn glob_match(pattern: &[char], name: &str) -> bool {
    let name: Vec<char> = name.chars().collect();
    // Iterative matching with backtracking to the last `*` (linear in practice).
    let (mut p, mut n) = (0usize, 0usize);
    let mut star: Option<(usize, usize)> = None;
    while n < name.len() {
        if p < pattern.len() {
            match pattern[p] {
                '*' => {
                    star = Some((p, n));
                    p += 1;
                    continue;
                }
                '?' => {
                    p += 1;
                    n += 1;
                    continue;
                }
                '[' => {
                    if let Some((matched, next)) = class_match(pattern, p, name[n]) {
                        if matched {
                            p = next;
                            n += 1;
                            continue;
                        }
                    } else if name[n] == '[' {
                        // An unclosed `[` is a literal.
                        p += 1;
                        n += 1;
                        continue;
                    }
                }
                c if c == name[n] => {
                    p += 1;
                    n += 1;
                    continue;
                }
                _ => {}
            }
        }
        match star {
            Some((sp, sn)) => {
                p = sp + 1;
                n = sn + 1;
                star = Some((sp, sn + 1));
            }
            None => return false,
        }
    }
    pattern[p..].iter().all(|&c| c == '*')
}

/// Whether `c` is in the class starting at `pattern[start] == '['`, and the index after it;
/// `None` for an unclosed class.
fn class_match(pattern: &[char], start: usize, c: char) -> Option<(bool, usize)> {
    let mut i = start + 1;
    let negate = matches!(pattern.get(i), Some('!') | Some('^'));
    if negate {
        i += 1;
    }
    let mut found = false;
    let mut first = true;
    while i < pattern.len() {
        if pattern[i] == ']' && !first {
            return Some((found != negate, i + 1));
        }
        first = false;
        if i + 2 < pattern.len() && pattern[i + 1] == '-' && pattern[i + 2] != ']' {
            if pattern[i] <= c && c <= pattern[i + 2] {
                found = true;
            }
            i += 3;
        } else {
            if pattern[i] == c {
                found = true;
            }
            i += 1;
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(p: &str, n: &str) -> bool {
        glob_match(&p.chars().collect::<Vec<_>>(), n)
    }

    #[test]
    fn wildcards_match_like_a_shell() {
        assert!(m("*.png", "frame_001.png"));
        assert!(!m("*.png", "frame_001.png.bak"));
        assert!(m("frame_???.png", "frame_001.png"));
        assert!(!m("frame_???.png", "frame_0001.png"));
        assert!(m("f*_*1.png", "frame_0001.png"));
        assert!(m("frame_[0-4]*", "frame_3.png"));
        assert!(!m("frame_[0-4]*", "frame_7.png"));
        assert!(m("frame_[!0-4]*", "frame_7.png"));
        assert!(m("a[b", "a[b"));
        assert!(m("*", ""));
        assert!(!m("?", ""));
    }
}
