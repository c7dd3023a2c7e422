//! Embeds where the binary comes from (read by src/experiment/provenance.rs): the git commit and whether the
//! tree was dirty when it was built, Cargo.lock's sha256 and the rustc version. Outside a git
//! checkout (a crates.io tarball) the commit reads "unknown". With the `mkl` feature it also
//! records MKL's library folder as the binaries' run path, so they find libiomp5.so (which
//! intel-mkl-src links dynamically when it lies beside libiomp5.a, as in PyPI's intel-openmp).

use std::process::Command;

fn output(cmd: &str, args: &[&str]) -> Option<String> {
    let o = Command::new(cmd).args(args).output().ok().filter(|o| o.status.success())?;
    Some(String::from_utf8_lossy(&o.stdout).trim().to_string())
}

fn main() {
    let commit = output("git", &["rev-parse", "HEAD"]).unwrap_or_else(|| "unknown".into());
    let dirty = commit != "unknown"
        && output("git", &["status", "--porcelain", "--untracked-files=no"]).is_some_and(|s| !s.is_empty());
    let lock = std::fs::read("Cargo.lock").map(|b| sha256_hex(&b)).unwrap_or_else(|_| "unknown".into());
    let rustc = std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into());
    let rustc_version = output(&rustc, &["--version"]).unwrap_or_else(|| "unknown".into());
    println!("cargo:rustc-env=BRAINSAD_GIT_COMMIT={commit}");
    println!("cargo:rustc-env=BRAINSAD_GIT_DIRTY={dirty}");
    println!("cargo:rustc-env=BRAINSAD_CARGO_LOCK_SHA256={lock}");
    println!("cargo:rustc-env=BRAINSAD_RUSTC={rustc_version}");
    // Rebuilt when the sources change (the dirty flag) or a commit moves HEAD or the index.
    for p in ["src", "crates", "ablations", "baselines", "experiments", "Cargo.toml", "Cargo.lock", "build.rs"] {
        println!("cargo:rerun-if-changed={p}");
    }
    if std::env::var_os("CARGO_FEATURE_MKL").is_some() {
        println!("cargo:rerun-if-env-changed=MKLROOT");
        match std::env::var("MKLROOT") {
            Ok(root) => println!("cargo:rustc-link-arg=-Wl,-rpath,{root}/lib"),
            Err(_) => println!(
                "cargo:warning=the mkl feature without MKLROOT: set MKLROOT=\"$(bash scripts/mkl-setup.sh)\" (docs/performance.md)"
            ),
        }
    }
    // (A missing path would rerun the script on every build, so only existing ones.)
    let head_ref = output("git", &["symbolic-ref", "-q", "HEAD"]);
    for git in ["HEAD", "index", "packed-refs"].into_iter().chain(head_ref.as_deref()) {
        if let Some(p) = output("git", &["rev-parse", "--git-path", git]).filter(|p| std::path::Path::new(p).exists()) {
            println!("cargo:rerun-if-changed={p}");
        }
    }
}

fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::{Digest, Sha256};
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}
