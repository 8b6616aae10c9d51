//! The library's modules follow the frame pipeline, and each may only use the
//! stages before it (docs/design.md): scene ← accel ← shading ← cache ← render ←
//! preset ← study, report, bench ← app, with `rng`, `io` and the tests' `testing`
//! open to all. This reads every source file under `src/` and fails on any
//! `crate::` path into a later stage, tests included.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

use std::path::Path;

/// Position of each top-level module in the pipeline; modules of one rank may
/// use each other.
const STAGES: &[(&str, u32)] = &[
    ("rng", 0),
    ("io", 0),
    ("testing", 0),
    ("scene", 1),
    ("accel", 2),
    ("density", 2),
    ("shading", 3),
    ("cache", 4),
    ("render", 5),
    ("preset", 6),
    ("study", 7),
    ("report", 7),
    ("bench", 7),
    ("fuzz", 7),
    ("app", 8),
];

fn rank(module: &str) -> Option<u32> {
    STAGES.iter().find(|(m, _)| *m == module).map(|s| s.1)
}

/// The first segment of every `crate::…` path in `text`, `use crate::{a, b::c}`
/// groups included.
fn crate_paths(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(at) = rest.find("crate::") {
        let tail = &rest[at + "crate::".len()..];
        // A path like `furgather::crate::` cannot occur; an identifier ending in
        // `crate` (e.g. `my_crate::`) is not this crate.
        let before = rest[..at].chars().last();
        let is_path = before.is_none_or(|c| !(c.is_alphanumeric() || c == '_'));
        if is_path {
            if let Some(group) = tail.strip_prefix('{') {
                let mut depth = 1;
                let mut end = 0;
                for (i, c) in group.char_indices() {
                    match c {
                        '{' => depth += 1,
                        '}' => depth -= 1,
                        _ => {}
                    }
                    if depth == 0 {
                        end = i;
                        break;
                    }
                }
                let mut level = 0;
                let mut item = String::new();
                for c in group[..end].chars().chain(std::iter::once(',')) {
                    match c {
                        '{' => level += 1,
                        '}' => level -= 1,
                        ',' if level == 0 => {
                            let first = item.trim().split("::").next().unwrap_or("").trim();
                            if !first.is_empty() && first != "self" {
                                out.push(first.to_owned());
                            }
                            item.clear();
                            continue;
                        }
                        _ => {}
                    }
                    item.push(c);
                }
            } else {
                let name: String = tail
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                if !name.is_empty() {
                    out.push(name);
                }
            }
        }
        rest = tail;
    }
    out
}

/// Every use of a later stage: (file, module, the later module it names).
fn back_edges(files: &[(String, String, String)]) -> Vec<String> {
    let mut out = Vec::new();
    for (file, module, text) in files {
        let Some(own) = rank(module) else { continue };
        for used in crate_paths(text) {
            if let Some(r) = rank(&used) {
                if r > own {
                    out.push(format!(
                        "{file}: `{module}` uses crate::{used}, a later stage"
                    ));
                }
            }
        }
    }
    out.sort();
    out.dedup();
    out
}

fn sources(dir: &Path, root: &Path, out: &mut Vec<(String, String, String)>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            sources(&path, root, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            let rel = path.strip_prefix(root).unwrap();
            let module = rel
                .components()
                .next()
                .unwrap()
                .as_os_str()
                .to_string_lossy()
                .trim_end_matches(".rs")
                .to_owned();
            out.push((
                rel.display().to_string(),
                module,
                std::fs::read_to_string(&path).unwrap(),
            ));
        }
    }
}

#[test]
fn no_module_uses_a_later_pipeline_stage() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&root, &root, &mut files);
    // Every top-level module of the library is placed in the pipeline.
    for (file, module, _) in &files {
        let known = rank(module).is_some() || ["lib", "main", "cli"].contains(&module.as_str());
        assert!(known, "{file}: module `{module}` has no place in STAGES");
    }
    assert!(files.len() > 50, "read {} files", files.len());
    let edges = back_edges(&files);
    assert!(edges.is_empty(), "{}", edges.join("\n"));
}

#[test]
fn a_planted_back_edge_is_found() {
    let planted = |text: &str| back_edges(&[("scene/fur.rs".into(), "scene".into(), text.into())]);
    assert_eq!(
        planted("use crate::render::Image;"),
        vec!["scene/fur.rs: `scene` uses crate::render, a later stage"]
    );
    assert_eq!(
        planted("use crate::{rng::Rng, shading::{Look, Model}};").len(),
        1
    );
    assert_eq!(
        planted("let x = crate::cache::CacheLayout::default();").len(),
        1
    );
    // Earlier stages and utilities are fine; so is another crate's `crate`.
    assert!(planted("use crate::{rng::Rng, io};\nuse crate::scene::Fur;").is_empty());
    assert!(planted("my_crate::render::x()").is_empty());
}
