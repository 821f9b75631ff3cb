//! The module stack of `ARCHITECTURE.md`, checked against the imports of `src/`: every
//! `crate::`, `super::` and child-module path of every library file (tests aside) is read, and
//! the test fails on an import from a lower layer to a higher one, on any cycle between files,
//! and on a module the document does not place. The checker is itself tested on planted
//! violations, so a broken parser cannot pass by finding nothing.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// One source file: its module path (`engine::cpu`, `engine` for `engine/mod.rs`) and text.
struct Source {
    module: String,
    is_dir_root: bool,
    text: String,
}

/// An import from one file's module to another's; `facade` marks a directory root's `pub use`
/// of its own child (a re-export, not a dependency of the root's code).
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
struct Edge {
    from: String,
    to: String,
    facade: bool,
}

fn sources(root: &Path) -> Vec<Source> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else if path.extension().is_some_and(|e| e == "rs") {
                let rel = path.strip_prefix(root).unwrap().with_extension("");
                let mut parts: Vec<String> = rel.iter().map(|p| p.to_string_lossy().into_owned()).collect();
                let is_dir_root = parts.last().is_some_and(|p| p == "mod");
                if is_dir_root {
                    parts.pop();
                }
                out.push(Source {
                    module: parts.join("::"),
                    is_dir_root,
                    text: std::fs::read_to_string(&path).unwrap(),
                });
            }
        }
    }
    out.sort_by(|a, b| a.module.cmp(&b.module));
    out
}

/// `text` with comments, string and char literals blanked out (their newlines kept).
fn code_only(text: &str) -> String {
    let b: Vec<char> = text.chars().collect();
    let mut out = String::with_capacity(text.len());
    let mut i = 0;
    let blank = |out: &mut String, c: char| out.push(if c == '\n' { '\n' } else { ' ' });
    while i < b.len() {
        let c = b[i];
        let next = b.get(i + 1).copied();
        if c == '/' && next == Some('/') {
            while i < b.len() && b[i] != '\n' {
                i += 1;
            }
        } else if c == '/' && next == Some('*') {
            let mut depth = 0;
            while i < b.len() {
                if b[i] == '/' && b.get(i + 1) == Some(&'*') {
                    depth += 1;
                    i += 2;
                } else if b[i] == '*' && b.get(i + 1) == Some(&'/') {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    blank(&mut out, b[i]);
                    i += 1;
                }
            }
        } else if c == 'r' && (next == Some('"') || next == Some('#')) && !is_ident(b.get(i.wrapping_sub(1)).copied()) {
            // A raw string r"…", r#"…"#: ends at a quote followed by as many hashes.
            let mut j = i + 1;
            let mut hashes = 0;
            while b.get(j) == Some(&'#') {
                hashes += 1;
                j += 1;
            }
            if b.get(j) != Some(&'"') {
                out.push(c);
                i += 1;
                continue;
            }
            j += 1;
            loop {
                if j >= b.len() {
                    break;
                }
                if b[j] == '"' && (0..hashes).all(|k| b.get(j + 1 + k) == Some(&'#')) {
                    j += 1 + hashes;
                    break;
                }
                blank(&mut out, b[j]);
                j += 1;
            }
            out.push_str("\"\"");
            i = j;
        } else if c == '"' {
            i += 1;
            while i < b.len() && b[i] != '"' {
                if b[i] == '\\' {
                    i += 1;
                }
                if i < b.len() {
                    blank(&mut out, b[i]);
                }
                i += 1;
            }
            out.push_str("\"\"");
            i += 1;
        } else if c == '\'' {
            // A char literal ('x', '\n', '\u{..}') or a lifetime ('a): only the former is skipped.
            if next == Some('\\') {
                i += 2;
                while i < b.len() && b[i] != '\'' {
                    i += 1;
                }
                i += 1;
                out.push_str("' '");
            } else if b.get(i + 2) == Some(&'\'') {
                i += 3;
                out.push_str("' '");
            } else {
                out.push(c);
                i += 1;
            }
        } else {
            out.push(c);
            i += 1;
        }
    }
    out
}

fn is_ident(c: Option<char>) -> bool {
    c.is_some_and(|c| c.is_alphanumeric() || c == '_')
}

/// `code` without its `#[cfg(test)]` items, and the names of the child modules it declares
/// under `#[cfg(test)]` with `mod name;` (test-only files).
fn without_tests(code: &str) -> (String, Vec<String>) {
    let mut out = String::new();
    let mut test_mods = Vec::new();
    let mut rest = code;
    while let Some(at) = rest.find("#[cfg(test)]") {
        out.push_str(&rest[..at]);
        let item = &rest[at + "#[cfg(test)]".len()..];
        let brace = item.find('{');
        let semi = item.find(';');
        let end = match (brace, semi) {
            (Some(b), Some(s)) if s < b => {
                let decl = item[..s].trim();
                if let Some(name) = decl.strip_prefix("mod ").or_else(|| decl.strip_prefix("pub mod ")) {
                    test_mods.push(name.trim().to_string());
                }
                s + 1
            }
            (Some(b), _) => {
                let mut depth = 0;
                let mut end = item.len();
                for (k, ch) in item[b..].char_indices() {
                    match ch {
                        '{' => depth += 1,
                        '}' => {
                            depth -= 1;
                            if depth == 0 {
                                end = b + k + 1;
                                break;
                            }
                        }
                        _ => {}
                    }
                }
                end
            }
            (None, Some(s)) => s + 1,
            (None, None) => item.len(),
        };
        rest = &item[end..];
    }
    out.push_str(rest);
    (out, test_mods)
}

/// The paths a `use` tree names, each as its segments (`a::{b, c::d as e}` gives `a::b`,
/// `a::c::d`; `a::{self}` gives `a`).
fn use_paths(tree: &str) -> Vec<Vec<String>> {
    fn walk(tree: &str, prefix: &[String], out: &mut Vec<Vec<String>>) {
        let tree = tree.trim();
        if tree.is_empty() {
            return;
        }
        if let Some(open) = tree.find('{') {
            let head: Vec<String> = segments(&tree[..open]);
            let inner = &tree[open + 1..tree.rfind('}').unwrap_or(tree.len())];
            let mut base = prefix.to_vec();
            base.extend(head);
            for part in split_top(inner) {
                walk(part, &base, out);
            }
        } else {
            let mut path = prefix.to_vec();
            let tree = tree.split(" as ").next().unwrap();
            for s in segments(tree) {
                if s != "self" || path.is_empty() {
                    path.push(s);
                }
            }
            out.push(path);
        }
    }
    fn segments(s: &str) -> Vec<String> {
        s.split("::").map(str::trim).filter(|s| !s.is_empty() && *s != "*").map(String::from).collect()
    }
    fn split_top(s: &str) -> Vec<&str> {
        let (mut depth, mut start, mut parts) = (0, 0, Vec::new());
        for (k, ch) in s.char_indices() {
            match ch {
                '{' => depth += 1,
                '}' => depth -= 1,
                ',' if depth == 0 => {
                    parts.push(&s[start..k]);
                    start = k + 1;
                }
                _ => {}
            }
        }
        parts.push(&s[start..]);
        parts
    }
    let mut out = Vec::new();
    walk(tree, &[], &mut out);
    out
}

/// The module a path from `at` names: `crate::`, `super::` and `self::` resolved, a first
/// segment that is a child of `at` taken as one (2018 paths), and the longest prefix that is a
/// known module kept. `None` for paths outside the crate (`std::`, `anyhow::`, locals).
fn resolve(path: &[String], at: &[String], modules: &BTreeSet<String>) -> Option<String> {
    let mut abs: Vec<String> = Vec::new();
    let mut rest = path;
    match path.first().map(String::as_str) {
        Some("crate") => rest = &path[1..],
        Some("self") => {
            abs = at.to_vec();
            rest = &path[1..];
        }
        Some("super") => {
            abs = at.to_vec();
            while rest.first().is_some_and(|s| s == "super") {
                abs.pop();
                rest = &rest[1..];
            }
        }
        Some(first) => {
            let mut child = at.to_vec();
            child.push(first.to_string());
            if !modules.contains(&child.join("::")) {
                return None;
            }
            abs = at.to_vec();
        }
        None => return None,
    }
    abs.extend(rest.iter().cloned());
    (1..=abs.len()).rev().map(|k| abs[..k].join("::")).find(|m| modules.contains(m))
}

/// Every import edge between the files of `srcs`, test-only files and items left out.
fn edges(srcs: &[Source]) -> Vec<Edge> {
    let mut test_only: BTreeSet<String> = BTreeSet::new();
    let mut cleaned = Vec::new();
    for s in srcs {
        let (code, test_mods) = without_tests(&code_only(&s.text));
        let parent = if s.is_dir_root {
            s.module.clone()
        } else {
            s.module.rsplit_once("::").map_or(String::new(), |p| p.0.into())
        };
        for m in test_mods {
            test_only.insert(if parent.is_empty() { m } else { format!("{parent}::{m}") });
        }
        cleaned.push((s, code));
    }
    let modules: BTreeSet<String> = srcs.iter().map(|s| s.module.clone()).collect();
    let mut out = BTreeSet::new();
    for (s, code) in cleaned {
        if test_only.contains(&s.module) || is_binary(&s.module) {
            continue;
        }
        // Paths resolve from the module the file is: `self` is it, `super` its parent.
        let at: Vec<String> = s.module.split("::").map(String::from).collect();
        let add = |path: &[String], facade_ok: bool, out: &mut BTreeSet<Edge>| {
            if let Some(to) = resolve(path, &at, &modules) {
                if to != s.module {
                    let facade = facade_ok && s.is_dir_root && to.starts_with(&format!("{}::", s.module));
                    out.insert(Edge { from: s.module.clone(), to, facade });
                }
            }
        };
        // `use` declarations, with `pub use` of a child in a directory root marked facade.
        // Each is then blanked, so that the scan of inline paths below does not see it again.
        let mut inline = String::with_capacity(code.len());
        let mut rest = code.as_str();
        while let Some(k) = find_word(rest, "use") {
            let before = rest[..k].trim_end();
            let public = before.ends_with("pub") || before.ends_with(')') && before.contains("pub(");
            let end = rest[k..].find(';').map_or(rest.len(), |e| k + e);
            for path in use_paths(&rest[k + 3..end]) {
                add(&path, public, &mut out);
            }
            inline.push_str(&rest[..k]);
            inline.extend(rest[k..end].chars().map(|c| if c == '\n' { '\n' } else { ' ' }));
            rest = &rest[end..];
        }
        inline.push_str(rest);
        // Paths written inline: `crate::a::b`, `super::x`, `child::f()`.
        let chars: Vec<char> = inline.chars().collect();
        let mut i = 0;
        while i < chars.len() {
            if (chars[i].is_alphabetic() || chars[i] == '_') && !is_ident(i.checked_sub(1).map(|j| chars[j])) {
                let start = i;
                let mut segs = Vec::new();
                loop {
                    let s0 = i;
                    while i < chars.len() && is_ident(Some(chars[i])) {
                        i += 1;
                    }
                    segs.push(chars[s0..i].iter().collect::<String>());
                    if chars.get(i) == Some(&':')
                        && chars.get(i + 1) == Some(&':')
                        && is_ident(chars.get(i + 2).copied())
                    {
                        i += 2;
                    } else {
                        break;
                    }
                }
                let preceded_by_path = start >= 2 && chars[start - 1] == ':' && chars[start - 2] == ':';
                if segs.len() > 1 && !preceded_by_path {
                    add(&segs, false, &mut out);
                }
            } else {
                i += 1;
            }
        }
    }
    out.into_iter().collect()
}

/// Whether `module` is the crate root or the binary (`main.rs` and its `cli/`): they stand on
/// top of the stack and import the library as `sweep_gpu::`.
fn is_binary(module: &str) -> bool {
    module == "lib" || module == "main" || module == "cli" || module.starts_with("cli::")
}

/// The index of the first whole word `word` in `s` that starts a statement-like position.
fn find_word(s: &str, word: &str) -> Option<usize> {
    let b = s.as_bytes();
    let mut from = 0;
    while let Some(k) = s[from..].find(word).map(|k| from + k) {
        let before_ok = k == 0 || !is_ident(s[..k].chars().next_back());
        let after_ok = b.get(k + word.len()).is_some_and(|c| c.is_ascii_whitespace());
        if before_ok && after_ok {
            return Some(k);
        }
        from = k + word.len();
    }
    None
}

/// The layers of `ARCHITECTURE.md`: each top-level module's layer number and the modules its
/// row says it may import.
fn layers(doc: &str) -> BTreeMap<String, (u32, BTreeSet<String>)> {
    let mut out = BTreeMap::new();
    for line in doc.lines() {
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        if cells.len() < 5 {
            continue;
        }
        let Ok(layer) = cells[1].parse::<u32>() else { continue };
        let module = cells[2].trim_matches('`').to_string();
        let imports = cells[4]
            .split(',')
            .map(|s| s.trim().trim_matches('`').to_string())
            .filter(|s| !s.is_empty() && s != "—")
            .collect();
        out.insert(module, (layer, imports));
    }
    out
}

/// Everything wrong with `edges` under `stack`: modules it does not place, upward or
/// undeclared imports, and cycles between files.
fn violations(
    modules: &BTreeSet<String>,
    edges: &[Edge],
    stack: &BTreeMap<String, (u32, BTreeSet<String>)>,
) -> Vec<String> {
    let top = |m: &str| m.split("::").next().unwrap().to_string();
    let mut bad = Vec::new();
    let tops: BTreeSet<String> = modules.iter().filter(|m| !is_binary(m)).map(|m| top(m)).collect();
    for m in &tops {
        if !stack.contains_key(m) {
            bad.push(format!("module `{m}` has no row in ARCHITECTURE.md"));
        }
    }
    for m in stack.keys() {
        if !tops.contains(m) {
            bad.push(format!("ARCHITECTURE.md places `{m}`, which src/ does not have"));
        }
    }
    for (m, (layer, allowed)) in stack {
        for a in allowed {
            match stack.get(a) {
                Some((l, _)) if l <= layer => {}
                Some((l, _)) => {
                    bad.push(format!("ARCHITECTURE.md lets `{m}` (layer {layer}) import `{a}` (layer {l}), above it"))
                }
                None => bad.push(format!("ARCHITECTURE.md lets `{m}` import `{a}`, which it does not place")),
            }
        }
    }
    for e in edges {
        let (a, b) = (top(&e.from), top(&e.to));
        if a == b {
            continue;
        }
        let (Some((la, allowed)), Some((lb, _))) = (stack.get(&a), stack.get(&b)) else { continue };
        if lb > la {
            bad.push(format!("upward import: `{}` (layer {la}) imports `{}` (layer {lb})", e.from, e.to));
        } else if !allowed.contains(&b) {
            bad.push(format!("`{}` imports `{}`, which ARCHITECTURE.md does not list for `{a}`", e.from, e.to));
        }
    }
    // The rows stay exact: an import a row lists but the module no longer makes is stale.
    let mut used: BTreeSet<(String, String)> = BTreeSet::new();
    for e in edges {
        used.insert((top(&e.from), top(&e.to)));
    }
    for (m, (_, allowed)) in stack {
        for a in allowed {
            if tops.contains(m) && !used.contains(&(m.clone(), a.clone())) {
                bad.push(format!("ARCHITECTURE.md lists `{a}` for `{m}`, which does not import it"));
            }
        }
    }
    // Cycles between files (a directory root's re-exports of its children aside).
    let mut next: BTreeMap<&str, Vec<&str>> = BTreeMap::new();
    for e in edges.iter().filter(|e| !e.facade) {
        next.entry(&e.from).or_default().push(&e.to);
    }
    let mut state: BTreeMap<&str, u8> = BTreeMap::new();
    fn visit<'a>(
        v: &'a str,
        next: &BTreeMap<&'a str, Vec<&'a str>>,
        state: &mut BTreeMap<&'a str, u8>,
        path: &mut Vec<&'a str>,
        bad: &mut Vec<String>,
    ) {
        state.insert(v, 1);
        path.push(v);
        for &w in next.get(v).into_iter().flatten() {
            match state.get(w) {
                None => visit(w, next, state, path, bad),
                Some(1) => {
                    let from = path.iter().position(|&p| p == w).unwrap();
                    bad.push(format!("import cycle: {} -> {w}", path[from..].join(" -> ")));
                }
                _ => {}
            }
        }
        path.pop();
        state.insert(v, 2);
    }
    for m in modules {
        if !state.contains_key(m.as_str()) {
            visit(m, &next, &mut state, &mut Vec::new(), &mut bad);
        }
    }
    bad
}

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn src_follows_the_stack_of_architecture_md() {
    let srcs = sources(&repo().join("src"));
    let modules: BTreeSet<String> = srcs.iter().map(|s| s.module.clone()).collect();
    let edges = edges(&srcs);
    assert!(edges.len() > 100, "the parser finds the crate's imports ({} found)", edges.len());
    if std::env::var_os("SWEEP_GPU_ARCH_DUMP").is_some() {
        // The whole import graph, one edge a line, for writing ARCHITECTURE.md's rows.
        for e in &edges {
            println!("{} -> {}{}", e.from, e.to, if e.facade { " (re-export)" } else { "" });
        }
    }
    let stack = layers(&std::fs::read_to_string(repo().join("ARCHITECTURE.md")).unwrap_or_default());
    let bad = violations(&modules, &edges, &stack);
    assert!(bad.is_empty(), "{} violation(s) of ARCHITECTURE.md:\n{}", bad.len(), bad.join("\n"));
}

#[test]
fn error_imports_nothing_of_the_crate() {
    let srcs = sources(&repo().join("src"));
    let from_error: Vec<Edge> = edges(&srcs).into_iter().filter(|e| e.from == "error").collect();
    assert!(from_error.is_empty(), "error.rs sits at the bottom, yet imports {from_error:?}");
}

/// The checker on a planted crate: an upward `use`, an inline upward path, a cycle between two
/// children of one directory, and a re-export that is not a cycle.
#[test]
fn the_checker_finds_planted_violations() {
    let src =
        |module: &str, is_dir_root: bool, text: &str| Source { module: module.into(), is_dir_root, text: text.into() };
    let doc = "| layer | module | owns | may import |\n|---|---|---|---|\n\
               | 0 | `error` | errors | — |\n| 1 | `engine` | backends | `error` |\n| 2 | `sweep` | runs | `engine`, `error` |\n";
    let stack = layers(doc);
    assert_eq!(stack["sweep"].0, 2);
    let clean = vec![
        src(
            "error",
            false,
            "//! Errors, with `crate::sweep` in a comment\npub struct E; const S: &str = \"crate::sweep::x\";",
        ),
        src("engine", true, "pub mod cpu;\npub mod plan;\npub use cpu::run;\nuse crate::error::E;"),
        src("engine::cpu", false, "use super::plan::Job;\npub fn run(j: Job) {}"),
        src("engine::plan", false, "pub struct Job;\n#[cfg(test)]\nmod tests { use crate::sweep::go; }"),
        src("sweep", false, "use crate::engine::{self, cpu::run};\npub fn go() { crate::error::E; }"),
    ];
    let modules = |s: &[Source]| s.iter().map(|s| s.module.clone()).collect::<BTreeSet<_>>();
    let ok = violations(&modules(&clean), &edges(&clean), &stack);
    assert!(ok.is_empty(), "{ok:?}");
    let e = edges(&clean);
    assert!(e.contains(&Edge { from: "sweep".into(), to: "engine::cpu".into(), facade: false }), "{e:?}");
    assert!(e.contains(&Edge { from: "engine".into(), to: "engine::cpu".into(), facade: true }), "{e:?}");

    let mut planted = clean;
    planted[0] = src("error", false, "use crate::sweep::go;\npub struct E;");
    planted[3] = src("engine::plan", false, "pub struct Job;\nfn f() { super::cpu::run(Job); crate::sweep::go(); }");
    let bad = violations(&modules(&planted), &edges(&planted), &stack);
    let has = |needle: &str| bad.iter().any(|b| b.contains(needle));
    assert!(has("upward import: `error` (layer 0) imports `sweep` (layer 2)"), "{bad:?}");
    assert!(has("upward import: `engine::plan` (layer 1) imports `sweep` (layer 2)"), "{bad:?}");
    assert!(has("import cycle") && has("engine::cpu -> engine::plan"), "{bad:?}");
    let unplaced = [src("table9", false, "use crate::error::E;")];
    assert!(violations(&modules(&unplaced), &edges(&unplaced), &stack)
        .iter()
        .any(|b| b.contains("`table9` has no row")));
}

/// The wheel shares `cargo test --workspace`'s compiled crates only while `python/Cargo.toml`
/// lists every root dev-dependency with the same requirement and features (see the comment
/// there): a dev-dependency added or changed at the root alone makes `.ci/run` compile the
/// whole dependency tree a second time.
#[test]
fn the_wheel_mirrors_the_root_dev_dependencies() {
    let table = |path: &str| -> toml::Table {
        std::fs::read_to_string(repo().join(path)).unwrap().parse().unwrap_or_else(|e| panic!("{path}: {e}"))
    };
    let root = table("Cargo.toml");
    let python = table("python/Cargo.toml");
    let dev = root["dev-dependencies"].as_table().expect("root [dev-dependencies]");
    let deps = python["dependencies"].as_table().expect("python [dependencies]");
    assert!(dev.len() >= 5, "the root's dev-dependencies are read ({})", dev.len());
    let mut bad = Vec::new();
    for (name, spec) in dev {
        match deps.get(name) {
            Some(s) if s == spec => {}
            Some(s) => bad.push(format!("{name}: root dev-dependency {spec}, python {s}")),
            None => bad.push(format!("{name}: a root dev-dependency missing from python/Cargo.toml")),
        }
    }
    assert!(bad.is_empty(), "python/Cargo.toml out of step with the root's dev-dependencies:\n{}", bad.join("\n"));
}
