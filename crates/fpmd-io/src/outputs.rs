//! The append-only outputs of a run (`thermo.csv`, the trajectory): each knows its
//! length and the fingerprint of its bytes as they are written, which the checkpoint
//! records; a resume checks both before it cuts the file back to the checkpoint, so
//! that a checkpoint is only ever continued in the folder of its own run.

use crate::checkpoint::{fingerprint_of_file, Fingerprinter};
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// Why an output cannot be continued.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ResumeError {
    /// The file is not the one the checkpoint's run wrote (bad input: nothing was
    /// changed).
    Mismatch(String),
    /// The file could not be read, cut or opened.
    Io(String),
}

impl ResumeError {
    /// The message.
    pub fn message(&self) -> &str {
        match self {
            ResumeError::Mismatch(m) | ResumeError::Io(m) => m,
        }
    }
}

/// An output file being appended to.
pub struct AppendFile {
    file: BufWriter<File>,
    len: u64,
    fingerprint: Fingerprinter,
    path: PathBuf,
}

/// Check, before anything is cut, that the first `len` bytes of the output at `path`
/// are those that the run of the checkpoint `ckpt` wrote (`expected`: their
/// fingerprint, where the checkpoint recorded it); returns the fingerprint to continue
/// from.
pub fn check_prefix(path: &Path, len: u64, expected: Option<u64>, ckpt: &Path) -> Result<Fingerprinter, ResumeError> {
    let have = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    let found = fingerprint_of_file(path, len)
        .map_err(|e| ResumeError::Io(format!("cannot read {} to continue it: {e}", path.display())))?;
    let Some(found) = found else {
        return Err(ResumeError::Mismatch(format!(
            "{} holds {have} bytes, fewer than the {len} it had at the checkpoint {}: it was changed since, or \
             the checkpoint belongs to another run; nothing was changed",
            path.display(),
            ckpt.display()
        )));
    };
    if expected.is_some_and(|x| x != found) {
        return Err(ResumeError::Mismatch(format!(
            "{} is not the output of the run in {}: its first {len} bytes differ from those that run wrote (the \
             checkpoint belongs to another run, or the file was changed); nothing was changed. Resume a \
             checkpoint in its own run's folder, or start a new run with --output",
            path.display(),
            ckpt.display()
        )));
    }
    // An older checkpoint recorded only the length: continue from what is there.
    Ok(Fingerprinter::from_value(found))
}

impl AppendFile {
    /// A new, empty file at `path`.
    pub fn create(path: PathBuf) -> Result<Self, String> {
        let f = File::create(&path).map_err(|e| format!("cannot create {}: {e}", path.display()))?;
        Ok(AppendFile {
            file: BufWriter::new(f),
            len: 0,
            fingerprint: Fingerprinter::default(),
            path,
        })
    }

    /// Open for appending after cutting the file back to `len` bytes, whose
    /// fingerprint [`check_prefix`] gave.
    pub fn resume(path: PathBuf, len: u64, fingerprint: Fingerprinter) -> Result<Self, ResumeError> {
        let io = |what: &str, e: std::io::Error| ResumeError::Io(format!("cannot {what} {}: {e}", path.display()));
        let mut f = OpenOptions::new()
            .read(true)
            .write(true)
            .open(&path)
            .map_err(|e| io("open", e))?;
        let have = f.metadata().map(|m| m.len()).map_err(|e| io("read", e))?;
        if have < len {
            return Err(ResumeError::Mismatch(format!(
                "{} holds {have} bytes, fewer than the {len} it had at the checkpoint: it was changed since; \
                 cannot continue this run consistently",
                path.display()
            )));
        }
        f.set_len(len).map_err(|e| io("cut back to the checkpoint", e))?;
        f.seek(SeekFrom::End(0)).map_err(|e| io("seek in", e))?;
        Ok(AppendFile {
            file: BufWriter::new(f),
            len,
            fingerprint,
            path,
        })
    }

    /// Append `s`.
    pub fn write(&mut self, s: &str) -> Result<(), String> {
        self.file
            .write_all(s.as_bytes())
            .map_err(|e| format!("cannot write {}: {e}", self.path.display()))?;
        self.len += s.len() as u64;
        self.fingerprint.update(s.as_bytes());
        Ok(())
    }

    /// Write out what is buffered.
    pub fn flush(&mut self) -> Result<(), String> {
        self.file
            .flush()
            .map_err(|e| format!("cannot write {}: {e}", self.path.display()))
    }

    /// The bytes written so far (after the cut of a resume, counted from the start).
    pub fn len(&self) -> u64 {
        self.len
    }

    /// Whether nothing is written yet.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The fingerprint of every byte of the file so far.
    pub fn fingerprint(&self) -> u64 {
        self.fingerprint.value()
    }
}
