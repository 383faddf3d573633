//! The shape of the source tree: no module of a crate imports, through any chain, a module
//! that imports it back (code, not doc links: the `crate::…` paths outside comments and
//! outside test modules), and no file of `physics/` grows past 700 lines.

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// For each module file of `dir` (not recursing into subfolders, whose modules are listed
/// under their folder's name), the modules of the same crate its code refers to.
fn module_graph(dir: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let mut graph = BTreeMap::new();
    for entry in std::fs::read_dir(dir).expect("source folder") {
        let path = entry.expect("entry").path();
        let name = if path.is_dir() {
            path.file_name().expect("name").to_string_lossy().into_owned()
        } else if path.extension().is_some_and(|e| e == "rs") {
            path.file_stem().expect("name").to_string_lossy().into_owned()
        } else {
            continue;
        };
        let files: Vec<std::path::PathBuf> = if path.is_dir() {
            std::fs::read_dir(&path).expect("folder").map(|e| e.expect("entry").path()).collect()
        } else {
            vec![path]
        };
        let deps: &mut BTreeSet<String> = graph.entry(name.clone()).or_default();
        for file in files {
            let text = std::fs::read_to_string(&file).expect("source");
            let code = text.split("#[cfg(test)]").next().unwrap_or("");
            for line in code.lines().map(str::trim).filter(|l| !l.starts_with("//")) {
                let mut rest = line;
                while let Some(at) = rest.find("crate::") {
                    rest = &rest[at + "crate::".len()..];
                    // `crate::a::…`, or a group `crate::{a::…, b}`
                    let group = rest.strip_prefix('{').map(|g| g.split('}').next().unwrap_or(""));
                    let heads: Vec<&str> = match group {
                        Some(g) => g.split(',').collect(),
                        None => vec![rest],
                    };
                    for head in heads {
                        let module: String =
                            head.trim().chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
                        if !module.is_empty() && module != name && module != "self" {
                            deps.insert(module);
                        }
                    }
                }
            }
        }
    }
    graph
}

/// A cycle of the graph, if it has one.
fn cycle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        n: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(at) = path.iter().position(|p| p == n) {
            let mut c = path[at..].to_vec();
            c.push(n.to_string());
            return Some(c);
        }
        if done.contains(n) {
            return None;
        }
        path.push(n.to_string());
        for d in graph.get(n).into_iter().flatten() {
            if let Some(c) = visit(d, graph, path, done) {
                return Some(c);
            }
        }
        path.pop();
        done.insert(n.to_string());
        None
    }
    let mut done = BTreeSet::new();
    graph.keys().find_map(|n| visit(n, graph, &mut Vec::new(), &mut done))
}

#[test]
fn no_module_imports_one_that_imports_it_back() {
    for krate in ["src", "physics/src", "runtime/src", "ranks/src", "decomposition/src"] {
        let graph = module_graph(&common::root().join(krate));
        assert!(
            graph.len() > 1 || krate.starts_with("ranks") || krate.starts_with("decomposition"),
            "{krate}: {graph:?}"
        );
        if let Some(c) = cycle(&graph) {
            panic!("{krate}: import cycle {}", c.join(" → "));
        }
    }
}

#[test]
fn a_cycle_is_found_where_there_is_one() {
    let mut g = BTreeMap::new();
    g.insert("a".to_string(), BTreeSet::from(["b".to_string()]));
    g.insert("b".to_string(), BTreeSet::from(["c".to_string()]));
    g.insert("c".to_string(), BTreeSet::from(["a".to_string()]));
    assert_eq!(cycle(&g).map(|c| c.len()), Some(4));
    g.insert("c".to_string(), BTreeSet::new());
    assert_eq!(cycle(&g), None);
}

#[test]
fn physics_files_stay_under_700_lines() {
    let dir = common::root().join("physics/src");
    for entry in std::fs::read_dir(&dir).expect("physics/src") {
        let path = entry.expect("entry").path();
        let lines = std::fs::read_to_string(&path).expect("source").lines().count();
        assert!(lines <= 700, "{}: {lines} lines", path.display());
    }
}
