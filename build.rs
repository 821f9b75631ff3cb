//! Build-time provenance for `manifest.json`: git commit (with a fallback outside a git
//! checkout), build profile, target, rustc and the wgpu version from Cargo.lock.

use std::path::Path;
use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).current_dir(env!("CARGO_MANIFEST_DIR")).output().ok()?;
    out.status.success().then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=Cargo.lock");
    println!("cargo:rerun-if-env-changed=SWEEP_GPU_GIT_COMMIT");
    // Packagers building from a tarball can name the commit themselves.
    let (commit, dirty) = match std::env::var("SWEEP_GPU_GIT_COMMIT") {
        Ok(c) if !c.is_empty() => (c, "unknown".to_string()),
        _ => match git(&["rev-parse", "HEAD"]) {
            Some(c) => {
                // Rerun when HEAD moves (a commit, a checkout) or a tracked source changes.
                for p in ["HEAD", "packed-refs"] {
                    if let Some(p) = git(&["rev-parse", "--git-path", p]) {
                        println!("cargo:rerun-if-changed={}", dir.join(p).display());
                    }
                }
                if let Some(r) = git(&["symbolic-ref", "-q", "HEAD"]) {
                    if let Some(p) = git(&["rev-parse", "--git-path", &r]) {
                        println!("cargo:rerun-if-changed={}", dir.join(p).display());
                    }
                }
                for p in ["src", "shaders", "Cargo.toml"] {
                    println!("cargo:rerun-if-changed={p}");
                }
                let clean = Command::new("git")
                    .args(["diff", "--quiet", "HEAD", "--", "src", "shaders", "Cargo.toml", "Cargo.lock", "build.rs"])
                    .current_dir(dir)
                    .status()
                    .map(|s| s.success());
                (c, clean.map_or("unknown", |c| if c { "false" } else { "true" }).to_string())
            }
            None => {
                // git failed (not a checkout, no git, or a transient failure): look again once
                // the repository changes, rather than keep "unknown" until build.rs does.
                if dir.join(".git").exists() {
                    println!("cargo:rerun-if-changed={}", dir.join(".git").display());
                }
                ("unknown".to_string(), "unknown".to_string())
            }
        },
    };
    println!("cargo:rustc-env=SWEEP_GPU_GIT_COMMIT={commit}");
    println!("cargo:rustc-env=SWEEP_GPU_GIT_DIRTY={dirty}");
    let var = |k: &str| std::env::var(k).unwrap_or_else(|_| "unknown".into());
    println!("cargo:rustc-env=SWEEP_GPU_BUILD_PROFILE={}", var("PROFILE"));
    println!("cargo:rustc-env=SWEEP_GPU_OPT_LEVEL={}", var("OPT_LEVEL"));
    println!("cargo:rustc-env=SWEEP_GPU_TARGET={}", var("TARGET"));
    let rustc = Command::new(var("RUSTC"))
        .arg("-V")
        .output()
        .ok()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "unknown".into());
    println!("cargo:rustc-env=SWEEP_GPU_RUSTC={rustc}");
    let lock = std::fs::read_to_string(dir.join("Cargo.lock")).unwrap_or_default();
    let wgpu = lock
        .split("[[package]]")
        .find(|p| p.lines().any(|l| l.trim() == "name = \"wgpu\""))
        .and_then(|p| p.lines().find_map(|l| l.trim().strip_prefix("version = ")))
        .map_or("unknown".to_string(), |v| v.trim_matches('"').to_string());
    println!("cargo:rustc-env=SWEEP_GPU_WGPU_VERSION={wgpu}");
}
