//! The workspace's shape, read from its sources: no import circle between files, and no product
//! function over 100 lines. An import here is a `crate::…` or `super::…` path into another
//! module's file (a module's use of its parent's own items, `super::{…}` or `super::Type`, and
//! a parent's `mod` of its children are the tree, not imports). Tests (`#[cfg(test)]` on) and
//! comments are left out.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

const CRATES: [&str; 8] = [
    "model",
    "runtime",
    "executive",
    "plant",
    "observer",
    "controller",
    "bench",
    "link",
];

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Every `.rs` file under `dir`.
fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The product part of a file: up to its test module, without line comments.
fn product(text: &str) -> Vec<String> {
    text.lines()
        .take_while(|l| l.trim() != "#[cfg(test)]")
        .map(|l| match l.find("//") {
            Some(i) => l[..i].to_string(),
            None => l.to_string(),
        })
        .collect()
}

/// The module path of `file` in its crate's `src` (`a/b.rs` and `a/b/mod.rs` are `[a, b]`;
/// lib.rs and main.rs the root).
fn module_of(src: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src).unwrap().with_extension("");
    let mut m: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    if m.last().is_some_and(|x| x == "mod") || m == ["lib"] || m == ["main"] {
        m.pop();
    }
    m
}

/// The file of the longest prefix of `module` that has one.
fn file_of(src: &Path, module: &[String]) -> Option<PathBuf> {
    (1..=module.len()).rev().find_map(|n| {
        let p = module[..n].iter().fold(src.to_path_buf(), |p, m| p.join(m));
        [p.with_extension("rs"), p.join("mod.rs")]
            .into_iter()
            .find(|c| c.is_file())
    })
}

/// The lower-case path segments after `at` in `line` (`crate::a::b::Type` gives `[a, b]`).
fn segments(line: &str, at: usize) -> Vec<String> {
    let mut out = vec![];
    let mut rest = &line[at..];
    while let Some(r) = rest.strip_prefix("::") {
        let n = r
            .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
            .unwrap_or(r.len());
        let seg = &r[..n];
        if seg.is_empty() || !seg.starts_with(|c: char| c.is_ascii_lowercase()) {
            break;
        }
        out.push(seg.to_string());
        rest = &r[n..];
    }
    out
}

/// Which files each file of the crates whose sources are in `srcs` imports from.
fn imports(srcs: &[PathBuf]) -> BTreeMap<PathBuf, BTreeSet<PathBuf>> {
    let mut edges: BTreeMap<PathBuf, BTreeSet<PathBuf>> = BTreeMap::new();
    for src in srcs {
        let mut files = vec![];
        sources(src, &mut files);
        for file in files {
            let here = module_of(src, &file);
            let text = std::fs::read_to_string(&file).unwrap();
            for line in product(&text) {
                for (word, up) in [("crate", false), ("super", true)] {
                    for (at, _) in line.match_indices(word) {
                        let before = line[..at].chars().next_back();
                        if before.is_some_and(|c| c.is_ascii_alphanumeric() || c == '_') {
                            continue;
                        }
                        let mut seg = segments(&line, at + word.len());
                        let mut base = if up {
                            here[..here.len().saturating_sub(1)].to_vec()
                        } else {
                            vec![]
                        };
                        while seg.first().is_some_and(|s| s == "super") {
                            seg.remove(0);
                            base.pop();
                        }
                        if seg.is_empty() {
                            continue;
                        }
                        base.extend(seg);
                        if let Some(to) = file_of(src, &base)
                            && to != file
                        {
                            edges.entry(file.clone()).or_default().insert(to);
                        }
                    }
                }
            }
        }
    }
    edges
}

/// Every circle, one per file on it: its files in order from that file.
fn circles(edges: &BTreeMap<PathBuf, BTreeSet<PathBuf>>, base: &Path) -> Vec<String> {
    let mut out = vec![];
    for from in edges.keys() {
        let mut path = vec![from.clone()];
        if circle(edges, from, from, &mut path, &mut BTreeSet::new()) {
            let names: Vec<String> = path
                .iter()
                .map(|p| p.strip_prefix(base).unwrap().display().to_string())
                .collect();
            out.push(names.join(" -> "));
        }
    }
    out
}

/// A circle through `from`, if there is one: the files in order.
fn circle(
    edges: &BTreeMap<PathBuf, BTreeSet<PathBuf>>,
    from: &PathBuf,
    at: &PathBuf,
    path: &mut Vec<PathBuf>,
    seen: &mut BTreeSet<PathBuf>,
) -> bool {
    for next in edges.get(at).into_iter().flatten() {
        if next == from {
            return true;
        }
        if seen.insert(next.clone()) {
            path.push(next.clone());
            if circle(edges, from, next, path, seen) {
                return true;
            }
            path.pop();
        }
    }
    false
}

#[test]
fn no_file_imports_from_a_file_that_imports_from_it_again() {
    let srcs: Vec<PathBuf> = CRATES.iter().map(|c| root().join(c).join("src")).collect();
    let edges = imports(&srcs);
    assert!(
        edges.values().map(BTreeSet::len).sum::<usize>() > 50,
        "the reader found almost no imports: {edges:?}"
    );
    let found = circles(&edges, &root());
    assert!(found.is_empty(), "import circles:\n{}", found.join("\n"));
}

#[test]
fn the_reader_finds_a_circle_where_there_is_one() {
    // Two files of a made-up crate that import from each other, and a third outside it.
    let dir = std::env::temp_dir().join(format!("structure-{}", std::process::id()));
    let src = dir.join("src");
    std::fs::create_dir_all(src.join("a")).unwrap();
    std::fs::write(src.join("a/b.rs"), "use super::c::X;\n").unwrap();
    std::fs::write(src.join("a/c.rs"), "fn f() { crate::a::b::g() }\n").unwrap();
    std::fs::write(src.join("a.rs"), "pub mod b;\npub mod c;\npub struct T;\n").unwrap();
    std::fs::write(src.join("lib.rs"), "pub mod a;\n").unwrap();
    let found = circles(&imports(std::slice::from_ref(&src)), &dir);
    assert_eq!(
        found,
        ["src/a/b.rs -> src/a/c.rs", "src/a/c.rs -> src/a/b.rs"]
    );
    // b's import of its parent's own item, and the parent's of its children, are no circle.
    std::fs::write(src.join("a/c.rs"), "use super::T;\nfn f() {}\n").unwrap();
    assert!(circles(&imports(std::slice::from_ref(&src)), &dir).is_empty());
    let b = src.join("a/b.rs");
    assert_eq!(module_of(&src, &b), ["a", "b"]);
    assert_eq!(
        file_of(&src, &["a".into(), "c".into(), "X".into()]),
        Some(src.join("a/c.rs"))
    );
    assert_eq!(segments("use super::c::X;", 9), ["c"]);
    assert_eq!(segments("crate::a::b::g()", 5), ["a", "b", "g"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Every product function longer than `limit` lines: (lines, file, first line, name).
fn long_functions(limit: usize) -> Vec<(usize, String, usize, String)> {
    let mut out = vec![];
    for krate in CRATES {
        let src = root().join(krate).join("src");
        let mut files = vec![];
        sources(&src, &mut files);
        for file in files {
            let lines = product(&std::fs::read_to_string(&file).unwrap());
            for (i, l) in lines.iter().enumerate() {
                let t = l.trim_start();
                let t = t.strip_prefix("pub ").unwrap_or(t);
                let t = t.strip_prefix("pub(crate) ").unwrap_or(t);
                let t = t.strip_prefix("pub(super) ").unwrap_or(t);
                let t = t.strip_prefix("const ").unwrap_or(t);
                let Some(rest) = t.strip_prefix("fn ") else {
                    continue;
                };
                let name: String = rest
                    .chars()
                    .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                    .collect();
                let (mut depth, mut opened) = (0i64, false);
                for (j, m) in lines[i..].iter().enumerate() {
                    depth += m.matches('{').count() as i64 - m.matches('}').count() as i64;
                    opened |= m.contains('{');
                    if (opened && depth <= 0) || (!opened && m.trim_end().ends_with(';')) {
                        if j + 1 > limit {
                            let f = file.strip_prefix(root()).unwrap().display().to_string();
                            out.push((j + 1, f, i + 1, name.clone()));
                        }
                        break;
                    }
                }
            }
        }
    }
    out
}

#[test]
fn no_product_function_is_over_a_hundred_lines() {
    // The reader sees functions at all: some are longer than 40 lines.
    assert!(!long_functions(40).is_empty());
    let long = long_functions(100);
    assert!(long.is_empty(), "functions over 100 lines: {long:?}");
}
