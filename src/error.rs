//! Two kinds of failure, two exit codes: bad input (2) and runtime/I-O (1); and
//! a run stopped by SIGINT/SIGTERM after checkpointing (128 + the signal).

use std::fmt;

#[derive(Debug)]
pub enum Error {
    /// The user's input is invalid: one line naming file, key and allowed range.
    Input(String),
    /// Something failed while running or writing (I/O, blow-up).
    Runtime(String),
    /// Stopped by a signal after writing a checkpoint: exit 128 + the signal.
    Stopped(String, i32),
}

impl Error {
    pub fn input(msg: impl Into<String>) -> Self {
        Error::Input(msg.into())
    }
    pub fn runtime(msg: impl Into<String>) -> Self {
        Error::Runtime(msg.into())
    }
    /// The same kind of error with its message rewritten (e.g. a context prefix).
    pub fn map_message(self, f: impl FnOnce(String) -> String) -> Self {
        match self {
            Error::Input(m) => Error::Input(f(m)),
            Error::Runtime(m) => Error::Runtime(f(m)),
            Error::Stopped(m, s) => Error::Stopped(f(m), s),
        }
    }
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Input(_) => 2,
            Error::Runtime(_) => 1,
            Error::Stopped(_, sig) => 128 + sig,
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Input(m) | Error::Runtime(m) | Error::Stopped(m, _) => f.write_str(m),
        }
    }
}

impl std::error::Error for Error {}

pub type Result<T> = std::result::Result<T, Error>;
