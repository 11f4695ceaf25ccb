//! The house has no circle of imports: the library's top-level modules
//! form a directed acyclic graph, so do the modules inside `identify/`, and
//! no stage file inside `identify/` imports from `identify/mod.rs` (the
//! dispatcher) — stages import each other by their own paths
//! (`super::params::Checked`), never back up through the entry points.
//!
//! The graph is read from the sources: every `use` declaration and every
//! `crate::…` or `super::…` path in code (comments, strings and test
//! modules left out), each resolved to the longest module path that exists.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

type Graph = BTreeMap<String, BTreeSet<String>>;

/// Every module of the library: its path (`identify::periodic::basis`) → file.
fn modules(root: &Path) -> BTreeMap<String, std::path::PathBuf> {
    let mut out = BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                if path.file_name().is_some_and(|n| n != "bin") {
                    stack.push(path);
                }
                continue;
            }
            if path.extension().is_none_or(|e| e != "rs") {
                continue;
            }
            let rel = path.strip_prefix(root).unwrap().with_extension("");
            let mut parts: Vec<String> = rel.iter().map(|s| s.to_string_lossy().into_owned()).collect();
            if matches!(parts.last().map(String::as_str), Some("mod" | "lib")) {
                parts.pop();
            }
            out.insert(parts.join("::"), path);
        }
    }
    out
}

/// The source without comments, string contents and the trailing test module.
fn code(src: &str) -> String {
    let src = match src.find("#[cfg(test)]\nmod tests").or_else(|| src.find("#[cfg(all(test")) {
        Some(i) => &src[..i],
        None => src,
    };
    let mut out = String::with_capacity(src.len());
    let mut chars = src.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '/' if chars.peek() == Some(&'/') => {
                for d in chars.by_ref() {
                    if d == '\n' {
                        out.push('\n');
                        break;
                    }
                }
            }
            '"' => {
                out.push('"');
                while let Some(d) = chars.next() {
                    if d == '\\' {
                        chars.next();
                    } else if d == '"' {
                        break;
                    }
                }
                out.push('"');
            }
            _ => out.push(c),
        }
    }
    out
}

/// The paths a `use` tree names: `a::{b, c::{d}}` → a::b, a::c::d.
fn expand(prefix: &[String], tree: &str, out: &mut Vec<Vec<String>>) {
    let tree = tree.trim();
    if let Some(open) = tree.find('{') {
        let head: Vec<String> = tree[..open].split("::").map(str::trim).filter(|s| !s.is_empty()).map(String::from).collect();
        let inner = &tree[open + 1..tree.rfind('}').unwrap()];
        let mut pre = prefix.to_vec();
        pre.extend(head);
        let (mut depth, mut cur) = (0, String::new());
        for ch in inner.chars() {
            match ch {
                '{' => depth += 1,
                '}' => depth -= 1,
                _ => {}
            }
            if ch == ',' && depth == 0 {
                expand(&pre, &cur, out);
                cur.clear();
            } else {
                cur.push(ch);
            }
        }
        if !cur.trim().is_empty() {
            expand(&pre, &cur, out);
        }
        return;
    }
    let name = tree.split(" as ").next().unwrap();
    let mut p = prefix.to_vec();
    p.extend(name.split("::").map(str::trim).filter(|s| !s.is_empty()).map(String::from));
    out.push(p);
}

fn is_ident(c: char) -> bool {
    c.is_alphanumeric() || c == '_'
}

/// The module graph: module → the modules it imports from.
fn graph(root: &Path) -> Graph {
    let mods = modules(root);
    let lib = std::fs::read_to_string(root.join("lib.rs")).unwrap();
    // Names the crate root re-exports (`pub use model::LpvModel`) → their module.
    let mut reexports = BTreeMap::new();
    for line in lib.lines().filter(|l| l.starts_with("pub use ")) {
        let tree = line.trim_start_matches("pub use ").trim_end_matches(';');
        let mut paths = Vec::new();
        expand(&[], tree, &mut paths);
        for p in paths.iter().filter(|p| p.len() > 1) {
            reexports.insert(p.last().unwrap().clone(), p[0].clone());
        }
    }
    let resolve =
        |parts: &[String]| -> Option<String> { (0..=parts.len()).rev().map(|k| parts[..k].join("::")).find(|c| mods.contains_key(c)) };
    let mut g = Graph::new();
    for (name, file) in &mods {
        let src = code(&std::fs::read_to_string(file).unwrap());
        let base: Vec<String> = if name.is_empty() { vec![] } else { name.split("::").map(String::from).collect() };
        let modfile = file.ends_with("mod.rs") || file.ends_with("lib.rs");
        let mut paths = Vec::new();
        let mut rest = src.as_str();
        while let Some(i) = rest.find("use ") {
            let before = rest[..i].chars().last();
            rest = &rest[i + 4..];
            if before.is_some_and(is_ident) {
                continue;
            }
            let end = rest.find(';').unwrap_or(rest.len());
            expand(&[], &rest[..end], &mut paths);
        }
        for head in ["crate::", "super::"] {
            let mut rest = src.as_str();
            while let Some(i) = rest.find(head) {
                let before = rest[..i].chars().last();
                let tail = &rest[i..];
                let end = tail.find(|c: char| !(is_ident(c) || c == ':')).unwrap_or(tail.len());
                if !before.is_some_and(is_ident) {
                    paths.push(tail[..end].split("::").filter(|s| !s.is_empty()).map(String::from).collect());
                }
                rest = &rest[i + head.len()..];
            }
        }
        let entry = g.entry(name.clone()).or_default();
        for p in paths {
            let (cur, segs): (Vec<String>, &[String]) = match p.first().map(String::as_str) {
                Some("crate") => (vec![], &p[1..]),
                Some("super") => {
                    let mut cur = base[..base.len().saturating_sub(1)].to_vec();
                    let mut segs = &p[1..];
                    while segs.first().is_some_and(|s| s == "super") {
                        cur.pop();
                        segs = &segs[1..];
                    }
                    (cur, segs)
                }
                Some("self") => (base.clone(), &p[1..]),
                Some(first) if modfile && mods.contains_key(&[base.clone(), vec![first.to_string()]].concat().join("::")) => {
                    (base.clone(), &p[..])
                }
                _ => continue,
            };
            let full = [cur, segs.to_vec()].concat();
            let target = match resolve(&full) {
                Some(t) if t.is_empty() => segs.first().and_then(|s| reexports.get(s)).cloned(),
                other => other,
            };
            if let Some(t) = target.filter(|t| t != name && !t.is_empty()) {
                entry.insert(t);
            }
        }
    }
    g
}

/// A circle of the graph, if there is one.
fn circle(g: &Graph) -> Option<Vec<String>> {
    fn visit(u: &str, g: &Graph, state: &mut BTreeMap<String, u8>, stack: &mut Vec<String>) -> Option<Vec<String>> {
        state.insert(u.to_string(), 1);
        stack.push(u.to_string());
        for v in g.get(u).into_iter().flatten() {
            match state.get(v) {
                Some(1) => {
                    let i = stack.iter().position(|s| s == v).unwrap();
                    let mut c = stack[i..].to_vec();
                    c.push(v.clone());
                    return Some(c);
                }
                None => {
                    if let Some(c) = visit(v, g, state, stack) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(u.to_string(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for u in g.keys() {
        if !state.contains_key(u) {
            if let Some(c) = visit(u, g, &mut state, &mut Vec::new()) {
                return Some(c);
            }
        }
    }
    None
}

fn src() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

#[test]
fn top_level_modules_have_no_circle() {
    let g = graph(&src());
    let mut top = Graph::new();
    for (m, targets) in &g {
        let a = m.split("::").next().unwrap_or("");
        for t in targets {
            let b = t.split("::").next().unwrap_or("");
            if !a.is_empty() && a != b {
                top.entry(a.to_string()).or_default().insert(b.to_string());
            }
        }
    }
    // The reader must see the edges that exist, or the test proves nothing.
    assert!(top["identify"].contains("kernel") && top["study"].contains("identify"), "{top:?}");
    assert_eq!(circle(&top), None, "{top:?}");
}

#[test]
fn identify_has_no_circle_and_no_stage_imports_the_dispatcher() {
    let g = graph(&src());
    let inner: Graph = g
        .iter()
        .filter(|(m, _)| m.starts_with("identify"))
        .map(|(m, t)| (m.clone(), t.iter().filter(|t| t.starts_with("identify")).cloned().collect()))
        .collect();
    assert!(inner["identify"].contains("identify::params") && inner["identify::plan"].contains("identify::params"), "{inner:?}");
    assert_eq!(circle(&inner), None, "{inner:?}");
    let back: Vec<&String> = inner.iter().filter(|(m, t)| *m != "identify" && t.contains("identify")).map(|(m, _)| m).collect();
    assert!(back.is_empty(), "stage files importing from identify/mod.rs: {back:?}");
}

/// The reader finds a circle where there is one (a check that cannot fail
/// would prove nothing).
#[test]
fn a_circle_is_found() {
    let mut g = Graph::new();
    g.entry("a".into()).or_default().insert("b".into());
    g.entry("b".into()).or_default().insert("c".into());
    assert_eq!(circle(&g), None);
    g.entry("c".into()).or_default().insert("a".into());
    assert_eq!(circle(&g), Some(vec!["a".into(), "b".into(), "c".into(), "a".into()]));
}
