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
        RunError::file(path, format!("cannot write: {e}"))
    })
}
