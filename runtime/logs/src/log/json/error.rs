//! Where and why the scanner stopped: a message and a byte offset into the record.

/// Where and why the scanner stopped.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ScanError {
    /// Byte offset into the record.
    pub pos: usize,
    pub msg: &'static str,
}

impl std::fmt::Display for ScanError {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "{} at byte {}", self.msg, self.pos)
    }
}

pub type Scan<T> = Result<T, ScanError>;
