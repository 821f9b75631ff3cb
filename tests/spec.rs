//! The sweep spec: round trip, every validation rule, unknown keys and malformed files.

use sweep_gpu::lyapunov::LyapunovMode;
use sweep_gpu::spec::{parse, Direction, Mode, SettleMode, SpecError};

const VALID: &str = r#"
name = "t"
description = "a test"
mode = "continuation"
direction = "down"
backend = "cpu"
precision = "f64"

[bearing]
preset = "skf6312"

[laws]
enabled = ["cubic", "hertz"]
cubic_c_n_per_m = 3.365e7

[rotor]
damping_n_s_per_m = 4000
gravity_m_s2 = 9.81

[axes]
speed_rad_s = { from = 100, to = 1000, steps = 4, scale = "log" }
clearance_um = [10, 20]
eccentricity_um = 15
mass_kg = [250, 500]

[integration]
steps_per_rev = 128
transient_revs = 50
settle_revs = 20
record_revs = 32
record_samples_per_rev = 16

[output]
dir = "out/t"
poincare = false
spectra = true
figures = false
"#;

#[test]
fn a_valid_spec_parses_with_its_values_and_round_trips() {
    let s = parse(VALID, "valid.toml").unwrap();
    assert_eq!(s.mode, Mode::Continuation);
    assert_eq!(s.directions, vec![Direction::Down]);
    assert_eq!(s.laws.iter().map(|l| l.name).collect::<Vec<_>>(), ["cubic", "hertz"]);
    assert_eq!(s.laws[0].coefficients[2], 3.365e7);
    assert_eq!(s.speed_rad_s.len(), 4);
    assert!((s.speed_rad_s[1] - 215.443469).abs() < 1e-5, "log spacing: {:?}", s.speed_rad_s);
    assert_eq!(s.clearance_um, [10.0, 20.0]);
    assert_eq!(s.n_points(), 2 * 4 * 2 * 2);
    assert_eq!(s.lanes().len(), 2 * 2 * 2, "one lane per law × clearance × mass");
    let again = parse(&s.to_toml(), "round-trip.toml").unwrap();
    assert_eq!(again, s);
}

#[test]
fn defaults_fill_what_is_left_out() {
    let s = parse("[axes]\nspeed_rad_s = 300\n", "min.toml").unwrap();
    assert_eq!(s.mode, Mode::Independent);
    assert_eq!(s.laws.len(), 2);
    assert_eq!((s.clearance_um[0], s.eccentricity_um[0], s.mass_kg[0]), (20.0, 20.0, 500.0));
    assert_eq!(s.integration.steps_per_rev, 256);
    let i = &s.integration;
    assert_eq!((i.transient_revs, i.settle_revs, i.max_transient_revs, i.settle_window_revs), (64, 32, 4096, 32));
    assert_eq!((i.settle_tol, i.settle, i.lyapunov), (1e-3, SettleMode::Detect, LyapunovMode::Largest));
    assert_eq!(i.max_lyapunov_revs, 1024);
    assert_eq!(parse(&s.to_toml(), "rt.toml").unwrap(), s);
    let long = parse("[axes]\nspeed_rad_s = 300\n[integration]\nrecord_revs = 1000\n", "long.toml").unwrap();
    assert_eq!(long.integration.settle_window_revs, 25, "the largest divisor of 1000 in 16..=32");
    let odd = parse("[axes]\nspeed_rad_s = 300\n[integration]\nrecord_revs = 67\n", "odd.toml").unwrap();
    assert_eq!(odd.integration.settle_window_revs, 67, "a prime record is one window");
}

#[test]
fn sweeps_readme_documents_every_points_column() {
    let doc = std::fs::read_to_string("sweeps/README.md").unwrap();
    for c in sweep_gpu::results::POINTS_COLUMNS {
        assert!(doc.contains(c), "sweeps/README.md does not mention the points.csv column `{c}`");
    }
}

/// Replaces `from` by `to` in the valid spec and expects an error mentioning every needle.
fn rejects(from: &str, to: &str, needles: &[&str]) {
    assert!(VALID.contains(from), "test setup: {from:?} not in spec");
    let text = VALID.replacen(from, to, 1);
    let err = parse(&text, "bad.toml").expect_err(&format!("{to:?} must be rejected"));
    let msg = err.to_string();
    for n in needles {
        assert!(msg.contains(n), "message {msg:?} lacks {n:?}");
    }
    assert!(msg.starts_with("bad.toml"), "message names the file: {msg}");
}

#[test]
fn every_validation_rule_has_a_failing_example() {
    rejects(r#"mode = "continuation""#, r#"mode = "sideways""#, &["mode", "sideways", "independent, continuation"]);
    rejects(r#"direction = "down""#, r#"direction = "left""#, &["direction", "left", "up, down, both"]);
    rejects(r#"backend = "cpu""#, r#"backend = "tpu""#, &["backend", "tpu", "auto, gpu, cpu"]);
    rejects(r#"precision = "f64""#, r#"precision = "f16""#, &["precision", "f16", "f32, f64"]);
    rejects(r#"preset = "skf6312""#, r#"preset = "skf6205""#, &["bearing.preset", "skf6205"]);
    rejects(r#"preset = "skf6312""#, "n_balls = 2", &["bearing.n_balls", "2", "3 to 64"]);
    rejects(r#"enabled = ["cubic", "hertz"]"#, r#"enabled = ["cubic", "linear"]"#, &["laws.enabled", "linear"]);
    rejects(r#"enabled = ["cubic", "hertz"]"#, r#"enabled = ["cubic", "cubic"]"#, &["laws.enabled", "once"]);
    rejects(r#"enabled = ["cubic", "hertz"]"#, r#"enabled = []"#, &["laws.enabled", "non-empty"]);
    rejects("cubic_c_n_per_m = 3.365e7", "cubic_c_n_per_m = -1.0", &["laws.cubic_c_n_per_m", "-1", "> 0"]);
    rejects("damping_n_s_per_m = 4000", "damping_n_s_per_m = -3", &["rotor.damping_n_s_per_m", "-3", ">= 0"]);
    rejects("gravity_m_s2 = 9.81", "gravity_m_s2 = nan", &["rotor.gravity_m_s2", "NaN"]);
    // As `static` limits it: 1e308 would make every point NaN.
    rejects("gravity_m_s2 = 9.81", "gravity_m_s2 = 1e308", &["rotor.gravity_m_s2", "from 0 to 10000 m/s²"]);
    // A disabled law's coefficients are checked too, and a disabled power law needs no pair.
    let disabled = r#"enabled = ["cubic"]
hertz_cb_n_per_m1_5 = -1"#;
    rejects(r#"enabled = ["cubic", "hertz"]"#, disabled, &["laws.hertz_cb_n_per_m1_5", "-1", "> 0"]);
    rejects(
        r#"enabled = ["cubic", "hertz"]"#,
        "enabled = [\"cubic\"]\npower_exponent = 9",
        &["laws.power_exponent", "9"],
    );
    let half_power =
        VALID.replacen(r#"enabled = ["cubic", "hertz"]"#, "enabled = [\"cubic\"]\npower_exponent = 1.4", 1);
    assert!(parse(&half_power, "ok.toml").is_ok(), "a disabled power law with one valid key");
    for (geometry, key) in [("1e-300", "ball_diameter_mm"), ("1e300", "outer_race_radius_mm")] {
        let explicit = match key {
            "ball_diameter_mm" => format!("n_balls = 8\nball_diameter_mm = {geometry}\ninner_race_radius_mm = 36.81\nouter_race_radius_mm = 58.835"),
            _ => format!("n_balls = 8\nball_diameter_mm = 22.02\ninner_race_radius_mm = 36.81\nouter_race_radius_mm = {geometry}"),
        };
        rejects(r#"preset = "skf6312""#, &explicit, &[&format!("bearing.{key}"), geometry, "from 0.1 to 5000 mm"]);
    }
    rejects("from = 100,", "from = -100,", &["axes.speed_rad_s", "-100", "from 0.001"]);
    rejects("steps = 4,", "steps = 0,", &["axes.speed_rad_s.steps", "0", "integer from 1"]);
    rejects(r#"scale = "log""#, r#"scale = "cubic""#, &["axes.speed_rad_s.scale", "cubic", "linear"]);
    rejects("clearance_um = [10, 20]", "clearance_um = [10, 10]", &["axes.clearance_um", "distinct"]);
    rejects("clearance_um = [10, 20]", "clearance_um = [-10, 20]", &["axes.clearance_um", "-10"]);
    rejects("clearance_um = [10, 20]", r#"clearance_um = "wide""#, &["axes.clearance_um", "wide"]);
    rejects("mass_kg = [250, 500]", "mass_kg = [0, 500]", &["axes.mass_kg", "0"]);
    rejects("eccentricity_um = 15", "eccentricity_um = inf", &["axes.eccentricity_um", "inf"]);
    rejects("steps_per_rev = 128", "steps_per_rev = 4", &["integration.steps_per_rev", "4", "8 to"]);
    rejects("record_revs = 32", "record_revs = 2.5", &["integration.record_revs", "2.5", "integer"]);
    rejects("record_samples_per_rev = 16", "record_samples_per_rev = 2", &["integration.record_samples_per_rev"]);
    rejects(
        "record_revs = 32",
        "record_revs = 32\nsettle_window_revs = 12",
        &["integration.settle_window_revs", "12", "divide", "32"],
    );
    rejects("record_revs = 32", "record_revs = 32\nsettle_tol = 0", &["integration.settle_tol", "0", "(0, 1)"]);
    rejects(
        "record_revs = 32",
        "record_revs = 32\nsettle = \"maybe\"",
        &["integration.settle", "maybe", "detect, fixed"],
    );
    rejects(
        "record_revs = 32",
        "record_revs = 32\nlyapunov = \"all\"",
        &["integration.lyapunov", "all", "largest, spectrum, off"],
    );
    rejects(
        "record_revs = 32",
        "record_revs = 32\nmax_transient_revs = 10",
        &["integration.max_transient_revs", "10", "from 50"],
    );
    rejects(
        "record_revs = 32",
        "record_revs = 32\nmax_lyapunov_revs = 16",
        &["integration.max_lyapunov_revs", "16", "from 32"],
    );
    rejects("poincare = false", "poincare = 1", &["output.poincare", "true or false"]);
    rejects(r#"dir = "out/t""#, r#"dir = """#, &["output.dir", "non-empty"]);
    rejects(
        r#"speed_rad_s = { from = 100, to = 1000, steps = 4, scale = "log" }"#,
        "",
        &["axes.speed_rad_s", "required"],
    );
    rejects(
        r#"mode = "continuation""#,
        r#"mode = "independent""#,
        &["direction", "only allowed with mode = \"continuation\""],
    );
}

#[test]
fn an_unknown_key_is_an_error_with_a_suggestion_and_its_line() {
    let text = VALID.replacen("damping_n_s_per_m = 4000", "dampin_n_s_per_m = 4000", 1);
    let err = parse(&text, "typo.toml").unwrap_err();
    let line = VALID.lines().position(|l| l.starts_with("damping_n_s_per_m")).unwrap() + 1;
    match &err {
        SpecError::UnknownKey { key, line: l, .. } => {
            assert_eq!(key, "rotor.dampin_n_s_per_m");
            assert_eq!(*l, Some(line));
        }
        e => panic!("wrong error {e:?}"),
    }
    assert!(err.to_string().contains("did you mean `rotor.damping_n_s_per_m`?"), "{err}");
    let err = parse(&VALID.replacen("[output]", "[outptu]", 1), "typo.toml").unwrap_err();
    assert!(err.to_string().contains("did you mean `output`?"), "{err}");
}

#[test]
fn a_malformed_file_reports_the_line() {
    let text = VALID.replacen("eccentricity_um = 15", "eccentricity_um = = 15", 1);
    let line = VALID.lines().position(|l| l.starts_with("eccentricity_um")).unwrap() + 1;
    let msg = parse(&text, "broken.toml").unwrap_err().to_string();
    assert!(msg.contains("malformed TOML") && msg.contains(&format!("line {line}")), "{msg}");
}

#[test]
fn output_spectra_takes_peaks_full_off_and_the_old_booleans() {
    use sweep_gpu::spec::{Spectra, DEFAULT_SPECTRA_PEAKS, MAX_SPECTRA_PEAKS};
    let with = |out: &str| parse(&format!("[axes]\nspeed_rad_s = 300\n[output]\n{out}\n"), "s.toml");
    let cases = [
        ("", Spectra::Peaks(DEFAULT_SPECTRA_PEAKS)),
        ("spectra = \"peaks\"", Spectra::Peaks(8)),
        ("spectra = \"peaks\"\nspectra_peaks = 3", Spectra::Peaks(3)),
        ("spectra_peaks = 1", Spectra::Peaks(1)),
        (&format!("spectra_peaks = {MAX_SPECTRA_PEAKS}"), Spectra::Peaks(MAX_SPECTRA_PEAKS)),
        ("spectra = \"full\"", Spectra::Full),
        ("spectra = \"off\"", Spectra::Off),
        // Older specs: true wrote every bin, false none.
        ("spectra = true", Spectra::Full),
        ("spectra = false", Spectra::Off),
    ];
    for (out, want) in cases {
        let s = with(out).unwrap();
        assert_eq!(s.output.spectra, want, "{out:?}");
        assert_eq!(parse(&s.to_toml(), "rt.toml").unwrap(), s, "{out:?} round-trips");
    }
    assert_eq!(parse(VALID, "v.toml").unwrap().output.spectra, Spectra::Full, "VALID's `spectra = true`");
    rejects("spectra = true", "spectra = \"some\"", &["output.spectra", "\"some\"", "\"peaks\", \"full\" or \"off\""]);
    rejects("spectra = true", "spectra = 8", &["output.spectra", "8", "\"peaks\""]);
    rejects("spectra = true", "spectra_peaks = 0", &["output.spectra_peaks", "0", "integer from 1 to 1024"]);
    rejects("spectra = true", "spectra_peaks = 1025", &["output.spectra_peaks", "1025", "1 to 1024"]);
    rejects("spectra = true", "spectra_peaks = 2.5", &["output.spectra_peaks", "2.5", "integer"]);
    rejects(
        "spectra = true",
        "spectra = \"full\"\nspectra_peaks = 4",
        &["output.spectra_peaks", "4", "only used with output.spectra = \"peaks\"", "\"full\""],
    );
    rejects("spectra = true", "spectra = false\nspectra_peaks = 4", &["output.spectra_peaks", "\"off\""]);
}
