//! The layout invariants of ARCHITECTURE.md, checked on the source tree:
//! no import cycle between the top-level modules of a crate, the learning
//! side never depends on the simulator or the renderer, and no library
//! module prints.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The source folder of every crate of the workspace.
const CRATE_SOURCES: [&str; 6] = [
    "src",
    "learn/src",
    "planner/src",
    "scenes/src",
    "sim/src",
    "renderer/src",
];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The file's text before its unit-test module.
fn non_test(p: &Path) -> String {
    let s = std::fs::read_to_string(p).unwrap();
    match s.find("#[cfg(test)]") {
        Some(i) => s[..i].to_string(),
        None => s,
    }
}

/// `crate::x` references between the top-level modules of `src`.
fn module_graph(src: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let mut files = Vec::new();
    rust_files(src, &mut files);
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for f in files {
        let rel = f.strip_prefix(src).unwrap();
        let top = rel
            .components()
            .next()
            .unwrap()
            .as_os_str()
            .to_string_lossy()
            .trim_end_matches(".rs")
            .to_string();
        if top == "lib" || top == "main" {
            continue;
        }
        let text = non_test(&f);
        let mut rest = text.as_str();
        while let Some(i) = rest.find("crate::") {
            rest = &rest[i + 7..];
            let name: String = rest
                .chars()
                .take_while(|c| c.is_ascii_lowercase() || *c == '_' || c.is_ascii_digit())
                .collect();
            if !name.is_empty() && name != top {
                graph.entry(top.clone()).or_default().insert(name);
            }
        }
    }
    graph
}

fn find_cycle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        n: &str,
        g: &BTreeMap<String, BTreeSet<String>>,
        stack: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(i) = stack.iter().position(|s| s == n) {
            let mut c = stack[i..].to_vec();
            c.push(n.to_string());
            return Some(c);
        }
        if done.contains(n) {
            return None;
        }
        stack.push(n.to_string());
        for m in g.get(n).into_iter().flatten() {
            if let Some(c) = visit(m, g, stack, done) {
                return Some(c);
            }
        }
        stack.pop();
        done.insert(n.to_string());
        None
    }
    let mut done = BTreeSet::new();
    for n in graph.keys() {
        if let Some(c) = visit(n, graph, &mut Vec::new(), &mut done) {
            return Some(c);
        }
    }
    None
}

#[test]
fn no_import_cycle_between_top_level_modules() {
    for src in CRATE_SOURCES {
        let g = module_graph(&root().join(src));
        assert!(!g.is_empty() || src != "src", "{src}: no modules read");
        if let Some(c) = find_cycle(&g) {
            panic!("{src}: import cycle {}", c.join(" -> "));
        }
    }
}

#[test]
fn the_cycle_finder_finds_a_cycle() {
    let mut g = BTreeMap::new();
    g.insert("a".to_string(), BTreeSet::from(["b".to_string()]));
    g.insert("b".to_string(), BTreeSet::from(["a".to_string()]));
    assert_eq!(find_cycle(&g).unwrap(), ["a", "b", "a"]);
    g.get_mut("b").unwrap().clear();
    assert_eq!(find_cycle(&g), None);
}

#[test]
fn the_learning_side_and_the_planner_never_depend_on_sim_or_renderer() {
    for krate in ["learn", "planner"] {
        let toml = std::fs::read_to_string(root().join(krate).join("Cargo.toml")).unwrap();
        for dep in ["wmnav-sim", "wmnav-renderer"] {
            assert!(!toml.contains(dep), "{krate}/Cargo.toml depends on {dep}");
        }
    }
}

#[test]
fn no_library_module_prints() {
    for src in CRATE_SOURCES {
        let mut files = Vec::new();
        rust_files(&root().join(src), &mut files);
        for f in files {
            let rel = f
                .strip_prefix(root())
                .unwrap()
                .to_string_lossy()
                .to_string();
            if rel.starts_with("src/cli/") || rel == "src/main.rs" {
                continue;
            }
            for (i, line) in non_test(&f).lines().enumerate() {
                let code = line.split("//").next().unwrap_or("");
                for mac in ["println!", "eprintln!", "print!(", "eprint!("] {
                    assert!(!code.contains(mac), "{rel}:{}: {mac} in a library", i + 1);
                }
            }
        }
    }
}
