//! Two things this crate's build needs:
//!
//! - An rpath to libtorch's folder so that this crate's test binaries (which link
//!   gps-policy's libtorch trainer) run without LD_LIBRARY_PATH, as gps-cli's build script does
//!   for the binary. The folder is the one tch's build script linked against: `$LIBTORCH/lib`
//!   (set for the workspace in `.cargo/config.toml`).
//! - `GPS_BUILD_COMMIT`, the commit the build's sources are (`crate::BUILD_COMMIT`, which a
//!   reproduce report names): `git rev-parse --short HEAD` of the workspace's checkout, with
//!   `-dirty` when a tracked file of the build's sources (`crates/`, `Cargo.toml`,
//!   `Cargo.lock`, `.cargo/`) differs from it, or `unknown` without git or a checkout of this
//!   workspace (a source tarball). The script reruns when HEAD or the branch it names moves
//!   and when a file of those sources changes, so the value stays current; it never fails the
//!   build.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The sources of the build, relative to the workspace root: what `-dirty` is about.
const SOURCES: [&str; 4] = ["crates", "Cargo.toml", "Cargo.lock", ".cargo"];

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    if let Ok(libtorch) = std::env::var("LIBTORCH") {
        let lib = Path::new(&libtorch).join("lib");
        println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib.display());
    }
    let manifest = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("set by cargo"));
    let root = manifest.join("../..");
    println!(
        "cargo:rustc-env=GPS_BUILD_COMMIT={}",
        build_commit(&root).unwrap_or_else(|| "unknown".into())
    );
}

/// `git ARGS` run in `dir`, its trimmed stdout if it ran and succeeded.
fn git(dir: &Path, args: &[&str]) -> Option<String> {
    let output = Command::new("git")
        .arg("-C")
        .arg(dir)
        .args(args)
        .output()
        .ok()
        .filter(|o| o.status.success())?;
    Some(String::from_utf8_lossy(&output.stdout).trim().to_string())
}

/// The commit of the checkout at `root`, watched for changes (module doc); None unless `root`
/// is the top of a git checkout (not, say, a tarball unpacked inside another repository).
fn build_commit(root: &Path) -> Option<String> {
    let top = git(root, &["rev-parse", "--show-toplevel"])?;
    if Path::new(&top).canonicalize().ok()? != root.canonicalize().ok()? {
        return None;
    }
    let hash = git(root, &["rev-parse", "--short", "HEAD"]).filter(|h| !h.is_empty())?;
    watch_head(root);
    for source in SOURCES {
        watch(&root.join(source));
    }
    // `--no-optional-locks`: no refresh of the index, which would be a change to watch.
    let mut status = vec![
        "--no-optional-locks",
        "status",
        "--porcelain",
        "--untracked-files=no",
        "--",
    ];
    status.extend(SOURCES);
    let dirty = git(root, &status).is_some_and(|s| !s.is_empty());
    Some(if dirty { format!("{hash}-dirty") } else { hash })
}

/// Reruns the script when HEAD moves: its file (another branch or commit checked out), the
/// branch it names (a commit), and `packed-refs` (where a branch may be kept instead). In a
/// worktree these are in different folders, which `git rev-parse --git-path` finds.
fn watch_head(root: &Path) {
    let git_path = |name: &str| git(root, &["rev-parse", "--git-path", name]).map(|p| root.join(p));
    if let Some(head) = git_path("HEAD") {
        watch(&head);
    }
    if let Some(packed) = git_path("packed-refs") {
        watch(&packed);
    }
    if let Some(branch) = git(root, &["symbolic-ref", "-q", "HEAD"]) {
        if let Some(file) = git_path(&branch) {
            if file.exists() {
                watch(&file);
            } else if let Some(folder) = file.parent() {
                // A branch kept in packed-refs only: its loose file appears at the next
                // commit, in this folder.
                watch(folder);
            }
        }
    }
}

/// `cargo:rerun-if-changed` for a path that exists: cargo reruns a script at every build
/// for a missing one.
fn watch(path: &Path) {
    if path.exists() {
        println!("cargo:rerun-if-changed={}", path.display());
    }
}
