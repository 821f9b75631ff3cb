//! `report.html`: one self-contained page per run directory — run summary, the manifest's
//! key facts, the verdicts per motion class, every figure of `figures/` with a one-line
//! caption, the jumps / folds / Table 2 tables when the run has them, and last the flagged points
//! (uncertified, failed, still drifting, validity exceeded) grouped by reason. Figures are linked beside it (relative paths), nothing is fetched from outside.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::csvio::{table_file, Table};
use super::data::{direction_words, law_name, load_points, AXES};
use super::error::PlotError;
use super::style::{fmt_num, Drawn};
use crate::format::{
    FIGURES_DIR, FOLDS_CSV, JUMPS_CSV, MANIFEST_JSON, POINTS_CSV, REPORT_HTML, STREAMED_TABLES, TABLE2_CSV,
};
use crate::output::{replace_atomically, Temporary};
use crate::verdict::Verdict;

/// Most flagged points listed per reason (the rest are counted).
pub const MAX_FLAGGED_ROWS: usize = 200;
/// Most rows of a table (jumps, Table 2) shown on the page.
pub const MAX_TABLE_ROWS: usize = 500;

/// `text` with the five HTML-special characters escaped.
fn esc(text: &str) -> String {
    let mut s = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => s.push_str("&amp;"),
            '<' => s.push_str("&lt;"),
            '>' => s.push_str("&gt;"),
            '"' => s.push_str("&quot;"),
            '\'' => s.push_str("&#39;"),
            c => s.push(c),
        }
    }
    s
}

/// A path segment as it goes into an `href`/`src`: figure names are plain ASCII
/// ([`super::style::file_stem`]); anything else is percent-encoded.
fn href(name: &str) -> String {
    let mut s = String::new();
    for b in name.bytes() {
        if b.is_ascii_alphanumeric() || matches!(b, b'_' | b'-' | b'.') {
            s.push(b as char);
        } else {
            let _ = write!(s, "%{b:02X}");
        }
    }
    s
}

const STYLE: &str = "body{font-family:sans-serif;max-width:1400px;margin:1em auto;padding:0 1em;color:#222}\
table{border-collapse:collapse;margin:0.5em 0}td,th{border:1px solid #ccc;padding:2px 8px;text-align:left}\
th{background:#f0f0f0}figure{margin:1.5em 0;border-top:1px solid #ddd;padding-top:0.5em}\
img{max-width:100%;height:auto}figcaption{color:#444;margin-top:0.3em}.flag{color:#a00}";

/// Writes `dir/report.html` for the figures in `dir/figures/` (captions from `drawn`, and a
/// file name for any figure there that `drawn` does not hold), atomically; returns its path.
pub fn write_report(dir: &Path, drawn: &Drawn) -> Result<PathBuf, PlotError> {
    let html = report_html(dir, drawn)?;
    let path = dir.join(REPORT_HTML);
    let io = |file: &Path| {
        let file = file.to_path_buf();
        move |source| PlotError::Io { file, source }
    };
    replace_atomically(
        &path,
        Temporary::KeepExtension,
        |tmp| std::fs::write(tmp, html.as_bytes()).map_err(io(tmp)),
        io(&path),
    )?;
    Ok(path)
}

/// The page's HTML.
pub fn report_html(dir: &Path, drawn: &Drawn) -> Result<String, PlotError> {
    let manifest: Option<serde_json::Value> =
        crate::bounded::read_text_bounded(&dir.join(MANIFEST_JSON), crate::bounded::MAX_MANIFEST_BYTES)
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok());
    let name = manifest
        .as_ref()
        .and_then(|m| m["spec"]["name"].as_str().map(str::to_string))
        .or_else(|| dir.file_name().map(|n| n.to_string_lossy().into_owned()))
        .unwrap_or_else(|| "run".into());
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{} — sweep-gpu report</title>\n\
         <style>{STYLE}</style>\n</head>\n<body>\n<h1>Run <code>{}</code></h1>\n",
        esc(&name),
        esc(&name)
    );
    if let Some(d) = manifest.as_ref().and_then(|m| m["spec"]["description"].as_str()) {
        let _ = writeln!(h, "<p>{}</p>", esc(d));
    }
    let figures = figure_list(dir, drawn)?;
    let points_csv = dir.join(POINTS_CSV);
    let points = if table_file(&points_csv).is_some() { load_points(&points_csv)? } else { Vec::new() };
    let has_verdicts = !points.is_empty() && points.iter().all(|r| r.verdict.is_some());
    // The answer first: the verdicts and the figures, then the tables, the flagged points last.
    let mut sections = vec![("summary", "Summary")];
    if has_verdicts {
        sections.push(("verdicts", "Verdicts"));
    }
    sections.push(("figures", "Figures"));
    let jumps = dir.join(JUMPS_CSV);
    let table2 = dir.join(TABLE2_CSV);
    if jumps.is_file() {
        sections.push(("jumps", "Jumps"));
    }
    let folds = dir.join(FOLDS_CSV);
    if folds.is_file() {
        sections.push(("folds", "Folds (harmonic balance)"));
    }
    if table2.is_file() {
        sections.push(("table2", "Table 2"));
    }
    sections.push(("flagged", "Flagged points"));
    h.push_str("<nav><ul>\n");
    for (id, title) in &sections {
        let _ = writeln!(h, "<li><a href=\"#{id}\">{title}</a></li>");
    }
    h.push_str("</ul></nav>\n");

    // Summary: the manifest's key facts and the points' counts.
    h.push_str("<h2 id=\"summary\">Summary</h2>\n<table>\n");
    let mut row = |k: &str, v: String| {
        let _ = writeln!(h, "<tr><th>{}</th><td>{}</td></tr>", esc(k), esc(&v));
    };
    if let Some(m) = &manifest {
        let s = |v: &serde_json::Value| match v {
            serde_json::Value::String(s) => s.clone(),
            serde_json::Value::Null => String::new(),
            v => v.to_string(),
        };
        for (k, v) in [
            ("spec", s(&m["spec_path"])),
            ("mode", s(&m["spec"]["mode"])),
            ("backend", s(&m["backend"])),
            ("precision", s(&m["precision"])),
            ("rows", s(&m["rows"])),
            ("unsettled rows", s(&m["unsettled_rows"])),
            ("validity exceeded rows", s(&m["validity_exceeded_rows"])),
            ("failed points", m["failures"].as_array().map_or(String::new(), |f| f.len().to_string())),
            ("RK4 steps·instances", s(&m["total_rk4_steps"])),
            ("wall time [s]", m["wall_time_s"].as_f64().map_or(String::new(), fmt_num)),
            ("started (UTC)", s(&m["started_utc"])),
            ("finished (UTC)", s(&m["finished_utc"])),
            ("version", format!("{} {}", s(&m["version"]), s(&m["build"]["git_commit"]))),
            ("host", format!("{} ({} logical CPUs)", s(&m["host"]["cpu_model"]), s(&m["host"]["logical_cpus"]))),
            ("run id", s(&m["run_id"])),
        ] {
            if !v.trim().is_empty() {
                row(k, v);
            }
        }
    } else {
        row("manifest", format!("no {MANIFEST_JSON} in this directory"));
    }
    if !points.is_empty() {
        let mut laws: Vec<String> = points.iter().map(|r| law_name(&r.law)).collect();
        laws.dedup();
        laws.sort();
        laws.dedup();
        row("laws", laws.join(", "));
        let values = super::data::axis_values(&points.iter().map(|r| r.p).collect::<Vec<_>>());
        for (a, v) in AXES.iter().zip(&values) {
            let text = match v.len() {
                0 => continue,
                1 => fmt_num(v[0]),
                n => format!("{n} values, {} … {}", fmt_num(v[0]), fmt_num(v[n - 1])),
            };
            row(a.label, text);
        }
        let mut motions: BTreeMap<String, usize> = BTreeMap::new();
        for r in points.iter().filter(|r| r.ok) {
            *motions.entry(r.motion.clone()).or_default() += 1;
        }
        let m: Vec<String> = motions.iter().map(|(k, n)| format!("{k}: {n}")).collect();
        row("motion types (rows)", m.join(", "));
    }
    h.push_str("</table>\n");
    // The tables of the run, in each format it was written in.
    let tables: Vec<String> = STREAMED_TABLES
        .iter()
        .flat_map(|(c, p)| [*c, *p])
        .filter(|f| dir.join(f).is_file())
        .map(|f| format!("<a href=\"{}\">{}</a>", href(f), esc(f)))
        .collect();
    if !tables.is_empty() {
        let _ = writeln!(h, "<p>Tables: {}.</p>", tables.join(", "));
    }
    if let Some(notes) = manifest.as_ref().and_then(|m| m["notes"].as_array()).filter(|n| !n.is_empty()) {
        h.push_str("<h3>Notes</h3>\n<ul>\n");
        for n in notes {
            let _ = writeln!(h, "<li>{}</li>", esc(n.as_str().unwrap_or_default()));
        }
        h.push_str("</ul>\n");
    }

    if has_verdicts {
        verdict_section(&mut h, &points);
    }

    // Figures.
    let _ = writeln!(
        h,
        "<h2 id=\"figures\">Figures</h2>\n<p>{} figures in <code>{FIGURES_DIR}/</code>.</p>",
        figures.len()
    );
    h.push_str("<ol>\n");
    for f in &figures {
        let _ = writeln!(h, "<li><a href=\"#{}\">{}</a></li>", esc(&f.id), esc(&f.caption));
    }
    h.push_str("</ol>\n");
    for f in &figures {
        let src = format!("{FIGURES_DIR}/{}", href(&f.png));
        let _ = write!(
            h,
            "<figure id=\"{}\">\n<a href=\"{src}\"><img src=\"{src}\" alt=\"{}\" loading=\"lazy\"></a>\n<figcaption>{}",
            esc(&f.id),
            esc(&f.caption),
            esc(&f.caption)
        );
        for other in &f.others {
            let _ = write!(
                h,
                " <a href=\"{FIGURES_DIR}/{}\">[{}]</a>",
                href(other),
                esc(other.rsplit('.').next().unwrap_or(""))
            );
        }
        h.push_str("</figcaption>\n</figure>\n");
    }

    for (path, id, title) in
        [(&jumps, "jumps", "Jumps"), (&folds, "folds", "Folds (harmonic balance)"), (&table2, "table2", "Table 2")]
    {
        if path.is_file() {
            let file = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            let _ = writeln!(
                h,
                "<h2 id=\"{id}\">{title}</h2>\n<p>From <a href=\"{}\">{}</a>.</p>",
                href(&file),
                esc(&file)
            );
            csv_table(&mut h, path)?;
        }
    }

    flagged_section(&mut h, &points);
    h.push_str("</body>\n</html>\n");
    Ok(h)
}

/// One figure on the page: its PNG, its other formats (SVG), anchor and caption.
struct PageFigure {
    png: String,
    others: Vec<String>,
    id: String,
    caption: String,
}

/// Every figure file in `dir/figures/`, grouped by stem: the ones in `drawn` first in
/// drawing order with their captions, then any others (drawn by an earlier `plot`) by name.
fn figure_list(dir: &Path, drawn: &Drawn) -> Result<Vec<PageFigure>, PlotError> {
    let fig_dir = dir.join(FIGURES_DIR);
    let mut files: Vec<String> = match std::fs::read_dir(&fig_dir) {
        Ok(rd) => rd
            .filter_map(|e| e.ok())
            .filter(|e| e.file_type().map(|t| t.is_file()).unwrap_or(false))
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| (n.ends_with(".png") || n.ends_with(".svg")) && !n.starts_with('.'))
            .collect(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(source) => return Err(PlotError::Io { file: fig_dir, source }),
    };
    files.sort();
    let stem = |n: &str| n.rsplit_once('.').map_or(n.to_string(), |(s, _)| s.to_string());
    let captions: BTreeMap<String, &str> = drawn
        .figures
        .iter()
        .filter_map(|(p, c)| p.file_name().map(|n| (stem(&n.to_string_lossy()), c.as_str())))
        .collect();
    let order: Vec<String> =
        drawn.figures.iter().filter_map(|(p, _)| p.file_name().map(|n| stem(&n.to_string_lossy()))).collect();
    let mut stems: Vec<String> = files.iter().map(|f| stem(f)).collect();
    stems.dedup();
    stems.sort_by_key(|s| (order.iter().position(|o| o == s).unwrap_or(usize::MAX), s.clone()));
    Ok(stems
        .into_iter()
        .map(|s| {
            let mine: Vec<&String> = files.iter().filter(|f| stem(f) == s).collect();
            let png =
                mine.iter().find(|f| f.ends_with(".png")).or(mine.first()).map(|f| f.to_string()).unwrap_or_default();
            let others = mine.iter().filter(|f| **f != &png).map(|f| f.to_string()).collect();
            let caption =
                captions.get(&s).map_or_else(|| format!("{s} (drawn by an earlier `plot`)"), |c| c.to_string());
            PageFigure { png, others, id: format!("fig-{s}"), caption }
        })
        .collect())
}

/// Appends `path` (a CSV file) as an HTML table, at most [`MAX_TABLE_ROWS`] rows.
fn csv_table(h: &mut String, path: &Path) -> Result<(), PlotError> {
    let t = Table::read(path)?;
    h.push_str("<table>\n<tr>");
    for c in t.header() {
        let _ = write!(h, "<th>{}</th>", esc(c));
    }
    h.push_str("</tr>\n");
    for (_, rec) in t.rows.iter().take(MAX_TABLE_ROWS) {
        h.push_str("<tr>");
        for f in rec.iter() {
            let _ = write!(h, "<td>{}</td>", esc(f));
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</table>\n");
    if t.rows.len() > MAX_TABLE_ROWS {
        let _ = writeln!(h, "<p>… and {} more rows.</p>", t.rows.len() - MAX_TABLE_ROWS);
    }
    Ok(())
}

/// The verdict summary: rows per verdict and motion class (docs/model.md §8).
fn verdict_section(h: &mut String, points: &[super::data::PointRow]) {
    let mut counts: BTreeMap<(Verdict, &str), usize> = BTreeMap::new();
    let mut classes: Vec<&str> = Vec::new();
    for r in points {
        let Some((v, _)) = &r.verdict else { continue };
        let class = if r.ok { r.motion.as_str() } else { "failed" };
        *counts.entry((*v, class)).or_default() += 1;
        if !classes.contains(&class) {
            classes.push(class);
        }
    }
    classes.sort_by_key(|c| super::style::motion_rank(c));
    let _ = writeln!(
        h,
        "<h2 id=\"verdicts\">Verdicts</h2>\n<p>What the run concludes at each point: <em>regular</em> (settled, with \
         its motion class, or λ1 &lt; 0 resolved), <em>chaotic</em> (λ1 &gt; 0 resolved), <em>uncertified</em> \
         (the reason is in the flagged points) or <em>failed</em>; rows by verdict and motion class.</p>\n<table>"
    );
    h.push_str("<tr><th>verdict</th>");
    for c in &classes {
        let _ = write!(h, "<th>{}</th>", esc(c));
    }
    h.push_str("<th>all</th></tr>\n");
    for v in Verdict::ALL {
        let total: usize = classes.iter().map(|c| counts.get(&(v, *c)).copied().unwrap_or(0)).sum();
        if total == 0 {
            continue;
        }
        let _ = write!(h, "<tr><th>{v}</th>");
        for c in &classes {
            match counts.get(&(v, *c)) {
                Some(n) => {
                    let _ = write!(h, "<td>{n}</td>");
                }
                None => h.push_str("<td></td>"),
            }
        }
        let _ = writeln!(h, "<td>{total} ({:.1} %)</td></tr>", 100.0 * total as f64 / points.len() as f64);
    }
    h.push_str("</table>\n");
}

/// The points that need a second look, one table per reason (at most [`MAX_FLAGGED_ROWS`]
/// rows each): without a verdict column (older files) by status and `settled`.
fn flagged_section(h: &mut String, points: &[super::data::PointRow]) {
    h.push_str("<h2 id=\"flagged\">Flagged points</h2>\n");
    let mut groups: BTreeMap<(u8, String), Vec<&super::data::PointRow>> = BTreeMap::new();
    for r in points {
        let mut add = |rank: u8, why: String| groups.entry((rank, why)).or_default().push(r);
        match &r.verdict {
            Some((v, reason)) if crate::verdict::needs_attention(*v, reason) => {
                let text = crate::verdict::describe(reason).unwrap_or("");
                let rank = match v {
                    Verdict::Uncertified => 0,
                    Verdict::Regular | Verdict::Chaotic => 1,
                    Verdict::Failed => 2,
                };
                add(rank, format!("{v}: {reason} — {text}"));
            }
            Some(_) => {}
            None if !r.ok => add(0, "failed (nan/diverged)".into()),
            None if r.motion == "unsettled" || r.settled == Some(false) => {
                add(1, "unsettled (steady state not detected)".into())
            }
            None => {}
        }
        if r.validity_exceeded {
            add(u8::MAX, "invalid contact (validity range exceeded)".into());
        }
    }
    if groups.is_empty() {
        h.push_str("<p>None: every point has a verdict, settled and stayed within its law's validity range.</p>\n");
        return;
    }
    let flagged: std::collections::BTreeSet<&str> = groups.values().flatten().map(|r| r.point_id.as_str()).collect();
    let _ = writeln!(
        h,
        "<p class=\"flag\">{} of {} rows flagged, by reason (a row may have more than one).</p>",
        flagged.len(),
        points.len()
    );
    for ((_, why), rows) in &groups {
        let _ = writeln!(h, "<h3>{} ({} rows)</h3>", esc(why), rows.len());
        h.push_str("<table>\n<tr><th>point_id</th><th>law</th><th>direction</th>");
        for a in AXES.iter() {
            let _ = write!(h, "<th>{}</th>", esc(a.column));
        }
        h.push_str("<th>motion</th><th>λ1 [1/s]</th></tr>\n");
        for r in rows.iter().take(MAX_FLAGGED_ROWS) {
            let _ = write!(
                h,
                "<tr><td>{}</td><td>{}</td><td>{}</td>",
                esc(&r.point_id),
                esc(&law_name(&r.law)),
                esc(direction_words(&r.direction))
            );
            for v in r.p {
                let _ = write!(h, "<td>{}</td>", fmt_num(v));
            }
            let lyap = match (r.lyap1, r.lyap1_stderr) {
                (Some(l), Some(e)) => format!("{} ± {}", fmt_num(l), fmt_num(e)),
                (Some(l), None) => fmt_num(l),
                _ => String::new(),
            };
            let motion = if r.ok { r.motion.as_str() } else { "failed" };
            let _ = writeln!(h, "<td>{}</td><td>{}</td></tr>", esc(motion), esc(&lyap));
        }
        h.push_str("</table>\n");
        if rows.len() > MAX_FLAGGED_ROWS {
            let _ = writeln!(h, "<p>… and {} more (see {POINTS_CSV}).</p>", rows.len() - MAX_FLAGGED_ROWS);
        }
    }
}
