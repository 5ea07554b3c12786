//! Results on standard output. A reader that stops early (`gps-cli import-demo --list F | head`)
//! closes the pipe; `print!` panics on that, while [`write`] ends the output quietly.

use std::io::{ErrorKind, Write};

use crate::error::CliError;

/// Writes `text` to standard output and flushes it; a closed pipe is not an error.
pub fn write(text: &str) -> Result<(), CliError> {
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(source) if source.kind() != ErrorKind::BrokenPipe => Err(CliError::Stdout { source }),
        _ => Ok(()),
    }
}
