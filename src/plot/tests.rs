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

fn write_points(dir: &Path) {
    let mut s = String::from(POINTS_HEADER);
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
                        if status != "ok" {
                            writeln!(
                                s,
                                "{id},{law},{d},{w},{cl},{e},500,5000,256,{status},{motion},,,,,,,,,,,,,,,,false"
                            )
                            .unwrap();
                            continue;
                        }
                        let x = amp(law, d, w, cl, e, 0);
                        let y = amp(law, d, w, cl, e, 1);
                        let valid = law == "cubic" && w == 1100.0;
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
    let mut id = 0;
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

#[test]
fn every_figure_kind_is_written_and_not_blank() {
    let d = TempDir::new("all");
    write_all(&d.0);
    let opts = PlotOptions::default();
    let written = plot_dir(&d.0, &opts).unwrap();
    let got = names(&written);
    let expected_png = [
        // heatmaps over each pair of swept axes (speed, clearance, eccentricity)
        "amplitude_hertz_up_x_speed-clearance.png",
        "amplitude_cubic_down_y_speed-clearance.png",
        "amplitude_hertz_up_x_speed-eccentricity.png",
        "amplitude_cubic_up_y_clearance-eccentricity.png",
        "amplitude-diff_hertz-cubic_up_x_speed-clearance.png",
        "amplitude-diff_hertz-cubic_down_y_clearance-eccentricity.png",
        "motion_hertz_up_speed-clearance.png",
        "motion_cubic_down_clearance-eccentricity.png",
        "freq-amp_x_by-clearance.png",
        "freq-amp_y_by-eccentricity.png",
        "bifurcation_hertz_x_clearance-10.png",
        "bifurcation_cubic_y_clearance-20.png",
        "spectrum-map_hertz_up_x.png",
        "spectrum-map_cubic_down_y.png",
        "trace-time_300rad_s.png",
        "trace-spectrum_300rad_s.png",
        "static_force-deformation.png",
        "static_stiffness-force.png",
    ];
    for e in expected_png {
        assert!(got.contains(e), "missing {e}; got {got:?}");
        let svg = e.replace(".png", ".svg");
        assert!(got.contains(&svg), "missing {svg}");
    }
    // 3 pairs × 2 laws × 2 dirs × 2 coords amplitude + 3 × 2 × 2 diff + 3 × 2 × 2 motion
    // + 2 × 2 freq-amp + 2 laws × 2 clearances × 2 coords bifurcation + 2 × 2 × 2 spectrum
    // maps + 2 trace + 2 static
    let n_png = got.iter().filter(|n| n.ends_with(".png")).count();
    assert_eq!(n_png, 24 + 12 + 12 + 4 + 8 + 8 + 2 + 2, "{got:?}");
    for p in &written {
        assert!(p.is_file(), "{}", p.display());
        if p.extension().unwrap() == "png" {
            let n = p.file_name().unwrap().to_string_lossy();
            let size = if n.starts_with("trace-") || n.starts_with("static_stiffness") {
                TALL_FIGURE_SIZE
            } else {
                FIGURE_SIZE
            };
            assert_not_blank(p, size);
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
    let opts = PlotOptions { log_color: true, svg: false, ..PlotOptions::default() };
    let got = names(&plot_dir(&d.0, &opts).unwrap());
    let want: BTreeSet<String> = ["freq-amp_x.png", "freq-amp_y.png"].iter().map(|s| s.to_string()).collect();
    assert_eq!(got, want);
    assert_not_blank(&d.0.join("figures/freq-amp_x.png"), FIGURE_SIZE);

    // Log colour on a two-axis sweep.
    let d2 = TempDir::new("log2");
    write_points(&d2.0);
    let out = d2.0.join("figs");
    let w = plot_points(&d2.0.join(POINTS_CSV), &out, &opts).unwrap();
    let p = out.join("amplitude_hertz_up_x_speed-clearance.png");
    assert!(w.contains(&p));
    assert_not_blank(&p, FIGURE_SIZE);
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
