//! One module per verb.
pub mod clean;
pub mod convert;
pub mod demo;
pub mod info;
pub mod inspect;
pub mod register;
pub mod roundtrip;
pub mod synth;

/// Error type of the verbs: anything displayable, printed once by `main`.
pub type CmdResult = Result<std::process::ExitCode, Box<dyn std::error::Error>>;
