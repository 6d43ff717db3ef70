//! [`WireError`]: why bytes did not decode, with what was being read and where.

use super::Version;

/// Why bytes did not decode. Offsets count from the start of the datagram (header included).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum WireError {
    /// Fewer bytes than the field needs.
    #[error("truncated: {what} at byte {offset} needs {needed} bytes, only {available} left")]
    Truncated {
        /// What was being read.
        what: &'static str,
        /// Where.
        offset: usize,
        /// Bytes it needs.
        needed: usize,
        /// Bytes that remain.
        available: usize,
    },
    /// A count that is negative or cannot fit in the bytes that remain.
    #[error(
        "impossible count: {what} at byte {offset} is {count}, but {remaining} bytes left hold at most {max}"
    )]
    BadCount {
        /// What was counted.
        what: &'static str,
        /// Where the count is.
        offset: usize,
        /// The count read.
        count: i64,
        /// Bytes left after the count.
        remaining: usize,
        /// Largest count those bytes could hold.
        max: usize,
    },
    /// A 4.1+ section or description size that is negative or runs past the end.
    #[error("bad size: {what} at byte {offset} is {size}, but only {remaining} bytes follow")]
    BadSize {
        /// What the size is of.
        what: &'static str,
        /// Where the size is.
        offset: usize,
        /// The size read.
        size: i64,
        /// Bytes left after it.
        remaining: usize,
    },
    /// A 4.1+ section or description whose contents do not fill its announced size.
    #[error(
        "size mismatch: {what} at byte {offset} announces {size} bytes but its contents take {used}: wrong bitstream version?"
    )]
    SizeMismatch {
        /// What the size is of.
        what: &'static str,
        /// Where its contents start.
        offset: usize,
        /// The announced size.
        size: usize,
        /// Bytes the contents took.
        used: usize,
    },
    /// A NUL-terminated string with no NUL before the end.
    #[error("unterminated string: {what} at byte {offset} has no NUL before the end")]
    Unterminated {
        /// Which string.
        what: &'static str,
        /// Where it starts.
        offset: usize,
    },
    /// The header's length does not match the datagram.
    #[error(
        "length mismatch: the header announces a {declared}-byte payload, the datagram carries {actual}"
    )]
    LengthMismatch {
        /// Payload length in the header.
        declared: usize,
        /// Bytes after the header.
        actual: usize,
    },
    /// A message of another kind than the function decodes.
    #[error("expected message {expected} ({expected_name}), got {got} ({got_name})")]
    WrongMessage {
        /// The id wanted.
        expected: u16,
        /// Its name.
        expected_name: &'static str,
        /// The id found.
        got: u16,
        /// Its name.
        got_name: &'static str,
    },
    /// The end-of-data tag of a frame is not 0.
    #[error("end-of-data tag at byte {offset} is {value}, not 0: wrong bitstream version?")]
    BadEndTag {
        /// Where the tag is.
        offset: usize,
        /// Its value.
        value: i32,
    },
    /// Bytes left after the last field.
    #[error(
        "{what} ends at byte {offset} but the payload goes on to byte {end}: wrong bitstream version?"
    )]
    TrailingBytes {
        /// What ended.
        what: &'static str,
        /// Where it ended.
        offset: usize,
        /// Where the payload ends.
        end: usize,
    },
    /// A bitstream version whose layout is not known.
    #[error("bitstream {version} is not supported: {reason}")]
    UnsupportedVersion {
        /// The version.
        version: Version,
        /// Why.
        reason: &'static str,
    },
    /// A data description type that cannot be decoded (or skipped) in this version.
    #[error("data description at byte {offset} has type {kind}, {reason}")]
    UnknownDescription {
        /// The type read.
        kind: i32,
        /// Where it is.
        offset: usize,
        /// Why it cannot be decoded.
        reason: &'static str,
    },
    /// Version inference found no layout that decodes the payload exactly.
    #[error("no known bitstream layout decodes this {what} exactly: {attempts}")]
    NoLayoutFits {
        /// Frame or model definitions.
        what: &'static str,
        /// What each candidate layout said, newest first.
        attempts: String,
    },
}
