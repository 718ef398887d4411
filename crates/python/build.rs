//! Embeds a digest of the Rust sources the extension is built from (`ASYNCNAV_SOURCE_DIGEST`,
//! read as `asyncnav._core.SOURCE_DIGEST`): the experiment cells record it, so that a cell
//! flown by other simulator code is flown again rather than reused. FNV-1a over every
//! crate's manifest and `src` files (paths and bytes, in sorted order) and the lock file: a
//! change detector, not a checksum against tampering, so no hashing crate is pulled in.

use std::env;
use std::fs;
use std::path::{Path, PathBuf};

fn main() {
    let manifest = PathBuf::from(env::var("CARGO_MANIFEST_DIR").expect("cargo sets it"));
    let crates = manifest.join("..");
    let mut files = Vec::new();
    if let Ok(entries) = fs::read_dir(&crates) {
        for entry in entries.flatten() {
            let dir = entry.path();
            files.push(dir.join("Cargo.toml"));
            collect(&dir.join("src"), &mut files);
            println!("cargo:rerun-if-changed={}", dir.join("src").display());
        }
    }
    files.push(crates.join("..").join("Cargo.lock"));
    files.retain(|f| f.is_file());
    files.sort();
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    for path in &files {
        println!("cargo:rerun-if-changed={}", path.display());
        let name = path.strip_prefix(&crates).unwrap_or(path).to_string_lossy();
        let bytes = fs::read(path).unwrap_or_default();
        for byte in name.bytes().chain(bytes) {
            hash = (hash ^ u64::from(byte)).wrapping_mul(0x0100_0000_01b3);
        }
    }
    println!("cargo:rustc-env=ASYNCNAV_SOURCE_DIGEST={hash:016x}");
}

/// Every file under `dir`, recursively.
fn collect(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            println!("cargo:rerun-if-changed={}", path.display());
            collect(&path, out);
        } else {
            out.push(path);
        }
    }
}
