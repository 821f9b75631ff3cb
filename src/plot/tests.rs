//! Tests of the `plot` module on synthetic CSV files: every figure kind is written at its
//! size and is not blank, names are stable, and bad input names file and column.

use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use super::*;

static COUNTER: AtomicUsize = AtomicUsize::new(0);

/// A fresh empty directory under the system temp dir, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> TempDir {
        let n = COUNTER.fetch_add(1, Ordering::SeqCst);
        let p = std::env::temp_dir().join(format!("sweep-gpu-plot-test-{}-{tag}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).unwrap();
        TempDir(p)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        if std::env::var_os("PLOT_TEST_KEEP").is_none() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

const POINTS_HEADER: &str = "point_id,law,direction,speed_rad_s,clearance_um,eccentricity_um,mass_kg,damping_n_s_per_m,steps_per_rev,status,motion,x_half_p2p_um,y_half_p2p_um,x_max_dev_um,y_max_dev_um,x_mean_um,y_mean_um,x_peak_amp_um,x_peak_order,y_peak_amp_um,y_peak_order,x_amp_1x_um,y_amp_1x_um,x_amp_vc_um,y_amp_vc_um,max_deformation_um,validity_exceeded";

const SPEEDS: [f64; 12] = [100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0, 900.0, 1000.0, 1100.0, 1200.0];
const CLEARANCES: [f64; 4] = [10.0, 20.0, 40.0, 80.0];
const ECCS: [f64; 2] = [10.0, 20.0];

fn amp(law: &str, dir: &str, w: f64, cl: f64, e: f64, coord: usize) -> f64 {
    let w0 = 500.0 + 2.0 * cl + if law == "cubic" { 15.0 } else { 0.0 };
    let jump = if dir == "up" { 60.0 } else { -40.0 };
    let r = (w - w0 - jump) / 120.0;
    let base = e * (0.4 + 2.5 / (1.0 + r * r));
    if coord == 0 {
        base
    } else {
        0.8 * base + 0.02 * cl
    }
}

/// Which `points.csv` layout a fixture is written in.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Layout {
    /// The columns before the settle/Lyapunov ones (`POINTS_HEADER`).
    Old,
    /// Today's columns (`results::POINTS_COLUMNS`) with every λ column empty (exponents off).
    LyapOff,
    /// Today's columns with λ1 and its standard error.
    Lyap,
}

/// One line of a today's-layout `points.csv`: `fields` by column name, others empty.
fn points_line(fields: &[(&str, String)]) -> String {
    let cols = crate::results::POINTS_COLUMNS;
    for (k, _) in fields {
        assert!(cols.contains(k), "fixture column {k} is not in POINTS_COLUMNS");
    }
    cols.iter()
        .map(|c| fields.iter().find(|(k, _)| k == c).map(|(_, v)| v.clone()).unwrap_or_default())
        .collect::<Vec<_>>()
        .join(",")
}

fn points_header(layout: Layout) -> String {
    match layout {
        Layout::Old => POINTS_HEADER.to_string(),
        _ => crate::results::POINTS_COLUMNS.join(","),
    }
}

/// λ1 and its standard error [1/s] the fixtures give a motion: chaotic clearly positive,
/// unsettled and tori inconclusive (|λ1| ≤ stderr), periodic clearly negative.
fn fixture_lyap(motion: &str, w: f64, cl: f64) -> (f64, f64) {
    match motion {
        "chaotic" => (15.0 + w / 100.0, 2.0),
        "unsettled" => (1.0, 3.0),
        m if m.starts_with("torus") => (-0.4 + 0.001 * w, 1.0),
        _ => (-5.0 - cl / 20.0 - w / 1000.0, 0.5),
    }
}

fn write_points(dir: &Path) {
    write_points_as(dir, Layout::Lyap);
}

fn write_points_as(dir: &Path, layout: Layout) {
    let mut s = points_header(layout);
    s.push('\n');
    let mut id = 0;
    for &cl in &CLEARANCES {
        for &e in &ECCS {
            for &w in &SPEEDS {
                id += 1;
                for law in ["hertz", "cubic"] {
                    for d in ["up", "down"] {
                        let (status, motion) = if law == "cubic" && w == 1200.0 && cl == 80.0 {
                            ("diverged", "")
                        } else if law == "hertz" && w == 100.0 && cl == 10.0 && d == "down" {
                            ("nan", "")
                        } else if w > 600.0 && w < 900.0 {
                            (
                                "ok",
                                if cl > 30.0 {
                                    "torus"
                                } else if cl > 15.0 {
                                    "torus/P2"
                                } else {
                                    "P2"
                                },
                            )
                        } else if w < 150.0 && cl >= 40.0 {
                            ("ok", "P3")
                        } else if w >= 1100.0 && cl == 80.0 {
                            ("ok", if d == "up" { "chaotic" } else { "unsettled" })
                        } else {
                            ("ok", "P1")
                        };
                        let x = amp(law, d, w, cl, e, 0);
                        let y = amp(law, d, w, cl, e, 1);
                        let valid = law == "cubic" && w == 1100.0;
                        if layout != Layout::Old {
                            let ok = status == "ok";
                            let (l1, l1e) = fixture_lyap(motion, w, cl);
                            // A few successful points without an exponent (e.g. files merged
                            // from runs with and without Lyapunov exponents).
                            let off = layout == Layout::LyapOff || !ok || (law == "cubic" && w == 500.0 && cl == 20.0);
                            let f = |v: f64| if ok { v.to_string() } else { String::new() };
                            let sub = motion.parse::<crate::observe::Motion>().ok().and_then(|m| m.subharmonic_order());
                            let verdict = match (ok, motion) {
                                (false, _) => ("failed", status),
                                (_, "chaotic") => ("chaotic", "lyapunov_positive"),
                                (_, "unsettled") => ("uncertified", "lyapunov_unresolved"),
                                _ => ("regular", "section"),
                            };
                            let line = points_line(&[
                                ("point_id", id.to_string()),
                                ("law", law.into()),
                                ("direction", d.into()),
                                ("speed_rad_s", w.to_string()),
                                ("clearance_um", cl.to_string()),
                                ("eccentricity_um", e.to_string()),
                                ("mass_kg", "500".into()),
                                ("damping_n_s_per_m", "5000".into()),
                                ("steps_per_rev", "256".into()),
                                ("status", status.into()),
                                ("motion", if ok { motion.into() } else { "failed".into() }),
                                ("subharmonic_order", sub.map_or(String::new(), |k| k.to_string())),
                                ("verdict", verdict.0.into()),
                                ("verdict_reason", verdict.1.into()),
                                ("settled", (motion != "unsettled" && motion != "chaotic").to_string()),
                                ("settle_revs", "256".into()),
                                ("lyap1_per_s", if off { String::new() } else { l1.to_string() }),
                                ("lyap1_stderr_per_s", if off { String::new() } else { l1e.to_string() }),
                                ("x_half_p2p_um", f(x)),
                                ("y_half_p2p_um", f(y)),
                                ("max_deformation_um", f(5.0 + x)),
                                ("validity_exceeded", (ok && valid).to_string()),
                                ("backend", "cpu".into()),
                            ]);
                            writeln!(s, "{line}").unwrap();
                            continue;
                        }
                        if status != "ok" {
                            writeln!(
                                s,
                                "{id},{law},{d},{w},{cl},{e},500,5000,256,{status},{motion},,,,,,,,,,,,,,,,false"
                            )
                            .unwrap();
                            continue;
                        }
                        writeln!(
                            s,
                            "{id},{law},{d},{w},{cl},{e},500,5000,256,ok,{motion},{x},{y},{x},{y},0.1,-3.5,{x},1,{y},1,{x},{y},0.5,0.4,{m},{valid}",
                            m = 5.0 + x
                        )
                        .unwrap();
                    }
                }
            }
        }
    }
    std::fs::write(dir.join(POINTS_CSV), s).unwrap();
}

fn write_poincare(dir: &Path) {
    let mut s = String::from(
        "point_id,law,direction,speed_rad_s,clearance_um,eccentricity_um,mass_kg,rev,x_um,y_um,vx_mm_s,vy_mm_s\n",
    );
    // Ids from 1001: these samples belong to no row of write_points (whose ids start at 1),
    // so the diagrams of write_all keep their direction colours.
    let mut id = 1000;
    for &cl in &[10.0, 20.0] {
        for k in 0..60 {
            let w = 100.0 + 20.0 * k as f64;
            id += 1;
            for law in ["hertz", "cubic"] {
                for d in ["up", "down"] {
                    for rev in 0..24 {
                        let branch = if w > 600.0 && w < 900.0 {
                            if rev % 2 == 0 {
                                1.0
                            } else {
                                -1.0
                            }
                        } else {
                            0.0
                        };
                        let off = if d == "up" { 0.3 } else { 0.0 };
                        let x = 5.0 + 0.004 * w + branch * (2.0 + off) + 0.01 * cl;
                        let y = -3.0 + 0.6 * x + 0.1 * (rev as f64).sin();
                        writeln!(s, "{id},{law},{d},{w},{cl},15,500,{rev},{x},{y},1.0,2.0").unwrap();
                    }
                }
            }
        }
    }
    std::fs::write(dir.join(POINCARE_CSV), s).unwrap();
}

fn write_spectra(dir: &Path) {
    // Matches the point ids of write_points: id = (ci*2 + ei)*12 + si + 1.
    let mut s = String::from("point_id,law,direction,coord,order,amplitude_um\n");
    for (si, &w) in SPEEDS.iter().enumerate() {
        let id = si + 1; // clearance 10, eccentricity 10 (first values)
        for law in ["hertz", "cubic"] {
            for d in ["up", "down"] {
                for c in ["x", "y"] {
                    let a1 = amp(law, d, w, 10.0, 10.0, if c == "x" { 0 } else { 1 });
                    for (o, a) in [(1.0, a1), (2.0, 0.1 * a1), (3.0789, 0.3), (6.1578, 0.02)] {
                        writeln!(s, "{id},{law},{d},{c},{o},{a}").unwrap();
                    }
                }
            }
        }
    }
    std::fs::write(dir.join(SPECTRA_CSV), s).unwrap();
}

fn write_trace(dir: &Path) {
    let mut s = String::from("law,speed_rad_s,t_s,x_um,y_um,vx_mm_s,vy_mm_s\n");
    let w: f64 = 300.0;
    let period = 2.0 * std::f64::consts::PI / w;
    let dt = period / 64.0;
    for law in ["hertz", "cubic"] {
        let g = if law == "cubic" { 1.1 } else { 1.0 };
        for i in 0..(64 * 30) {
            let t = i as f64 * dt;
            let x = 10.0 * (w * t).cos() + 2.0 * g * (3.0789 * w * t).cos();
            let y = 8.0 + 7.0 * (w * t).sin() + 1.5 * g * (3.0789 * w * t).sin();
            writeln!(s, "{law},{w},{t},{x},{y},0,0").unwrap();
        }
    }
    std::fs::write(dir.join(TRACE_CSV), s).unwrap();
}

fn write_static(dir: &Path) {
    let mut s = String::from("deformation_um,hertz_force_n,cubic_force_n\n");
    for i in 0..=100 {
        let d = i as f64 * 10.0; // µm
        let dm = d * 1e-6;
        let h = 13.26e9 * dm.powf(1.5);
        let c = -2.38e14 * dm.powi(3) + 5.86e11 * dm * dm + 6.73e7 * dm;
        writeln!(s, "{d},{h},{c}").unwrap();
    }
    std::fs::write(dir.join(FIG3_CSV), s).unwrap();
    let mut s = String::from("force_n,hertz_stiffness_n_per_mm,cubic_stiffness_n_per_mm,eq3_stiffness_n_per_mm\n");
    for i in 1..=80 {
        let f = i as f64 * 5000.0;
        let k3 = 0.117e4 * (f * 64.0 * 22.02f64).powf(1.0 / 3.0);
        writeln!(s, "{f},{},{},{k3}", k3 * 1.01, k3 * (1.0 + 0.02 * f / 3e5)).unwrap();
    }
    std::fs::write(dir.join(FIG4_CSV), s).unwrap();
}

fn write_all(dir: &Path) {
    write_points(dir);
    write_poincare(dir);
    write_spectra(dir);
    write_trace(dir);
    write_static(dir);
}

fn opts_png_only() -> PlotOptions {
    PlotOptions { svg: false, ..PlotOptions::default() }
}

/// Asserts that a PNG has `size` and is not blank: luminance variance above a threshold
/// and more than one colour inside the central region (the plot area).
fn assert_not_blank(path: &Path, size: (u32, u32)) {
    let img = image::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).to_rgb8();
    assert_eq!(img.dimensions(), size, "{}", path.display());
    assert_has_content(path, &img);
}

/// Asserts that a small-multiple PNG has `panels` panels' worth of size, `cols` to a row.
fn assert_panels(path: &Path, panels: usize, cols: usize) {
    assert_not_blank(path, super::style::grid_size(panels, cols));
}

fn assert_has_content(path: &Path, img: &image::RgbImage) {
    let (w, h) = img.dimensions();
    let mut sum = 0.0;
    let mut sum2 = 0.0;
    for p in img.pixels() {
        let l = 0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64;
        sum += l;
        sum2 += l * l;
    }
    let n = (w * h) as f64;
    let var = sum2 / n - (sum / n).powi(2);
    assert!(var > 50.0, "{}: luminance variance {var}", path.display());
    let mut colours = BTreeSet::new();
    for y in h / 4..3 * h / 4 {
        for x in w / 5..3 * w / 5 {
            let p = img.get_pixel(x, y);
            colours.insert((p[0], p[1], p[2]));
        }
    }
    assert!(colours.len() > 1, "{}: only {} colours in the plot area", path.display(), colours.len());
}

fn names(paths: &[PathBuf]) -> BTreeSet<String> {
    paths.iter().map(|p| p.file_name().unwrap().to_string_lossy().into_owned()).collect()
}

/// The figures of the full fixture (speed × clearance × eccentricity, two laws, run-up and
/// run-down) by default: maps over speed × clearance faceted by eccentricity, curves over
/// speed faceted by clearance (eccentricity at its first value), one section, the trace and
/// static figures.
const DEFAULT_FIGURES: [&str; 19] = [
    "amplitude_x_speed-clearance_by-eccentricity.png",
    "amplitude_y_speed-clearance_by-eccentricity.png",
    "amplitude-reldiff_x_speed-clearance_by-eccentricity.png",
    "amplitude-reldiff_y_speed-clearance_by-eccentricity.png",
    "motion_speed-clearance_by-eccentricity.png",
    "lyap1_speed-clearance_by-eccentricity.png",
    "freq-amp_x_by-clearance.png",
    "freq-amp_y_by-clearance.png",
    "bifurcation_x_by-clearance.png",
    "bifurcation_y_by-clearance.png",
    "spectrum-map_x_by-clearance.png",
    "spectrum-map_y_by-clearance.png",
    "spectrum-point.png",
    "poincare-xy.png",
    "trace-time_300rad_s.png",
    "trace-spectrum_300rad_s.png",
    "trace-orbit_300rad_s.png",
    "static_force-deformation.png",
    "static_stiffness-force.png",
];

#[test]
fn every_figure_kind_is_written_and_not_blank() {
    let d = TempDir::new("all");
    write_all(&d.0);
    let opts = PlotOptions::default();
    let written = plot_dir(&d.0, &opts).unwrap();
    let got = names(&written);
    let want: BTreeSet<String> =
        DEFAULT_FIGURES.iter().flat_map(|e| [e.to_string(), e.replace(".png", ".svg")]).collect();
    assert_eq!(got, want, "one small-multiple figure per family and slice");
    for p in &written {
        assert!(p.is_file(), "{}", p.display());
        let n = p.file_name().unwrap().to_string_lossy().into_owned();
        if p.extension().unwrap() == "png" {
            // maps: 2 eccentricities × (2 laws × 2 directions); the relative difference 2 × 2
            // directions; curves: 4 clearances; bifurcation: clearances × 2 laws.
            match n.split(['_', '.']).next().unwrap() {
                "amplitude" | "motion" | "lyap1" => assert_panels(p, 8, 4),
                "amplitude-reldiff" => assert_panels(p, 4, 2),
                "freq-amp" => assert_panels(p, 4, 4),
                "bifurcation" => assert_panels(p, 4, 2), // poincare.csv: 2 clearances
                "spectrum-map" => assert_panels(p, 16, 4),
                "poincare-xy" => assert_panels(p, 2, 2),
                "trace-time" | "trace-spectrum" | "spectrum-point" => assert_not_blank(p, TALL_FIGURE_SIZE),
                "static" if n.contains("stiffness") => assert_not_blank(p, TALL_FIGURE_SIZE),
                _ => assert_not_blank(p, FIGURE_SIZE),
            }
        } else {
            let text = std::fs::read_to_string(p).unwrap();
            assert!(text.contains("<svg"), "{}", p.display());
        }
    }
    // No temporary files are left behind.
    for entry in std::fs::read_dir(d.0.join(FIGURES_DIR)).unwrap() {
        let n = entry.unwrap().file_name().to_string_lossy().into_owned();
        assert!(!n.starts_with('.'), "left-over temp file {n}");
        assert!(got.contains(&n), "unreported file {n}");
    }
}

fn selection(fix: &[(&str, f64)], facet: Option<&str>) -> PlotOptions {
    PlotOptions {
        selection: FigureSelection {
            fix: fix.iter().map(|(a, v)| (a.to_string(), *v)).collect(),
            facet: facet.map(str::to_string),
            ..FigureSelection::default()
        },
        svg: false,
        ..PlotOptions::default()
    }
}

#[test]
fn fix_and_facet_choose_the_figure_set() {
    let d = TempDir::new("slices");
    write_points(&d.0);
    let set = |opts: &PlotOptions| {
        let _ = std::fs::remove_dir_all(d.0.join(FIGURES_DIR));
        names(&plot_dir(&d.0, opts).unwrap())
    };
    let list = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<BTreeSet<String>>();
    // Eccentricity fixed at 20 µm: maps over speed × clearance unfaceted, curves faceted by
    // clearance; the names carry the fixed value.
    assert_eq!(
        set(&selection(&[("eccentricity_um", 20.0)], None)),
        list(&[
            "amplitude_x_speed-clearance_eccentricity-20.png",
            "amplitude_y_speed-clearance_eccentricity-20.png",
            "amplitude-reldiff_x_speed-clearance_eccentricity-20.png",
            "amplitude-reldiff_y_speed-clearance_eccentricity-20.png",
            "motion_speed-clearance_eccentricity-20.png",
            "lyap1_speed-clearance_eccentricity-20.png",
            "freq-amp_x_by-clearance_eccentricity-20.png",
            "freq-amp_y_by-clearance_eccentricity-20.png",
        ])
    );
    // Faceted by eccentricity: the curves get one panel per eccentricity instead.
    let by_e = set(&selection(&[], Some("eccentricity_um")));
    assert!(
        by_e.contains("freq-amp_x_by-eccentricity.png") && by_e.contains("freq-amp_y_by-eccentricity.png"),
        "{by_e:?}"
    );
    assert!(by_e.contains("amplitude_x_speed-clearance_by-eccentricity.png"), "{by_e:?}");
    assert_panels(&d.0.join(FIGURES_DIR).join("freq-amp_x_by-eccentricity.png"), 2, 2);
    // Faceted by clearance, eccentricity fixed: speed is the only free axis, so no maps.
    let by_c = set(&selection(&[("eccentricity_um", 10.0)], Some("clearance_um")));
    assert!(!by_c.iter().any(|n| n.starts_with("amplitude") || n.starts_with("motion")), "{by_c:?}");
    assert!(by_c.contains("freq-amp_y_by-clearance_eccentricity-10.png"), "{by_c:?}");
    // Speed fixed: maps over clearance × eccentricity, no curves.
    let at_w = set(&selection(&[("speed_rad_s", 300.0)], None));
    assert!(at_w.contains("amplitude_x_clearance-eccentricity_speed-300.png"), "{at_w:?}");
    assert!(!at_w.iter().any(|n| n.starts_with("freq-amp")), "{at_w:?}");

    // Bad selections name the option, the value and what is allowed.
    for (opts, words) in [
        (selection(&[("clearance_um", 30.0)], None), &["--fix clearance_um", "30", "10, 20, 40, 80"][..]),
        (selection(&[("clearence_um", 20.0)], None), &["clearence_um", "speed_rad_s, clearance_um"][..]),
        (selection(&[], Some("mass_kg")), &["--facet", "mass_kg", "it has 1"][..]),
        (selection(&[("clearance_um", 20.0)], Some("clearance_um")), &["--facet", "also fixed"][..]),
    ] {
        let e = plot_dir(&d.0, &opts).unwrap_err();
        assert!(e.is_input_error(), "{e}");
        let msg = e.to_string();
        for w in words {
            assert!(msg.contains(w), "{msg:?} lacks {w:?}");
        }
    }
}

#[test]
fn relative_difference_is_hertz_minus_cubic_over_hertz() {
    use super::heatmap::Cell;
    // 2 speeds × 2 clearances, both laws: known amplitudes, one failed cubic run, one Hertz 0.
    let d = TempDir::new("reldiff");
    let mut s = points_header(Layout::Lyap);
    s.push('\n');
    let amps = [
        // (w, cl, hertz x, cubic x)
        (100.0, 10.0, 10.0, 8.0),
        (200.0, 10.0, 4.0, 5.0),
        (100.0, 20.0, 50.0, f64::NAN),
        (200.0, 20.0, 0.0, 1.0),
    ];
    for (i, (w, cl, h, c)) in amps.iter().enumerate() {
        for (law, x) in [("hertz", *h), ("cubic", *c)] {
            let ok = x.is_finite();
            let line = points_line(&[
                ("point_id", i.to_string()),
                ("law", law.into()),
                ("direction", "none".into()),
                ("speed_rad_s", w.to_string()),
                ("clearance_um", cl.to_string()),
                ("eccentricity_um", "20".into()),
                ("mass_kg", "500".into()),
                ("status", if ok { "ok" } else { "diverged" }.into()),
                ("motion", if ok { "P1" } else { "" }.into()),
                ("x_half_p2p_um", if ok { x.to_string() } else { String::new() }),
                ("y_half_p2p_um", if ok { (2.0 * x).to_string() } else { String::new() }),
                ("validity_exceeded", "false".into()),
            ]);
            writeln!(s, "{line}").unwrap();
        }
    }
    std::fs::write(d.0.join(POINTS_CSV), s).unwrap();
    let rows = super::data::load_points(&d.0.join(POINTS_CSV)).unwrap();
    let values = super::data::axis_values(&rows.iter().map(|r| r.p).collect::<Vec<_>>());
    let v = super::select::view(&FigureSelection::default(), &values, super::select::Family::Map).unwrap().unwrap();
    let cells = super::maps::reldiff_cells(&rows, &v, None, "none", super::data::Coord::X);
    // Row-major over (speed, clearance): (100, 10), (200, 10), (100, 20), (200, 20).
    match cells[..] {
        [Cell::Value(a, false), Cell::Value(b, false), Cell::Failed, Cell::Off] => {
            assert!((a - 20.0).abs() < 1e-12, "(10 − 8) / 10 = 20 %, got {a}");
            assert!((b + 25.0).abs() < 1e-12, "(4 − 5) / 4 = −25 %, got {b}");
        }
        ref other => panic!("{other:?}"),
    }
    // The y amplitudes are twice the x ones: the same relative difference.
    let cy = super::maps::reldiff_cells(&rows, &v, None, "none", super::data::Coord::Y);
    assert!(matches!(cy[0], Cell::Value(a, _) if (a - 20.0).abs() < 1e-12));
    // And the figure is drawn, one panel.
    let got = names(&plot_dir(&d.0, &opts_png_only()).unwrap());
    assert!(got.contains("amplitude-reldiff_x_speed-clearance.png"), "{got:?}");
    assert_not_blank(&d.0.join(FIGURES_DIR).join("amplitude-reldiff_x_speed-clearance.png"), FIGURE_SIZE);
}

#[test]
fn amplitude_axes_go_log_past_a_span_of_thirty() {
    use super::select::log_amplitudes;
    use crate::spec::AmplitudeScale::{Auto, Linear, Log};
    assert!(!log_amplitudes(Auto, [1.0, 29.0].into_iter()));
    assert!(log_amplitudes(Auto, [1.0, 31.0, 0.0].into_iter()), "zeros are left out of the span");
    assert!(!log_amplitudes(Linear, [1.0, 1e6].into_iter()));
    assert!(log_amplitudes(Log, [1.0, 2.0].into_iter()));
    // Axes: evenly spaced values keep their coordinates, uneven few ones are categorical.
    use super::heatmap::{axis_kind, AxisKind};
    assert_eq!(axis_kind(&[10.0, 20.0, 30.0]), AxisKind::Values);
    assert_eq!(axis_kind(&[10.0, 20.0, 40.0]), AxisKind::Categorical);
    assert_eq!(axis_kind(&(0..40).map(|i| i as f64).collect::<Vec<_>>()), AxisKind::Continuous);
}

#[test]
fn jumps_csv_marks_the_frequency_amplitude_curves() {
    // The same points with and without a jumps.csv naming one jump of the run-up curve at the
    // first clearance and eccentricity (point ids count speeds from 1 there).
    let plain = TempDir::new("jumps-plain");
    let marked = TempDir::new("jumps-marked");
    write_points(&plain.0);
    write_points(&marked.0);
    // `dir/jumps.csv` with the first `n` columns: the jump from the 2nd to the 3rd speed, its
    // band to the 5th speed, and `edges` (the edge columns, when `n` includes them).
    let jumps_csv = |dir: &Path, n: usize, edges: &str| {
        let (w1, w2, w3) = (SPEEDS[1], SPEEDS[2], SPEEDS[4]);
        let row = format!("hertz,{},{},500,up,2,3,{w1},{w2},1,1,{w1},{w3}{edges}", CLEARANCES[0], ECCS[0]);
        let text = format!("{}\n{row}\n", crate::format::JUMPS_COLUMNS[..n].join(","));
        std::fs::write(dir.join(crate::format::JUMPS_CSV), text).unwrap();
    };
    let all = crate::format::JUMPS_COLUMNS.len();
    jumps_csv(&marked.0, all, &format!(",{},{},0", SPEEDS[1], SPEEDS[2]));
    let opts = opts_png_only();
    let a = names(&plot_dir(&plain.0, &opts).unwrap());
    let b = names(&plot_dir(&marked.0, &opts).unwrap());
    assert_eq!(a, b, "the marks add no figure");
    let png = |d: &Path, f: &str| std::fs::read(d.join(FIGURES_DIR).join(f)).unwrap();
    let mut changed = 0;
    for f in a.iter().filter(|f| f.starts_with("freq-amp_")) {
        changed += usize::from(png(&plain.0, f) != png(&marked.0, f));
    }
    assert!(changed >= 1, "no frequency–amplitude figure shows the jump");
    // A refined jump (refine_points > 0) is marked at its refined speed as well; without an
    // edge column at all (a run before refinement) the figure is the unrefined one.
    let refined = TempDir::new("jumps-refined");
    write_points(&refined.0);
    let w_mid = 0.5 * (SPEEDS[1] + SPEEDS[2]);
    jumps_csv(&refined.0, all, &format!(",{w_mid},{w_mid},24"));
    let older = TempDir::new("jumps-older");
    write_points(&older.0);
    jumps_csv(&older.0, all - 3, "");
    assert_eq!(names(&plot_dir(&refined.0, &opts).unwrap()), a);
    assert_eq!(names(&plot_dir(&older.0, &opts).unwrap()), a);
    let freq: Vec<_> = a.iter().filter(|f| f.starts_with("freq-amp_")).collect();
    assert!(freq.iter().any(|f| png(&refined.0, f) != png(&marked.0, f)), "the refined speed is marked");
    assert!(freq.iter().all(|f| png(&older.0, f) == png(&marked.0, f)), "no edge columns: as unrefined");
    // Figures of other kinds are untouched.
    let others: Vec<_> = a.iter().filter(|f| f.starts_with("amplitude_") || f.starts_with("motion_")).collect();
    assert!(!others.is_empty());
    for f in others {
        assert!(png(&plain.0, f) == png(&marked.0, f), "{f} changed");
    }
    // A malformed direction is an error naming the file and column.
    std::fs::write(
        marked.0.join(crate::format::JUMPS_CSV),
        format!("{}\nhertz,1,1,1,sideways,2,3,1,2,1,1,,,1,2,0\n", crate::format::JUMPS_COLUMNS.join(",")),
    )
    .unwrap();
    let err = plot_dir(&marked.0, &opts).unwrap_err().to_string();
    assert!(err.contains("jumps.csv") && err.contains("direction"), "{err}");
}

#[test]
fn plot_dir_twice_gives_same_names() {
    let a = TempDir::new("twice-a");
    write_all(&a.0);
    let b = TempDir::new("twice-b");
    for f in [POINTS_CSV, POINCARE_CSV, SPECTRA_CSV, TRACE_CSV, FIG3_CSV, FIG4_CSV] {
        std::fs::copy(a.0.join(f), b.0.join(f)).unwrap();
    }
    let opts = opts_png_only();
    let first = names(&plot_dir(&a.0, &opts).unwrap());
    let again = names(&plot_dir(&a.0, &opts).unwrap());
    let copy = names(&plot_dir(&b.0, &opts).unwrap());
    assert!(!first.is_empty());
    assert_eq!(first, again);
    assert_eq!(first, copy);
}

#[test]
fn log_colour_and_single_axis_sweep() {
    let d = TempDir::new("log");
    // speed is the only swept axis: no heatmaps, one frequency–amplitude figure per coord
    let mut s = String::from(POINTS_HEADER);
    s.push('\n');
    for (i, w) in SPEEDS.iter().enumerate() {
        for law in ["hertz", "cubic"] {
            let x = amp(law, "up", *w, 20.0, 20.0, 0);
            writeln!(s, "{i},{law},none,{w},20,20,500,5000,256,ok,P1,{x},{x},,,,,,,,,,,,,,false").unwrap();
        }
    }
    std::fs::write(d.0.join(POINTS_CSV), s).unwrap();
    let mut opts = opts_png_only();
    opts.selection.amplitude_scale = crate::spec::AmplitudeScale::Log;
    let got = names(&plot_dir(&d.0, &opts).unwrap());
    let want: BTreeSet<String> = ["freq-amp_x.png", "freq-amp_y.png"].iter().map(|s| s.to_string()).collect();
    assert_eq!(got, want);
    assert_not_blank(&d.0.join("figures/freq-amp_x.png"), FIGURE_SIZE);

    // Log colour on a two-axis sweep.
    let d2 = TempDir::new("log2");
    write_points(&d2.0);
    let out = d2.0.join("figs");
    let w = plot_points(&d2.0.join(POINTS_CSV), &out, &opts).unwrap();
    let p = out.join("amplitude_x_speed-clearance_by-eccentricity.png");
    assert!(w.contains(&p));
    assert_panels(&p, 8, 4);
    // The log scale changes the look of the map.
    let lin = d2.0.join("lin");
    let mut o = opts.clone();
    o.selection.amplitude_scale = crate::spec::AmplitudeScale::Linear;
    plot_points(&d2.0.join(POINTS_CSV), &lin, &o).unwrap();
    assert_ne!(
        std::fs::read(&p).unwrap(),
        std::fs::read(lin.join("amplitude_x_speed-clearance_by-eccentricity.png")).unwrap()
    );
}

#[test]
fn missing_column_names_file_and_column() {
    let d = TempDir::new("missing");
    write_points(&d.0);
    let p = d.0.join(POINTS_CSV);
    let text = std::fs::read_to_string(&p).unwrap();
    let text = text.replacen("x_half_p2p_um", "x_half_p2p_mm", 1);
    std::fs::write(&p, text).unwrap();
    let err = plot_dir(&d.0, &opts_png_only()).unwrap_err();
    match &err {
        PlotError::MissingColumn { file, column, .. } => {
            assert_eq!(file, &p);
            assert_eq!(column, "x_half_p2p_um");
        }
        other => panic!("wrong error {other:?}"),
    }
    let msg = err.to_string();
    assert!(msg.contains("points.csv"), "{msg}");
    assert!(msg.contains("x_half_p2p_um"), "{msg}");

    // A static file without its Eq. 3 column.
    std::fs::write(d.0.join(FIG4_CSV), "force_n,hertz_stiffness_n_per_mm,cubic_stiffness_n_per_mm\n1,2,3\n").unwrap();
    let err = plot_static(None, Some(&d.0.join(FIG4_CSV)), &d.0.join("f"), &opts_png_only()).unwrap_err().to_string();
    assert!(err.contains("fig4_stiffness_force.csv"), "{err}");
    assert!(err.contains("eq3_stiffness_n_per_mm"), "{err}");
}

#[test]
fn malformed_value_names_file_column_and_line() {
    let d = TempDir::new("bad");
    std::fs::write(
        d.0.join(TRACE_CSV),
        "law,speed_rad_s,t_s,x_um,y_um,vx_mm_s,vy_mm_s\nhertz,300,0,1,2,0,0\nhertz,300,0.001,abc,2,0,0\n",
    )
    .unwrap();
    let err = plot_dir(&d.0, &opts_png_only()).unwrap_err();
    match &err {
        PlotError::BadValue { file, line, column, value, .. } => {
            assert!(file.ends_with(TRACE_CSV));
            assert_eq!(*line, 3);
            assert_eq!(column, "x_um");
            assert_eq!(value, "abc");
        }
        other => panic!("wrong error {other:?}"),
    }
    let msg = err.to_string();
    assert!(msg.contains("trace.csv") && msg.contains("x_um") && msg.contains("line 3"), "{msg}");

    // A bad status word in points.csv.
    let mut s = String::from(POINTS_HEADER);
    s.push_str("\n1,hertz,up,100,20,20,500,5000,256,okay,P1,1,1,,,,,,,,,,,,,,false\n");
    std::fs::write(d.0.join(POINTS_CSV), s).unwrap();
    let msg = plot_points(&d.0.join(POINTS_CSV), &d.0.join("f"), &opts_png_only()).unwrap_err().to_string();
    assert!(msg.contains("points.csv") && msg.contains("`status`") && msg.contains("line 2"), "{msg}");
}

#[test]
fn missing_file_is_named() {
    let d = TempDir::new("nofile");
    let p = d.0.join(POINTS_CSV);
    let msg = plot_points(&p, &d.0, &opts_png_only()).unwrap_err().to_string();
    assert!(msg.contains("points.csv") && msg.contains("not found"), "{msg}");
    // plot_dir on an empty directory writes nothing and succeeds.
    assert!(plot_dir(&d.0, &opts_png_only()).unwrap().is_empty());
}

#[test]
fn spectrum_scaling_shows_cosine_amplitude() {
    let w = 250.0;
    let period = 2.0 * std::f64::consts::PI / w;
    let dt = period / 50.0;
    // 10.3 revolutions: the trailing 10 are used, so the harmonics are bin-exact.
    let n = 515;
    let s: Vec<f64> = (0..n)
        .map(|i| {
            let t = i as f64 * dt;
            4.0 + 3.0 * (2.0 * w * t).cos() + 0.5 * (w * t + 0.3).sin()
        })
        .collect();
    let spec = amplitude_spectrum(&s, dt, w);
    assert!(spec.iter().all(|p| p.0 > 0.0), "DC must be excluded");
    let at = |o: f64| spec.iter().find(|p| (p.0 - o).abs() < 1e-9).map(|p| p.1).unwrap();
    assert!((at(2.0) - 3.0).abs() < 1e-9, "{}", at(2.0));
    assert!((at(1.0) - 0.5).abs() < 1e-9, "{}", at(1.0));
    assert!(at(3.0) < 1e-9);
}

#[test]
fn number_formatting_and_colour_maps() {
    use super::style::{diverging, fmt_file, fmt_num};
    assert_eq!(fmt_num(0.0), "0");
    assert_eq!(fmt_num(20.0), "20");
    assert_eq!(fmt_num(0.30000000000000004), "0.3");
    assert_eq!(fmt_num(1234.5678), "1235");
    assert_eq!(fmt_num(1.5e6), "1.5e6");
    assert_eq!(fmt_num(-2.5e-4), "-2.5e-4");
    assert_eq!(fmt_file(12.5), "12p5");
    assert_eq!(fmt_file(500.0), "500");
    let c = diverging(0.0);
    assert_eq!((c.0, c.1, c.2), (247, 247, 247));
    let lo = diverging(-1.0);
    let hi = diverging(1.0);
    assert!(lo.2 > lo.0, "negative end is blue");
    assert!(hi.0 > hi.2, "positive end is red");
    assert_eq!(super::heatmap::log_ticks(1.0, 1000.0), vec![1.0, 10.0, 100.0, 1000.0]);
    assert_eq!(super::heatmap::log_ticks(4.7, 29.0), vec![5.0, 10.0, 20.0]);
    let e = super::heatmap::edges(&[10.0, 20.0, 40.0]);
    assert_eq!(e, vec![5.0, 15.0, 30.0, 50.0]);
}

fn rgb(path: &Path) -> image::RgbImage {
    image::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).to_rgb8()
}

/// Pixels of `img` inside `(x0, y0, x1, y1)` for which `pred(r, g, b)` holds.
fn count_pixels(
    img: &image::RgbImage,
    (x0, y0, x1, y1): (u32, u32, u32, u32),
    pred: impl Fn(i32, i32, i32) -> bool,
) -> usize {
    let mut n = 0;
    for y in y0..y1.min(img.height()) {
        for x in x0..x1.min(img.width()) {
            let p = img.get_pixel(x, y);
            n += pred(p[0] as i32, p[1] as i32, p[2] as i32) as usize;
        }
    }
    n
}

fn reddish(r: i32, g: i32, b: i32) -> bool {
    r > b + 25 && r > g + 25 && b > 15 // RdBu reds; excludes the vermilion (213, 94, 0)
}

fn bluish(r: i32, _g: i32, b: i32) -> bool {
    b > r + 25
}

/// The chart area of a figure: left of the legend column, below the title.
fn plot_area(img: &image::RgbImage) -> (u32, u32, u32, u32) {
    (60, 95, img.width() - super::style::LEGEND_W - 30, img.height() - 60)
}

/// The legend / colour-bar column of a figure.
fn side_column(img: &image::RgbImage) -> (u32, u32, u32, u32) {
    (img.width() - super::style::LEGEND_W, 80, img.width(), img.height())
}

#[test]
fn lyap1_maps_are_diverging_with_stipple_and_only_when_computed() {
    let d = TempDir::new("lyap");
    write_points(&d.0);
    let out = d.0.join("f");
    let got = names(&plot_points(&d.0.join(POINTS_CSV), &out, &opts_png_only()).unwrap());
    // One figure: 2 eccentricities × 2 laws × 2 directions in panels.
    let lyap: Vec<&String> = got.iter().filter(|n| n.starts_with("lyap1_")).collect();
    assert_eq!(lyap, ["lyap1_speed-clearance_by-eccentricity.png"], "{got:?}");
    let p = out.join(lyap[0]);
    assert_panels(&p, 8, 4);
    let img = rgb(&p);
    // Chaotic cells red, periodic ones blue, the colour bar both.
    assert!(count_pixels(&img, plot_area(&img), reddish) > 5000, "no red (λ1 > 0) cells");
    assert!(count_pixels(&img, plot_area(&img), bluish) > 5000, "no blue (λ1 < 0) cells");
    let side = side_column(&img);
    assert!(count_pixels(&img, side, reddish) > 500 && count_pixels(&img, side, bluish) > 500);
    // Tori have |λ1| ≤ stderr: stippled with black dots; the amplitude map of the same
    // layout has only its text in black.
    let black = |img: &image::RgbImage| count_pixels(img, plot_area(img), |r, g, b| r + g + b == 0);
    let amp = rgb(&out.join("amplitude_x_speed-clearance_by-eccentricity.png"));
    assert!(black(&img) > black(&amp) + 1000, "no stipple: {} vs {} black pixels", black(&img), black(&amp));
}

#[test]
fn lyap1_cells_classify_sign_inconclusive_off_and_failed() {
    use super::heatmap::Cell;
    use super::maps::lyap_cell;
    let d = TempDir::new("cells");
    write_points(&d.0);
    let rows = super::data::load_points(&d.0.join(POINTS_CSV)).unwrap();
    let find = |law: &str, dir: &str, w: f64, cl: f64| {
        rows.iter().find(|r| r.law == law && r.direction == dir && r.p == [w, cl, 10.0, 500.0]).unwrap()
    };
    assert!(matches!(lyap_cell(Some(find("hertz", "up", 1200.0, 80.0))), Cell::Value(v, false) if v > 0.0));
    assert!(matches!(lyap_cell(Some(find("hertz", "up", 300.0, 20.0))), Cell::Value(v, false) if v < 0.0));
    assert!(matches!(lyap_cell(Some(find("hertz", "up", 700.0, 40.0))), Cell::Inconclusive(_, false)));
    assert!(matches!(lyap_cell(Some(find("cubic", "up", 1100.0, 10.0))), Cell::Value(_, true)));
    assert!(matches!(lyap_cell(Some(find("cubic", "up", 500.0, 20.0))), Cell::Off));
    assert!(matches!(lyap_cell(Some(find("cubic", "up", 1200.0, 80.0))), Cell::Failed));
    assert!(matches!(lyap_cell(None), Cell::Missing));
    // Robust symmetric limit: one outlier in a small grid does not set it.
    use super::style::robust_absmax;
    let mut v: Vec<f64> = (0..35).map(|i| -5.0 - 0.01 * i as f64).collect();
    v.push(400.0);
    let m = robust_absmax(v.iter().copied());
    assert!((m - 5.34).abs() < 1e-9, "{m}");
    assert_eq!(robust_absmax(std::iter::empty()), 1.0);
    assert_eq!(robust_absmax([0.0, 0.0].into_iter()), 1.0);
    assert_eq!(robust_absmax([-3.0].into_iter()), 3.0);
}

/// A speed sweep (Hertz, run-up and run-down, 2δ₀ = 20 µm) written as `points.csv` and a
/// `poincare.csv` whose samples join it by point id: periodic below 800 rad/s (λ1 < 0),
/// tori up to 1100 (λ1 ≈ 0, inconclusive), chaotic above (λ1 > 0).
fn write_speed_sweep(dir: &Path, layout: Layout) {
    write_speed_sweep_in(dir, layout, &["up", "down"]);
}

/// [`write_speed_sweep`] for the directions `dirs` only.
fn write_speed_sweep_in(dir: &Path, layout: Layout, dirs: &[&str]) {
    let mut pts = points_header(layout);
    pts.push('\n');
    let mut poi = String::from(
        "point_id,law,direction,speed_rad_s,clearance_um,eccentricity_um,mass_kg,rev,x_um,y_um,vx_mm_s,vy_mm_s\n",
    );
    let mut id = 0;
    for &d in dirs {
        for k in 1..=20 {
            let w = 100.0 * k as f64;
            let (motion, l1, l1e) = if w < 800.0 {
                ("P1", -6.0 + w / 400.0, 0.3)
            } else if w <= 1100.0 {
                ("torus", 0.2 - w / 5000.0, 1.0)
            } else {
                ("chaotic", 8.0 + w / 200.0, 1.5)
            };
            let x0 = 10.0 + 0.01 * w + if d == "down" { 0.5 } else { 0.0 };
            let line = match layout {
                Layout::Old => {
                    format!("{id},hertz,{d},{w},20,20,500,5000,256,ok,{motion},{x0},{x0},,,,,,,,,,,,,,false")
                }
                _ => {
                    let on = layout == Layout::Lyap;
                    points_line(&[
                        ("point_id", id.to_string()),
                        ("law", "hertz".into()),
                        ("direction", d.into()),
                        ("speed_rad_s", w.to_string()),
                        ("clearance_um", "20".into()),
                        ("eccentricity_um", "20".into()),
                        ("mass_kg", "500".into()),
                        ("status", "ok".into()),
                        ("motion", motion.into()),
                        ("settled", "true".into()),
                        ("settle_revs", "256".into()),
                        ("lyap1_per_s", if on { l1.to_string() } else { String::new() }),
                        ("lyap1_stderr_per_s", if on { l1e.to_string() } else { String::new() }),
                        ("x_half_p2p_um", x0.to_string()),
                        ("y_half_p2p_um", x0.to_string()),
                        ("validity_exceeded", "false".into()),
                        ("backend", "cpu".into()),
                    ])
                }
            };
            writeln!(pts, "{line}").unwrap();
            for rev in 0..32 {
                let r = rev as f64;
                let x = x0
                    + match motion {
                        "P1" => 0.0,
                        "torus" => 2.0 * (0.9 * r).cos(),
                        _ => 6.0 * (1.7 * r * r).sin(),
                    };
                writeln!(poi, "{id},hertz,{d},{w},20,20,500,{rev},{x},{},0,0", 0.5 * x).unwrap();
            }
            id += 1;
        }
    }
    std::fs::write(dir.join(POINTS_CSV), pts).unwrap();
    std::fs::write(dir.join(POINCARE_CSV), poi).unwrap();
}

/// The bifurcation diagram of `poincare.csv` in `dir` drawn with no `points.csv` beside it.
fn bifurcation_without_points(dir: &Path, tag: &str) -> Vec<u8> {
    let bare = TempDir::new(tag);
    std::fs::copy(dir.join(POINCARE_CSV), bare.0.join(POINCARE_CSV)).unwrap();
    let out = bare.0.join("f");
    plot_poincare(&bare.0.join(POINCARE_CSV), &out, &opts_png_only()).unwrap();
    std::fs::read(out.join("bifurcation_x.png")).unwrap()
}

#[test]
fn bifurcation_points_are_coloured_by_lyap1() {
    // One direction: the samples are coloured by λ1.
    let d = TempDir::new("bif-lyap");
    write_speed_sweep_in(&d.0, Layout::Lyap, &["up"]);
    let got = names(&plot_dir(&d.0, &opts_png_only()).unwrap());
    for n in ["bifurcation_x.png", "bifurcation_y.png"] {
        assert!(got.contains(n), "missing {n}: {got:?}");
        assert_not_blank(&d.0.join(FIGURES_DIR).join(n), FIGURE_SIZE);
    }
    // A 1-D sweep: no heatmaps, hence no λ1 map.
    assert!(!got.iter().any(|n| n.starts_with("lyap1_")), "{got:?}");
    let p = d.0.join(FIGURES_DIR).join("bifurcation_x.png");
    let img = rgb(&p);
    assert!(count_pixels(&img, plot_area(&img), reddish) > 300, "no red (chaotic) samples");
    assert!(count_pixels(&img, plot_area(&img), bluish) > 300, "no blue (periodic) samples");
    assert!(count_pixels(&img, side_column(&img), reddish) > 500, "no colour bar");
    assert_ne!(std::fs::read(&p).unwrap(), bifurcation_without_points(&d.0, "bif-lyap-bare"));
}

#[test]
fn bifurcation_tells_run_up_from_run_down_by_colour() {
    // Both directions: blue rings (up) and vermilion dots (down) of one size, whether or not
    // points.csv has λ1.
    let d = TempDir::new("bif-dirs");
    write_speed_sweep(&d.0, Layout::Lyap);
    plot_dir(&d.0, &opts_png_only()).unwrap();
    let img = rgb(&d.0.join(FIGURES_DIR).join("bifurcation_x.png"));
    let area = plot_area(&img);
    let blue = |r: i32, g: i32, b: i32| (r - 0).abs() < 40 && (g - 114).abs() < 40 && b > 140;
    let vermilion = |r: i32, g: i32, b: i32| r > 170 && (g - 94).abs() < 40 && b < 60;
    assert!(count_pixels(&img, area, blue) > 300, "no run-up samples");
    assert!(count_pixels(&img, area, vermilion) > 300, "no run-down samples");
    assert!(count_pixels(&img, side_column(&img), reddish) < 50, "no λ1 colour bar with two directions");
}

#[test]
fn older_csvs_and_lyapunov_off_plot_as_before() {
    let mut sets = Vec::new();
    for layout in [Layout::Old, Layout::LyapOff] {
        // The 2-D fixture: every figure but the λ1 maps.
        let d = TempDir::new("old");
        write_points_as(&d.0, layout);
        write_poincare(&d.0);
        let got = names(&plot_dir(&d.0, &opts_png_only()).unwrap());
        assert!(!got.iter().any(|n| n.starts_with("lyap1_")), "{layout:?}: {got:?}");
        for n in ["motion_speed-clearance_by-eccentricity.png", "amplitude_y_speed-clearance_by-eccentricity.png"] {
            assert!(got.contains(n), "{layout:?}: missing {n}");
            assert_panels(&d.0.join(FIGURES_DIR).join(n), 8, 4);
        }
        sets.push(got);
        // Bifurcation diagrams joined to points without λ1 look exactly as without points.csv.
        let d = TempDir::new("old-bif");
        write_speed_sweep(&d.0, layout);
        plot_dir(&d.0, &opts_png_only()).unwrap();
        let drawn = std::fs::read(d.0.join(FIGURES_DIR).join("bifurcation_x.png")).unwrap();
        assert!(drawn == bifurcation_without_points(&d.0, "old-bif-bare"), "{layout:?}: bifurcation look changed");
    }
    assert_eq!(sets[0], sets[1]);
}

#[test]
fn motion_map_shows_every_class_in_its_fixed_colour() {
    use super::style::motion_color;
    let classes = [
        "P1",
        "P2",
        "P3",
        "P4",
        "P5",
        "P6",
        "P7",
        "P8",
        "torus",
        "torus/P2",
        "torus/P3",
        "torus/P4",
        "torus/P5",
        "torus/P6",
        "torus/P7",
        "torus/P8",
        "chaotic",
        "unsettled",
        "undetermined",
    ];
    let d = TempDir::new("motion");
    let mut s = points_header(Layout::Lyap);
    s.push('\n');
    // 10 speeds × 2 clearances: the 19 classes, then one failed run.
    for i in 0..20 {
        let (w, cl) = (100.0 * (i % 10 + 1) as f64, if i < 10 { 10.0 } else { 20.0 });
        let ok = i < classes.len();
        let motion = if ok { classes[i] } else { "failed" };
        let sub = motion.parse::<crate::observe::Motion>().ok().and_then(|m| m.subharmonic_order());
        let f = |v: &str| if ok { v.to_string() } else { String::new() };
        let line = points_line(&[
            ("point_id", i.to_string()),
            ("law", "hertz".into()),
            ("direction", "none".into()),
            ("speed_rad_s", w.to_string()),
            ("clearance_um", cl.to_string()),
            ("eccentricity_um", "20".into()),
            ("mass_kg", "500".into()),
            ("status", if ok { "ok" } else { "diverged" }.into()),
            ("motion", motion.into()),
            ("subharmonic_order", sub.map_or(String::new(), |k| k.to_string())),
            ("settled", (motion != "unsettled").to_string()),
            ("lyap1_per_s", f("-1")),
            ("lyap1_stderr_per_s", f("0.1")),
            ("x_half_p2p_um", f("3")),
            ("y_half_p2p_um", f("3")),
            ("validity_exceeded", "false".into()),
        ]);
        writeln!(s, "{line}").unwrap();
    }
    // subharmonic_order is redundant with the label: the map must not need it.
    let s = s.replace(",subharmonic_order,", ",subharmonic_order_unused,");
    std::fs::write(d.0.join(POINTS_CSV), s).unwrap();
    let out = d.0.join("f");
    plot_points(&d.0.join(POINTS_CSV), &out, &opts_png_only()).unwrap();
    let img = rgb(&out.join("motion_speed-clearance.png"));
    let legend = side_column(&img);
    for m in classes {
        let c = motion_color(m);
        let exact = |r: i32, g: i32, b: i32| (r, g, b) == (c.0 as i32, c.1 as i32, c.2 as i32);
        assert!(count_pixels(&img, plot_area(&img), exact) > 1000, "{m}: no cell in its colour");
        assert!(count_pixels(&img, legend, exact) > 150, "{m}: no legend swatch in its colour");
    }
    // The failed run is hatched (its light grey fill), in the map and the legend.
    let hatch = |r: i32, g: i32, b: i32| (r, g, b) == (225, 225, 225);
    assert!(count_pixels(&img, plot_area(&img), hatch) > 500 && count_pixels(&img, legend, hatch) > 50);
    // Every class tells from every other and from the hatch fill; unsettled clearly.
    let dist = |a: (u8, u8, u8), b: (u8, u8, u8)| {
        let d = |x: u8, y: u8| (x as f64 - y as f64).powi(2);
        (d(a.0, b.0) + d(a.1, b.1) + d(a.2, b.2)).sqrt()
    };
    let rgb3 = |m: &str| {
        let c = motion_color(m);
        (c.0, c.1, c.2)
    };
    for (i, a) in classes.iter().enumerate() {
        assert!(dist(rgb3(a), (225, 225, 225)) > 25.0, "{a} vs hatch");
        for b in &classes[i + 1..] {
            let min = if *a == "unsettled" || *b == "unsettled" { 60.0 } else { 30.0 };
            assert!(dist(rgb3(a), rgb3(b)) > min, "{a} vs {b}: too alike");
        }
    }
}

#[test]
fn report_page_shows_every_figure_and_its_links_resolve() {
    use scraper::{Html, Selector};
    let d = TempDir::new("page");
    write_all(&d.0);
    std::fs::write(
        d.0.join(crate::format::JUMPS_CSV),
        format!("{}\nhertz,10,10,500,up,2,3,200,300,1,1,200,500,200,300,0\n", crate::format::JUMPS_COLUMNS.join(",")),
    )
    .unwrap();
    std::fs::write(
        d.0.join(crate::format::MANIFEST_JSON),
        r#"{"spec":{"name":"page-test","description":"a <test> run","mode":"continuation"},"backend":"cpu","rows":384,"failures":[{"point_id":1}],"notes":["a note"]}"#,
    )
    .unwrap();
    let drawn = draw_dir(&d.0, &PlotOptions::default()).unwrap();
    // A figure left by an earlier `plot` is listed too.
    std::fs::copy(d.0.join("figures/poincare-xy.png"), d.0.join("figures/old-figure.png")).unwrap();
    let page = page::write_report(&d.0, &drawn).unwrap();
    assert_eq!(page, d.0.join(crate::format::REPORT_HTML));
    let text = std::fs::read_to_string(&page).unwrap();
    let html = Html::parse_document(&text);
    assert!(html.errors.is_empty(), "parse errors: {:?}", html.errors);
    let sel = |s: &str| Selector::parse(s).unwrap();
    // Every link and image resolves: files beside the page, anchors to an element's id.
    let ids: BTreeSet<String> = html.select(&sel("[id]")).map(|e| e.value().attr("id").unwrap().to_string()).collect();
    let mut targets = BTreeSet::new();
    for (s, attr) in [("a[href]", "href"), ("img[src]", "src")] {
        for e in html.select(&sel(s)) {
            let t = e.value().attr(attr).unwrap();
            assert!(!t.contains("://") && !t.starts_with('/'), "{t}: not a relative link");
            match t.strip_prefix('#') {
                Some(id) => assert!(ids.contains(id), "#{id}: no such element"),
                None => {
                    assert!(d.0.join(t).is_file(), "{t}: no such file");
                    targets.insert(t.to_string());
                }
            }
        }
    }
    // Every figure file of the run is referenced, each figure has a caption.
    let files: Vec<String> = std::fs::read_dir(d.0.join(FIGURES_DIR))
        .unwrap()
        .map(|e| format!("{FIGURES_DIR}/{}", e.unwrap().file_name().to_string_lossy()))
        .collect();
    assert_eq!(files.len(), 2 * DEFAULT_FIGURES.len() + 1);
    for f in &files {
        assert!(targets.contains(f), "{f} is not on the page");
    }
    let figures: Vec<_> = html.select(&sel("figure")).collect();
    assert_eq!(figures.len(), DEFAULT_FIGURES.len() + 1);
    for f in &figures {
        let cap: String = f.select(&sel("figcaption")).flat_map(|c| c.text()).collect();
        assert!(cap.trim().len() > 10, "short caption {cap:?}");
    }
    let caption_of = |png: &str| {
        figures
            .iter()
            .find(|f| f.select(&sel("img")).any(|i| i.value().attr("src") == Some(png)))
            .map(|f| f.select(&sel("figcaption")).flat_map(|c| c.text()).collect::<String>())
            .unwrap()
    };
    assert!(caption_of("figures/freq-amp_x_by-clearance.png").starts_with("Frequency–amplitude curves"));
    assert!(caption_of("figures/old-figure.png").contains("earlier"));
    // The manifest's facts (escaped), the flagged points and the jumps table.
    let body: String = html.root_element().text().collect();
    assert!(body.contains("a <test> run") && body.contains("a note"), "manifest facts");
    assert!(text.contains("a &lt;test&gt; run"));
    // The answer first: the verdicts and the figures come before the flagged points.
    let at = |id: &str| text.find(&format!("id=\"{id}\"")).unwrap_or_else(|| panic!("no #{id}"));
    assert!(at("summary") < at("verdicts") && at("verdicts") < at("figures") && at("figures") < at("flagged"));
    // Rows per verdict (the fixture: 384 rows; 6 failed: cubic 1200/80 × 2 eccentricities × 2
    // directions, Hertz 100/10 run-down × 2 eccentricities; chaotic run-up and uncertified
    // run-down at 1100–1200 rad/s, 80 µm, 8 each less the 2 failed cubic ones).
    let verdict_rows: Vec<Vec<String>> = html
        .select(&sel("#verdicts ~ table"))
        .next()
        .unwrap()
        .select(&sel("tr"))
        .map(|r| r.select(&sel("th, td")).map(|c| c.text().collect::<String>()).collect())
        .collect();
    let total = |v: &str| {
        let row = verdict_rows.iter().find(|r| r[0] == v).unwrap_or_else(|| panic!("no {v} row: {verdict_rows:?}"));
        row.last().unwrap().split(' ').next().unwrap().parse::<usize>().unwrap()
    };
    assert_eq!((total("regular"), total("chaotic"), total("uncertified"), total("failed")), (366, 6, 6, 6));
    // Flagged points, one table per reason after the heading.
    let groups: Vec<String> = html.select(&sel("#flagged ~ h3")).map(|h| h.text().collect::<String>()).collect();
    let group_rows = |what: &str| {
        let i = groups.iter().position(|g| g.starts_with(what)).unwrap_or_else(|| panic!("no {what}: {groups:?}"));
        html.select(&sel("#flagged ~ table")).nth(i).unwrap().select(&sel("tr")).count() - 1
    };
    assert_eq!(group_rows("failed: nan"), 2, "{groups:?}");
    assert_eq!(group_rows("failed: diverged"), 4);
    assert_eq!(group_rows("uncertified: lyapunov_unresolved"), 6);
    assert!(groups.iter().all(|g| !g.starts_with("chaotic")), "chaos is an answer, not a flag: {groups:?}");
    assert!(html.select(&sel("#jumps")).next().is_some(), "jumps section");
    let jump_rows = html.select(&sel("#jumps ~ table")).next().unwrap().select(&sel("tr")).count();
    assert_eq!(jump_rows, 2, "header and one jump");
}

#[test]
fn xy_sections_show_every_law_at_the_chosen_parameters() {
    // Point ids differ between the laws (as in a run); the section joins them on parameters.
    let d = TempDir::new("xy");
    let mut s = String::from(
        "point_id,law,direction,speed_rad_s,clearance_um,eccentricity_um,mass_kg,rev,x_um,y_um,vx_mm_s,vy_mm_s\n",
    );
    for (k, w) in [300.0, 600.0].iter().enumerate() {
        for (law, base) in [("hertz", 0), ("cubic", 100)] {
            for rev in 0..40 {
                // 600 rad/s: a closed curve (many distinct samples); 300: one fixed point.
                let a = if k == 1 { 0.3 * rev as f64 } else { 0.0 };
                writeln!(s, "{},{law},none,{w},20,20,500,{rev},{},{},0,0", base + k, 5.0 * a.cos(), 3.0 * a.sin())
                    .unwrap();
            }
        }
    }
    std::fs::write(d.0.join(POINCARE_CSV), s).unwrap();
    let out = d.0.join("f");
    let got = names(&plot_poincare(&d.0.join(POINCARE_CSV), &out, &opts_png_only()).unwrap());
    assert!(got.contains("poincare-xy.png"), "{got:?}");
    assert_panels(&out.join("poincare-xy.png"), 2, 2);
    // Chosen by id: both points, both laws.
    let mut opts = opts_png_only();
    opts.points = vec!["0".into(), "1".into()];
    plot_poincare(&d.0.join(POINCARE_CSV), &out, &opts).unwrap();
    assert_panels(&out.join("poincare-xy.png"), 4, 2);
    opts.points = vec!["77".into()];
    let e = plot_poincare(&d.0.join(POINCARE_CSV), &out, &opts).unwrap_err();
    assert!(e.is_input_error() && e.to_string().contains("point") && e.to_string().contains("77"), "{e}");
}

/// A point's spectra of `n` bins of order `i / 16` (x and y alike): tones at 1× (bin 16), 1/2
/// (bin 8) and 3× (bin 48) with half-height shoulders, a floor of 1e-6 elsewhere.
fn synthetic_bins(n: usize) -> Vec<(f64, f64)> {
    (1..=n)
        .map(|i| {
            let a = match i {
                16 => 10.0,
                8 => 1.0,
                48 => 0.3,
                15 | 17 => 5.0,
                7 | 9 => 0.5,
                _ => 1e-6 * (1.0 + (i % 3) as f64),
            };
            (i as f64 / 16.0, a)
        })
        .collect()
}

fn spectrum_rows(id: &str, law: &str, bins: &[(f64, f64)]) -> Vec<super::data::SpectrumRow> {
    super::data::Coord::both()
        .into_iter()
        .flat_map(|c| {
            bins.iter().map(move |&(order, amplitude)| super::data::SpectrumRow {
                point_id: id.into(),
                law: law.into(),
                direction: "up".into(),
                coord: c,
                order,
                amplitude,
            })
        })
        .collect()
}

#[test]
fn peak_spectra_are_drawn_as_stems_and_full_ones_as_lines() {
    use super::options::RunSpectra;
    use super::spectra::{looks_full, point_panels};
    use crate::spec::Spectra;
    let d = TempDir::new("spectra-kind");
    write_points(&d.0);
    let points = data::load_points(&d.0.join(POINTS_CSV)).unwrap();
    // Point 1 (100 rad/s, 10 µm, 10 µm): its hertz and cubic rows, run-up.
    let at = points.iter().find(|r| r.point_id == "1" && r.law == "hertz" && r.direction == "up").unwrap();
    let full = synthetic_bins(128);
    let peaks = crate::observe::spectrum::top_peaks(&full, 3);
    assert_eq!(peaks, vec![(0.5, 1.0), (1.0, 10.0), (3.0, 0.3)]);
    assert!(looks_full(&full.iter().map(|b| b.0).collect::<Vec<_>>()));
    assert!(!looks_full(&peaks.iter().map(|b| b.0).collect::<Vec<_>>()));
    let vc = 3.0789;
    for (rows, kind, stems) in [
        (&full, Some(Spectra::Full), false),
        (&full, None, false),
        (&peaks, Some(Spectra::Peaks(3)), true),
        (&peaks, None, true),
    ] {
        let spectra: Vec<_> = ["hertz", "cubic"].iter().flat_map(|law| spectrum_rows("1", law, rows)).collect();
        let (panels, any_peaks) = point_panels(&points, &spectra, at, &RunSpectra { kind, vc_order: vc }, 8.0);
        assert_eq!(any_peaks, stems, "{kind:?}");
        assert_eq!(panels.len(), 2, "x and y");
        for p in &panels {
            assert!(
                p.log_y && p.vlines.iter().any(|v| v.1 == "Nbκ" && v.0 == vc) && p.vlines.iter().any(|v| v.1 == "1/2")
            );
            let (floor, top) = p.y_range.unwrap();
            assert_eq!(top, 20.0, "twice the largest amplitude");
            assert_eq!(p.lines.len(), 2, "one series per law");
            for l in &p.lines {
                if stems {
                    // One vertical stem from the floor up to each peak, a marker on top.
                    let tips: Vec<(f64, f64)> = l.segments.iter().map(|s| s[1]).collect();
                    assert_eq!(tips, peaks, "{kind:?}");
                    assert!(l.segments.iter().all(|s| s.len() == 2 && s[0] == (s[1].0, floor)));
                } else {
                    // One connected line through every bin shown (orders up to 8 of 8).
                    assert_eq!(l.segments.len(), 1);
                    assert_eq!(l.segments[0].len(), 128);
                }
            }
            if stems {
                assert_eq!(p.scatter.len(), 2);
                assert!(p.scatter.iter().all(|s| s.points == peaks));
            } else {
                assert!(p.scatter.is_empty());
            }
        }
    }
}

#[test]
fn the_manifest_tells_peaks_from_full_and_gives_the_ball_pass_order() {
    use super::options::RunSpectra;
    use crate::spec::Spectra;
    let d = TempDir::new("spectra-manifest");
    let info = RunSpectra::of_dir(&d.0);
    assert_eq!(info.kind, None, "no manifest");
    let spec = crate::spec::parse(
        "[bearing]\nn_balls = 10\nball_diameter_mm = 20\ninner_race_radius_mm = 36.81\nouter_race_radius_mm = 58.835\n\
         [axes]\nspeed_rad_s = [300, 600]\n[output]\nspectra_peaks = 3\n",
        "m.toml",
    )
    .unwrap();
    let manifest = serde_json::json!({ "spec_toml": spec.to_toml() });
    std::fs::write(d.0.join(crate::format::MANIFEST_JSON), manifest.to_string()).unwrap();
    let info = RunSpectra::of_dir(&d.0);
    assert_eq!(info.kind, Some(Spectra::Peaks(3)));
    assert_eq!(info.vc_order, spec.bearing.vc_order());
    assert!((info.vc_order - crate::model::Bearing::SKF_6312.vc_order()).abs() > 0.1, "the run's own bearing");
    // plot_dir draws the point's figure (stems) and says so on the cascade.
    write_points(&d.0);
    let rows = synthetic_bins(128);
    let peaks = crate::observe::spectrum::top_peaks(&rows, 3);
    let mut s = String::from("point_id,law,direction,coord,order,amplitude_um\n");
    for (id, law) in [("1", "hertz"), ("1", "cubic"), ("2", "hertz"), ("2", "cubic")] {
        for c in ["x", "y"] {
            for (o, a) in &peaks {
                writeln!(s, "{id},{law},up,{c},{o},{a}").unwrap();
            }
        }
    }
    std::fs::write(d.0.join(SPECTRA_CSV), s).unwrap();
    let drawn = draw_dir(&d.0, &opts_png_only()).unwrap();
    let fig = drawn.figures.iter().find(|f| f.0.file_name().unwrap() == "spectrum-point.png");
    let (png, caption) = fig.unwrap_or_else(|| panic!("{:?}", names(&drawn.files)));
    assert!(caption.contains("the 3 largest peaks per coordinate (output.spectra = \"peaks\")"), "{caption}");
    assert_not_blank(png, TALL_FIGURE_SIZE);
    // A point asked for by name that has no spectrum is refused, naming the flag and the id.
    let asked = PlotOptions { points: vec!["3".into()], ..opts_png_only() };
    let err = draw_dir(&d.0, &asked).expect_err("point 3 has no spectra rows").to_string();
    assert!(err.contains("`--point` = 3:") && err.contains("rows in spectra.csv"), "{err}");
    let cascade = drawn.figures.iter().find(|f| f.0.file_name().unwrap() == "spectrum-map_x_by-clearance.png");
    let (_, caption) = cascade.unwrap_or_else(|| panic!("{:?}", names(&drawn.files)));
    assert!(caption.contains("Spectral cascade"), "{caption}");
}
