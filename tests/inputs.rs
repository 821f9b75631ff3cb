//! Input checks: safe paths (`name`, values read back from CSV files), geometry sanity, and
//! messages (each once, the right line also inside inline tables, long values elided).

use assert_cmd::Command;
use predicates::prelude::*;
use predicates::str::contains;
use std::path::{Path, PathBuf};
use sweep_gpu::model::Bearing;
use sweep_gpu::spec::{parse, SpecError};

fn bin() -> Command {
    Command::cargo_bin("sweep-gpu").unwrap()
}

/// Every file and directory under `root`, sorted.
fn tree(root: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p.clone());
            }
            out.push(p);
        }
    }
    out.sort();
    out
}

const SMALL: &str = "backend = \"cpu\"\n[axes]\nspeed_rad_s = [300, 500]\nclearance_um = [10, 20]\n\
                     [integration]\nsettle = \"fixed\"\ntransient_revs = 4\nrecord_revs = 16\nlyapunov = \"off\"\n";

#[test]
fn name_must_be_an_identifier() {
    // A leading `.` would name one of a run's own siblings (`.base.staging`, `.base.old-1`).
    for bad in ["..", ".", "/abs/x", "a/b", "../up", "a\\\\b", "", "tab\\there", "x y", "ünï", ".x", ".base.staging"]
    {
        let text = format!("name = \"{bad}\"\n[axes]\nspeed_rad_s = 300\n");
        let err = parse(&text, "n.toml").expect_err(bad);
        let msg = err.to_string();
        assert!(msg.contains("invalid `name`") && msg.contains("identifier"), "{bad:?}: {msg}");
        assert!(msg.contains("line 1:"), "{msg}");
    }
    let long = "x".repeat(101);
    assert!(parse(&format!("name = \"{long}\"\n[axes]\nspeed_rad_s = 300\n"), "n.toml").is_err());
    for good in ["quick", "fig9_clearance", "run-2.v3", "x.", "A1"] {
        let s = parse(&format!("name = \"{good}\"\n[axes]\nspeed_rad_s = 300\n"), "n.toml").unwrap();
        assert_eq!(s.output.dir, Path::new("out").join(good));
        assert_eq!(s.output.dir.components().count(), 2, "one directory inside out/");
    }
}

#[test]
fn a_run_named_dot_dot_or_absolute_writes_nothing_outside_out() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["..", "/abs/x", "../../escape"] {
        let spec = dir.path().join("s.toml");
        std::fs::write(&spec, format!("name = \"{name}\"\n{SMALL}")).unwrap();
        let before = tree(dir.path());
        bin().current_dir(dir.path()).arg("run").arg(&spec).arg("-q").assert().code(2).stderr(contains("`name`"));
        assert_eq!(tree(dir.path()), before, "{name:?}: nothing written");
    }
    assert!(!Path::new("/abs/x").exists());
}

#[test]
fn values_read_from_csv_never_form_paths() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("a").join("run");
    let spec = dir.path().join("s.toml");
    std::fs::write(&spec, format!("name = \"paths\"\n{SMALL}")).unwrap();
    bin().arg("run").arg(&spec).args(["-q", "--out"]).arg(&out).assert().success();
    let points = out.join("points.csv");
    let text = std::fs::read_to_string(&points).unwrap();
    assert!(text.contains(",hertz,"));
    for evil in ["../../../evil", "/tmp/evil", "..", "x/y"] {
        std::fs::write(&points, text.replace(",hertz,", &format!(",{evil},"))).unwrap();
        std::fs::remove_dir_all(out.join("figures")).ok();
        let before = tree(dir.path());
        // `--no-verify`: the edit is deliberate (the manifest check would refuse it first).
        bin()
            .arg("plot")
            .arg("--no-verify")
            .arg(&out)
            .assert()
            .code(2)
            .stderr(contains("points.csv").and(contains("column `law`")).and(contains("line 2")));
        let after = tree(dir.path());
        let new: Vec<_> = after.iter().filter(|p| !before.contains(p)).collect();
        assert!(new.iter().all(|p| p.starts_with(out.join("figures"))), "{evil:?}: wrote {new:?}");
        assert!(!Path::new("/tmp/evil.png").exists() && !dir.path().join("evil").exists());
    }
    // A well-formed other law still draws inside figures/, named in the titles (laws are
    // panels, not file names) and so in the captions of report.html.
    std::fs::write(&points, text.replace(",hertz,", ",Mine-2,")).unwrap();
    bin().arg("plot").arg("--no-verify").arg(&out).assert().success();
    assert!(!tree(&out.join("figures")).is_empty());
    assert!(std::fs::read_to_string(out.join("report.html")).unwrap().contains("mine-2 law"));
}

#[test]
fn the_skf_6312_preset_passes_the_geometry_checks() {
    assert!(Bearing::SKF_6312.validate("bearing.").is_ok());
    let explicit = "[bearing]\nn_balls = 8\nball_diameter_mm = 22.02\ninner_race_radius_mm = 36.81\n\
                    outer_race_radius_mm = 58.835\n[axes]\nspeed_rad_s = 300\n";
    assert_eq!(parse(explicit, "b.toml").unwrap().bearing, Bearing::SKF_6312);
    // As many balls of that size as fit: 13 (neighbouring centres 22.99 mm apart).
    assert!(Bearing { n_balls: 13, ..Bearing::SKF_6312 }.validate("bearing.").is_ok());
}

#[test]
fn a_ball_larger_than_the_gap_between_the_raceways_is_an_error_naming_the_keys() {
    let b = Bearing { ball_diameter_mm: 23.0, ..Bearing::SKF_6312 };
    let e = b.validate("bearing.").unwrap_err();
    assert_eq!(e.key, "bearing.ball_diameter_mm");
    let msg = e.to_string();
    assert!(
        msg.contains("23") && msg.contains("outer_race_radius_mm") && msg.contains("inner_race_radius_mm"),
        "{msg}"
    );
    // The groove allowance: 1% of the 22.025 mm gap.
    assert!(Bearing { ball_diameter_mm: 22.2, ..Bearing::SKF_6312 }.validate("").is_ok());
    assert!(Bearing { ball_diameter_mm: 22.3, ..Bearing::SKF_6312 }.validate("").is_err());
    let text = "[bearing]\nn_balls = 8\nball_diameter_mm = 30\ninner_race_radius_mm = 36.81\n\
                outer_race_radius_mm = 58.835\n[axes]\nspeed_rad_s = 300\n";
    let msg = parse(text, "b.toml").unwrap_err().to_string();
    assert!(msg.contains("line 3:") && msg.contains("bearing.ball_diameter_mm") && msg.contains("raceways"), "{msg}");
}

#[test]
fn balls_that_overlap_around_the_pitch_circle_are_an_error_naming_the_keys() {
    let e = Bearing { n_balls: 14, ..Bearing::SKF_6312 }.validate("bearing.").unwrap_err();
    assert_eq!(e.key, "bearing.n_balls");
    let msg = e.to_string();
    assert!(msg.contains("14") && msg.contains("bearing.ball_diameter_mm") && msg.contains("overlap"), "{msg}");
    assert!(msg.contains("at most 13 balls"), "{msg}");
    // Small balls in a thin ring: within the gap, but 64 of them do not fit around.
    let ring = Bearing::with_geometry(64, 9.0, 80.0, 90.0);
    assert!(ring.validate("").unwrap_err().to_string().contains("overlap"));
    assert!(Bearing { n_balls: 59, ..ring }.validate("").is_ok(), "2 · 170 mm · sin(π/59) = 9.05 mm ≥ 9 mm");
}

#[test]
fn each_error_is_printed_once() {
    let dir = tempfile::tempdir().unwrap();
    let spec = dir.path().join("bad.toml");
    std::fs::write(&spec, "[axes]\nspeed_rad_s = 300\nmass_kg = -5\n").unwrap();
    for cmd in ["check", "run"] {
        let out = bin().arg(cmd).arg(&spec).output().unwrap();
        assert_eq!(out.status.code(), Some(2));
        let err = String::from_utf8(out.stderr).unwrap();
        assert_eq!(err.matches("invalid `axes.mass_kg` = -5").count(), 1, "{err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.starts_with("error: ") && err.contains("bad.toml: line 3:"), "{err}");
    }
    let out = bin().args(["check", "no/such.toml"]).output().unwrap();
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(err.matches("No such file").count(), 1, "{err}");
}

#[test]
fn keys_inside_inline_tables_are_reported_at_their_line() {
    let text = "# a comment\n[axes]\nclearance_um = 20\n\nspeed_rad_s = { from = 100, to = 200, stepz = 3 }\n";
    match parse(text, "i.toml").unwrap_err() {
        SpecError::UnknownKey { key, line, .. } => {
            assert_eq!((key.as_str(), line), ("axes.speed_rad_s.stepz", Some(5)))
        }
        e => panic!("{e}"),
    }
    // A bad value inside an inline table, and a dotted key, at their own lines.
    let text =
        "[axes]\nclearance_um = { from = 1, to = 5, steps = 3 }\nspeed_rad_s = { from = 100, to = 200, steps = 0 }\n";
    let msg = parse(text, "i.toml").unwrap_err().to_string();
    assert!(msg.starts_with("i.toml: line 3: invalid `axes.speed_rad_s.steps` = 0"), "{msg}");
    let text = "[axes]\nspeed_rad_s = 300\n\n[integration]\n\n\nrecord_revs = 2\n";
    assert!(parse(text, "i.toml").unwrap_err().to_string().contains("line 7:"));
    let text = "axes.speed_rad_s = 300\nrotor.damping_n_s_per_m = -1\n";
    let msg = parse(text, "i.toml").unwrap_err().to_string();
    assert!(msg.contains("line 2:") && msg.contains("rotor.damping_n_s_per_m"), "{msg}");
    // A key that also appears, commented out, further up is still found at its own line.
    let text = "# stepz = 1\n[axes]\nspeed_rad_s = { stepz = 3, from = 1, to = 2, steps = 2 }\n";
    match parse(text, "i.toml").unwrap_err() {
        SpecError::UnknownKey { line, .. } => assert_eq!(line, Some(3)),
        e => panic!("{e}"),
    }
}

/// Text a program wrote from the user's table (the Python package's dict) is not the user's:
/// its errors name the key, the value and what is allowed, and no line.
#[test]
fn errors_in_generated_spec_text_name_keys_and_no_line() {
    let text = "[axes]\nclearance_um = 20\nspeed_rad_s = { from = 100, to = 200, stepz = 3 }\n";
    match sweep_gpu::spec::parse_generated(text, "<dict>").unwrap_err() {
        SpecError::UnknownKey { key, line, .. } => assert_eq!((key.as_str(), line), ("axes.speed_rad_s.stepz", None)),
        e => panic!("{e}"),
    }
    let text = "[axes]\nclearance_um = 20\nspeed_rad_s = { from = 100, to = 200, steps = 0 }\n";
    let msg = sweep_gpu::spec::parse_generated(text, "<dict>").unwrap_err().to_string();
    assert!(msg.starts_with("<dict>: invalid `axes.speed_rad_s.steps` = 0"), "{msg}");
    assert!(!msg.contains("line"), "{msg}");
}

#[test]
fn a_range_ends_exactly_where_it_is_written() {
    // Found by the fuzzer: 50 + 1 · (0.001 − 50) rounds to 0.00099999999999767, below the
    // axis' 0.001, so the spec's own resolved form was rejected.
    let s = parse("[axes]\nspeed_rad_s = { from = 50, to = 0.001, steps = 116 }\n", "r.toml").unwrap();
    assert_eq!((s.speed_rad_s[0], s.speed_rad_s[115]), (50.0, 0.001));
    assert!(s.speed_rad_s.windows(2).all(|w| w[0] > w[1]));
    assert_eq!(parse(&s.to_toml(), "rt.toml").unwrap(), s);
    let s = parse("[axes]\nspeed_rad_s = { from = 100, to = 1000, steps = 4, scale = \"log\" }\n", "r.toml").unwrap();
    assert_eq!((s.speed_rad_s[0], s.speed_rad_s[3]), (100.0, 1000.0));
    // Text that Rust's `{:?}` escapes unlike TOML (`\u{e000}`) survives the round trip.
    let s = parse("description = \"\u{e000} \\u0007 tab\\t\"\n[axes]\nspeed_rad_s = 300\n", "d.toml").unwrap();
    assert_eq!(parse(&s.to_toml(), "rt.toml").unwrap(), s);
}

#[test]
fn long_value_lists_are_elided_in_messages() {
    let many: Vec<String> = (1..=5000).map(|i| i.to_string()).collect();
    // A list of the wrong type, a duplicate in a long list, and a very long malformed line.
    let cases = [
        format!("description = [{}]\n[axes]\nspeed_rad_s = 300\n", many.join(", ")),
        format!("[axes]\nspeed_rad_s = 300\nclearance_um = [{}, 17]\n", many.join(", ")),
        format!("[axes]\nspeed_rad_s = [{}, = ]\n", many.join(", ")),
        format!("name = \"{}\"\n[axes]\nspeed_rad_s = 300\n", "x/".repeat(3000)),
    ];
    for text in &cases {
        let msg = parse(text, "long.toml").unwrap_err().to_string();
        assert!(msg.len() < 600, "{} characters: {}", msg.len(), &msg[..600.min(msg.len())]);
    }
    let msg = parse(&cases[1], "long.toml").unwrap_err().to_string();
    assert!(msg.contains("`axes.clearance_um` = 17") && msg.contains("distinct"), "names the duplicate: {msg}");
    let msg = parse(&cases[0], "long.toml").unwrap_err().to_string();
    assert!(msg.contains("characters"), "says what was cut: {msg}");
    let msg = parse(&cases[2], "long.toml").unwrap_err().to_string();
    assert!(msg.contains("malformed TOML at line 2, column") && msg.contains('^'), "{msg}");
}

#[test]
fn a_non_utf8_argument_is_an_input_error_naming_it_not_a_panic() {
    use std::os::unix::ffi::OsStrExt;
    let tmp = tempfile::tempdir().unwrap();
    let bad = tmp.path().join(std::ffi::OsStr::from_bytes(b"z\xff"));
    for (args, after) in [
        (vec!["run", "tests/fixtures/quick72.toml", "--backend", "cpu", "-q", "--out"], vec![]),
        (vec!["trace", "--speed-rad-s", "500", "--out"], vec![]),
        (vec!["merge"], vec!["shard"]),
        (vec!["static", "--csv"], vec![]),
    ] {
        let o = bin().args(&args).arg(&bad).args(&after).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains("argument") && err.contains("not valid UTF-8") && err.contains("z\u{fffd}"), "{err}");
        assert!(!err.contains("panicked"), "{err}");
        assert!(!bad.exists(), "{args:?}: nothing written");
    }
    assert_eq!(std::fs::read_dir(tmp.path()).unwrap().count(), 0, "nothing beside it either");
}

#[test]
fn every_read_of_a_user_file_is_bounded() {
    // A file that never ends is refused after 4 MiB, not read until memory runs out.
    for args in [vec!["check", "/dev/zero"], vec!["run", "--from", "/dev/zero"], vec!["fit", "/dev/zero"]] {
        let t0 = std::time::Instant::now();
        let o = bin().args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains("larger than") && err.contains("MiB"), "{args:?}: {err}");
        assert!(t0.elapsed() < std::time::Duration::from_secs(20), "{args:?} refused at once");
    }
    // A description of 100 KiB would be copied into every manifest.
    let text = format!("description = \"{}\"\n[axes]\nspeed_rad_s = 300\n", "x".repeat(100 << 10));
    let msg = parse(&text, "d.toml").unwrap_err().to_string();
    assert!(msg.contains("`description` = (102400 bytes)") && msg.contains("at most 65536 bytes"), "{msg}");
    // A manifest too large to be one is an error of `plot`, not an unverified drawing.
    let tmp = tempfile::tempdir().unwrap();
    let big = std::fs::File::create(tmp.path().join("manifest.json")).unwrap();
    big.set_len(65 << 20).unwrap();
    std::fs::write(tmp.path().join("points.csv"), "point_id\n").unwrap();
    let o = bin().arg("plot").arg(tmp.path()).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("manifest.json") && err.contains("larger than 64.00 MiB"), "{err}");
}
