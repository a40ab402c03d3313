//! The exit codes every binary of the set shares (outputs.md's table states them).

/// The run passed (or the command did what it was asked).
pub const PASSED: u8 = 0;
/// The run ran and did not pass; the last line of its report says why.
pub const FAILED: u8 = 1;
/// Nothing ran, or the run could not be set up or supervised: an error names what broke.
pub const ERROR: u8 = 2;
/// An output write failed (EX_IOERR of sysexits.h): the run was stopped in order.
pub const WRITE_FAILED: u8 = 74;
