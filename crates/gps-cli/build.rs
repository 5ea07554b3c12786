//! Embeds an rpath to libtorch's folder so that `gps-cli` runs without LD_LIBRARY_PATH.
//! The folder is the one tch's build script linked against: `$LIBTORCH/lib` (set for the
//! workspace in `.cargo/config.toml`).

fn main() {
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    if let Ok(libtorch) = std::env::var("LIBTORCH") {
        let lib = std::path::Path::new(&libtorch).join("lib");
        println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib.display());
    }
}
