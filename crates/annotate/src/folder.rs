//! The case folder: the only place the tool writes, reached through a fixed list of file names.
//!
//! Nothing the page sends is ever turned into a path: requests name files by [`CaseFile`] (an enum
//! the server picks from its route), so there is no string to traverse with. What remains is the
//! file system itself: a file of the case folder may be a symbolic link. Reads follow a link only
//! when it resolves inside the case folder or to a file named on the command line; writes go to a
//! fresh temporary file in the folder renamed over the name, which replaces a link instead of
//! writing through it.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::AnnotateError;

/// The files of a case, in the layout `incusreg eval` and `python -m incusreg.train --cases` read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CaseFile {
    Frame,
    Ossicles,
    FacialNerve,
    Chorda,
    Camera,
    PoseText,
    PoseBop,
    HandMask,
    /// The tool's own record: point pairs, view settings, the automatic estimate, review status.
    Annotation,
    /// Review mode's decisions, in the folder that holds the review's cases.
    Review,
}

impl CaseFile {
    pub fn name(self) -> &'static str {
        match self {
            CaseFile::Frame => "frame.png",
            CaseFile::Ossicles => "ossicles.obj",
            CaseFile::FacialNerve => "facial_nerve.obj",
            CaseFile::Chorda => "chorda.obj",
            CaseFile::Camera => "camera.json",
            CaseFile::PoseText => "gt_cam_T_obj.txt",
            CaseFile::PoseBop => "gt_bop.json",
            CaseFile::HandMask => "hand_mask.png",
            CaseFile::Annotation => "annotation.json",
            CaseFile::Review => "review.json",
        }
    }
}

/// A case folder, canonicalised once; every path the tool touches inside it is `root/NAME` for a
/// [`CaseFile`].
#[derive(Debug, Clone)]
pub struct CaseFolder {
    root: PathBuf,
    /// Canonical paths of the files named on the command line: links to them are followed.
    allowed: Vec<PathBuf>,
}

impl CaseFolder {
    /// Open `dir`, creating it (and its parents) when it does not exist.
    pub fn create(dir: &Path, allowed: &[PathBuf]) -> Result<CaseFolder, AnnotateError> {
        if dir.exists() && !dir.is_dir() {
            return Err(AnnotateError::Input(format!(
                "{}: not a folder",
                dir.display()
            )));
        }
        fs::create_dir_all(dir).map_err(|e| AnnotateError::io(dir, e))?;
        let root = dir.canonicalize().map_err(|e| AnnotateError::io(dir, e))?;
        Ok(CaseFolder {
            root,
            allowed: allowed.to_vec(),
        })
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The case's name: the folder's name.
    pub fn name(&self) -> String {
        self.root
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| self.root.display().to_string())
    }

    pub fn path(&self, file: CaseFile) -> PathBuf {
        self.root.join(file.name())
    }

    /// Where `file` really is, when it exists and may be read: itself, or the target of a link
    /// that stays inside the folder or is a file named on the command line.
    pub fn resolve(&self, file: CaseFile) -> Result<Option<PathBuf>, AnnotateError> {
        if fs::symlink_metadata(&self.root).is_ok_and(|m| m.file_type().is_symlink()) {
            return Err(AnnotateError::Input(format!(
                "{}: a link; a case is a folder",
                self.root.display()
            )));
        }
        let p = self.path(file);
        let meta = match fs::symlink_metadata(&p) {
            Ok(m) => m,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(AnnotateError::io(&p, e)),
        };
        if !meta.file_type().is_symlink() {
            return Ok(meta.is_file().then_some(p));
        }
        let target = match p.canonicalize() {
            Ok(t) => t,
            // A dangling link: nothing to read.
            Err(_) => return Ok(None),
        };
        if target.starts_with(&self.root) || self.allowed.contains(&target) {
            Ok(target.is_file().then_some(target))
        } else {
            Err(AnnotateError::Input(format!(
                "{}: a link to {}, outside the case folder; the tool reads only the case folder and \
                 the files named on the command line",
                p.display(),
                target.display()
            )))
        }
    }

    /// The bytes of `file`, `None` when it does not exist.
    pub fn read(&self, file: CaseFile) -> Result<Option<Vec<u8>>, AnnotateError> {
        match self.resolve(file)? {
            Some(p) => fs::read(&p).map(Some).map_err(|e| AnnotateError::io(&p, e)),
            None => Ok(None),
        }
    }

    /// Replace `file` with `bytes` atomically: a temporary file in the folder, flushed, renamed
    /// over the name (a link there is replaced, never written through).
    pub fn write(&self, file: CaseFile, bytes: &[u8]) -> Result<(), AnnotateError> {
        self.ensure()?;
        let dest = self.path(file);
        let tmp = self
            .root
            .join(format!(".{}.tmp-{}", file.name(), std::process::id()));
        let result = (|| {
            let mut f = fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&tmp)?;
            f.write_all(bytes)?;
            f.sync_all()?;
            fs::rename(&tmp, &dest)
        })();
        if let Err(e) = result {
            let _ = fs::remove_file(&tmp);
            return Err(AnnotateError::io(&dest, e));
        }
        Ok(())
    }

    /// The folder of one case of a review, `root/NAME` with `name` reduced to `[A-Za-z0-9_-]`;
    /// created on the first write, so frames only looked at leave nothing behind.
    pub fn planned(&self, name: &str) -> CaseFolder {
        CaseFolder {
            root: self.root.join(safe_name(name)),
            allowed: self.allowed.clone(),
        }
    }

    /// Create the folder before a write: a real folder, never through a link.
    fn ensure(&self) -> Result<(), AnnotateError> {
        match fs::symlink_metadata(&self.root) {
            Ok(m) if m.is_dir() => Ok(()),
            Ok(_) => Err(AnnotateError::Input(format!(
                "{}: not a folder (a link or a file); a case is a folder",
                self.root.display()
            ))),
            Err(_) => fs::create_dir(&self.root).map_err(|e| AnnotateError::io(&self.root, e)),
        }
    }
}

/// `name` with every character outside `[A-Za-z0-9_-]` replaced by `_` (never empty, never a
/// dot name).
pub fn safe_name(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if s.is_empty() { "frame".into() } else { s }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_cannot_leave_the_folder() {
        assert_eq!(safe_name("../../etc/passwd"), "______etc_passwd");
        assert_eq!(safe_name(""), "frame");
        assert_eq!(safe_name("frame_0001"), "frame_0001");
    }

    #[cfg(unix)]
    #[test]
    fn a_link_out_is_refused_for_reading_and_replaced_on_writing() {
        let dir = tempfile::tempdir().unwrap();
        let outside = dir.path().join("secret.png");
        fs::write(&outside, b"secret").unwrap();
        let case = dir.path().join("case");
        fs::create_dir(&case).unwrap();
        std::os::unix::fs::symlink(&outside, case.join("hand_mask.png")).unwrap();
        let folder = CaseFolder::create(&case, &[]).unwrap();
        let e = folder.read(CaseFile::HandMask).unwrap_err().to_string();
        assert!(e.contains("outside the case folder"), "{e}");
        folder.write(CaseFile::HandMask, b"mask").unwrap();
        assert_eq!(fs::read(&outside).unwrap(), b"secret");
        assert_eq!(fs::read(case.join("hand_mask.png")).unwrap(), b"mask");
        // A link to a file named on the command line is followed.
        std::os::unix::fs::symlink(&outside, case.join("ossicles.obj")).unwrap();
        let allowed = CaseFolder::create(&case, &[outside.canonicalize().unwrap()]).unwrap();
        assert_eq!(
            allowed.read(CaseFile::Ossicles).unwrap().unwrap(),
            b"secret"
        );
    }
}
