//! The `incusreg track` JSON, written as the frames come (`{"frames": [...], "model": ...,
//! "pipeline": ...}`): nothing is written before the first entry, so an error on the first frame
//! (a camera of another size, a bad start) leaves standard output empty. With `-o FILE` the
//! entries go to `FILE.partial`, renamed to `FILE` once the document is complete: a file named
//! `FILE` is always whole JSON; a run that fails part-way leaves the `.partial` with the entries
//! so far (an empty one is removed).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use serde_json::{Map, Value, json};

use crate::CliError;

pub struct FramesWriter {
    out: Box<dyn Write>,
    /// The destination, for messages.
    name: String,
    entries: usize,
    /// `(FILE.partial, FILE)` with `-o FILE`.
    files: Option<(PathBuf, PathBuf)>,
    finished: bool,
}

fn write_err(name: &str, e: impl std::fmt::Display) -> CliError {
    CliError::runtime(format!("{name}: cannot write ({e})"))
}

impl FramesWriter {
    /// Standard output, or `FILE.partial` created now (an output that cannot be written fails
    /// before the first frame).
    pub fn create(output: Option<&Path>) -> Result<FramesWriter, CliError> {
        let Some(path) = output else {
            return Ok(FramesWriter {
                out: Box::new(BufWriter::new(std::io::stdout())),
                name: "standard output".into(),
                entries: 0,
                files: None,
                finished: false,
            });
        };
        let mut partial = path.as_os_str().to_owned();
        partial.push(".partial");
        let partial = PathBuf::from(partial);
        let name = path.display().to_string();
        let file =
            File::create(&partial).map_err(|e| write_err(&partial.display().to_string(), e))?;
        Ok(FramesWriter {
            out: Box::new(BufWriter::new(file)),
            name,
            entries: 0,
            files: Some((partial, path.to_path_buf())),
            finished: false,
        })
    }

    fn write(&mut self, text: &str) -> Result<(), CliError> {
        self.out
            .write_all(text.as_bytes())
            .map_err(|e| write_err(&self.name, e))
    }

    /// One frame's entry (the document's opening with the first).
    pub fn entry(&mut self, entry: &Value) -> Result<(), CliError> {
        let sep = if self.entries == 0 {
            "{\n  \"frames\": [\n    "
        } else {
            ",\n    "
        };
        self.write(&format!("{sep}{entry}"))?;
        self.entries += 1;
        Ok(())
    }

    /// Close the frames with the document's other keys; `-o FILE` is then renamed into place.
    pub fn finish(mut self, tail: &Map<String, Value>) -> Result<(), CliError> {
        if self.entries == 0 {
            self.write("{\n  \"frames\": [")?;
        }
        self.write("\n  ]")?;
        for (key, value) in tail {
            self.write(&format!(",\n  {}: {value}", json!(key)))?;
        }
        self.write("\n}\n")?;
        self.out.flush().map_err(|e| write_err(&self.name, e))?;
        if let Some((partial, path)) = &self.files {
            std::fs::rename(partial, path).map_err(|e| {
                CliError::runtime(format!(
                    "{}: cannot rename it to {} ({e})",
                    partial.display(),
                    path.display()
                ))
            })?;
        }
        self.finished = true;
        Ok(())
    }
}

impl Drop for FramesWriter {
    fn drop(&mut self) {
        if let (false, 0, Some((partial, _))) = (self.finished, self.entries, &self.files) {
            let _ = std::fs::remove_file(partial);
        }
    }
}
