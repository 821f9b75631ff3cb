//! `report.html` as a browser shows it: a headless Chromium screenshot of a run's page. Skipped,
//! with the reason, when no Chromium is installed (the page's structure, links and figure list
//! are tested in `src/plot/tests.rs` without a browser).

use std::path::Path;
use std::process::Command;

/// The first Chromium-like browser on `PATH`.
fn chromium() -> Option<&'static str> {
    ["chromium", "chromium-browser", "google-chrome", "google-chrome-stable"]
        .into_iter()
        .find(|b| Command::new(b).arg("--version").output().is_ok_and(|o| o.status.success()))
}

#[test]
fn headless_chromium_renders_the_report_page() {
    let Some(browser) = chromium() else {
        eprintln!("report screenshot skipped: no chromium, chromium-browser or google-chrome on PATH");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let spec = dir.path().join("r.toml");
    std::fs::write(
        &spec,
        "name = \"r\"\n[laws]\nenabled = [\"hertz\", \"cubic\"]\n[axes]\nspeed_rad_s = [300, 600, 900]\n\
         clearance_um = [10, 40]\n[integration]\nsteps_per_rev = 128\ntransient_revs = 32\nrecord_revs = 32\n",
    )
    .unwrap();
    let out = dir.path().join("out");
    let o = Command::new(env!("CARGO_BIN_EXE_sweep-gpu"))
        .args(["run", "--backend", "cpu", "-q", "--out"])
        .arg(&out)
        .arg(&spec)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let page = out.join("report.html");
    let shot = dir.path().join("shot.png");
    let o = Command::new(browser)
        .args(["--headless", "--no-sandbox", "--disable-gpu", "--window-size=1280,2000"])
        .arg(format!("--screenshot={}", shot.display()))
        .arg(format!("file://{}", page.display()))
        .output()
        .unwrap();
    assert!(o.status.success(), "{browser}: {}", String::from_utf8_lossy(&o.stderr));
    let png = std::fs::read(&shot).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "a PNG");
    // Width and height from the IHDR chunk: the window asked for.
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    assert_eq!((be(&png[16..20]), be(&png[20..24])), (1280, 2000));
    // A page of text, tables and inline figures compresses far worse than a blank one (a blank
    // 1280 × 2000 screenshot is a few kB).
    assert!(png.len() > 50_000, "{} bytes: the page looks empty", png.len());
    assert!(Path::new(&out.join("figures")).is_dir());
}
