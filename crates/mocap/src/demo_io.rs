//! Demonstration JSON files: atomic writing and checked reading.

use std::io::Write;
use std::path::Path;

use lfd_core::Demo;

use crate::error::ImportError;

/// Validates `demo` (without a layout), then writes it as pretty JSON to a temporary file in
/// the same directory and renames it over `path`, so `path` never holds a partial file.
pub fn write_demo_atomic(path: &Path, demo: &Demo) -> Result<(), ImportError> {
    demo.validate(None).map_err(|e| ImportError::InvalidDemo {
        file: path.to_path_buf(),
        source: e.into(),
    })?;
    let mut text = serde_json::to_string_pretty(demo).map_err(|e| ImportError::InvalidDemo {
        file: path.to_path_buf(),
        source: e.into(),
    })?;
    text.push('\n');
    write_atomic(path, text.as_bytes())
}

/// Writes a demonstration's positions as a plain CSV ([`crate::csv::plain_csv_of_demo`]),
/// through a temporary file and a rename like [`write_demo_atomic`].
pub fn write_demo_csv(path: &Path, demo: &Demo) -> Result<(), ImportError> {
    let text = crate::csv::plain_csv_of_demo(demo).map_err(|reason| ImportError::InvalidDemo {
        file: path.to_path_buf(),
        source: reason.into(),
    })?;
    write_atomic(path, text.as_bytes())
}

/// Writes `bytes` to a temporary file next to `path`, syncs it and renames it over `path`.
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ImportError> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    let file_name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "demo".into());
    let tmp = dir.join(format!(".{file_name}.tmp-{}", std::process::id()));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(|source| ImportError::Io {
        file: path.to_path_buf(),
        source,
    })
}

/// Reads a demonstration JSON file: syntax and field errors carry the line and column, then
/// [`Demo::validate`] checks the shapes, finiteness and Σ.
pub fn read_demo(path: &Path) -> Result<Demo, ImportError> {
    let text = std::fs::read_to_string(path).map_err(|source| ImportError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    // serde_path_to_error names the field that failed (e.g. `rate_hz`), not only its place.
    let mut deserializer = serde_json::Deserializer::from_str(&text);
    let demo: Demo = serde_path_to_error::deserialize(&mut deserializer).map_err(|e| {
        let field = e.path().to_string();
        let inner = e.into_inner();
        ImportError::Json {
            file: path.to_path_buf(),
            line: inner.line(),
            column: inner.column(),
            reason: if field == "." {
                inner.to_string()
            } else {
                format!("field `{field}`: {inner}")
            },
        }
    })?;
    demo.validate(None).map_err(|e| ImportError::InvalidDemo {
        file: path.to_path_buf(),
        source: e.into(),
    })?;
    Ok(demo)
}
