//! What a command can fail with, and the exit code each kind maps to.
//!
//! | exit | meaning |
//! |---|---|
//! | 0 | success |
//! | 1 | an I/O or internal error (a file could not be written, ...) |
//! | 2 | bad command line (unknown flag, missing argument; from clap) |
//! | 3 | a bad input file (trajectory, disturbance, model, run CSV) |
//! | 4 | a refused value or command (a gain outside its bound, a command the rig refused) |
//! | 5 | an authentication failure (missing, wrong or viewer token; lease held by another) |
//! | 6 | the rig is unreachable (no zenoh connection, no reply) |
//! | 7 | a run ended by a safety trip (with `run start --wait`) |

use std::fmt;
use std::path::Path;

/// The exit code categories.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Exit {
    /// 1: I/O or internal.
    Internal = 1,
    /// 3: a bad input file.
    BadFile = 3,
    /// 4: a refused value or command.
    Refused = 4,
    /// 5: authentication failure.
    Auth = 5,
    /// 6: unreachable rig.
    Unreachable = 6,
    /// 7: a run ended by a safety trip.
    Tripped = 7,
}

/// A failed command: exit category, stable code, and a sentence for people.
#[derive(Debug, Clone, PartialEq)]
pub struct Failure {
    /// Exit category.
    pub exit: Exit,
    /// Stable machine-readable code (the same codes the server uses).
    pub code: String,
    /// What was wrong, where, and what is allowed.
    pub message: String,
}

impl Failure {
    /// A refused value.
    pub fn refused(code: &str, message: impl Into<String>) -> Self {
        Self { exit: Exit::Refused, code: code.to_string(), message: message.into() }
    }

    /// A bad file: the message is prefixed by the path (and the position it may carry).
    pub fn bad_file(path: &Path, code: &str, message: impl fmt::Display) -> Self {
        Self { exit: Exit::BadFile, code: code.to_string(), message: format!("{}: {message}", path.display()) }
    }

    /// A failure of category `exit`.
    pub fn new(exit: Exit, code: &str, message: impl Into<String>) -> Self {
        Self { exit, code: code.to_string(), message: message.into() }
    }

    /// An I/O error on `path`.
    pub fn io(path: &Path, action: &str, err: std::io::Error) -> Self {
        Self { exit: Exit::Internal, code: "io.error".into(), message: format!("cannot {action} {}: {err}", path.display()) }
    }

    /// The process exit code.
    pub fn exit_code(&self) -> i32 {
        self.exit as i32
    }
}

impl fmt::Display for Failure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "error[{}]: {}", self.code, self.message)
    }
}

impl std::error::Error for Failure {}

/// Reads a text file, mapping errors to a [`Failure`].
pub fn read_text(path: &Path) -> Result<String, Failure> {
    let bytes = std::fs::read(path).map_err(|e| Failure::io(path, "read", e))?;
    String::from_utf8(bytes)
        .map_err(|e| Failure::bad_file(path, "file.not_utf8", format!("byte {} is not valid UTF-8; files must be UTF-8 text", e.utf8_error().valid_up_to())))
}

/// Writes a file (creating parent folders), mapping errors to a [`Failure`].
pub fn write_file(path: &Path, contents: impl AsRef<[u8]>) -> Result<(), Failure> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(|e| Failure::io(parent, "create folder", e))?;
    }
    std::fs::write(path, contents).map_err(|e| Failure::io(path, "write", e))
}
