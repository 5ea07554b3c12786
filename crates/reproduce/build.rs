//! Embeds an rpath to libtorch's folder so that this crate's test binaries (which link
//! gps-policy's libtorch trainer) run without LD_LIBRARY_PATH, as gps-cli's build script does
//! for the binary. The folder is the one tch's build script linked against: `$LIBTORCH/lib`
//! (set for the workspace in `.cargo/config.toml`).

fn main() {
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    if let Ok(libtorch) = std::env::var("LIBTORCH") {
        let lib = std::path::Path::new(&libtorch).join("lib");
        println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib.display());
    }
}
