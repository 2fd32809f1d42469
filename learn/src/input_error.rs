//! An error caused by what the user gave (a flag, a file, a name): the CLI
//! exits with code 2 for these, 1 for failures of the run itself.

/// An error in the user's input, with its message.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct InputError(pub String);
