//! Writing outputs so that nothing half-written is ever left: write a temporary file in the
//! destination's folder, flush it to disk, then rename it into place.

use std::io::Write;
use std::path::Path;

use crate::error::RunError;

/// Writes `bytes` to `path` atomically (temporary sibling file + rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), RunError> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = path
        .file_name()
        .ok_or_else(|| RunError::file(path, "not a file path"))?;
    let tmp = dir.join(format!(".{}.tmp", name.to_string_lossy()));
    let result = (|| -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    result.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        RunError::file_because(path, "cannot write", e)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::cause_of;

    /// A write into a folder that does not exist fails naming the file, with the I/O error
    /// both in the message and as the source, so that a caller can tell its kind.
    #[test]
    fn a_failed_write_keeps_the_io_error_as_its_source() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("missing").join("out.json");
        let error = write_atomic(&path, b"{}").unwrap_err();
        let io = cause_of::<std::io::Error>(&error).expect("an I/O error in the source chain");
        assert_eq!(io.kind(), std::io::ErrorKind::NotFound);
        assert_eq!(
            error.to_string(),
            format!("{}: cannot write: {io}", path.display())
        );
    }
}
