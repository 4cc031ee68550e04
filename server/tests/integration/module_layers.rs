//! The server's top-level modules form no dependency circle (issue 12): read
//! from the sources, `crate::<module>` paths outside comments and test
//! modules are the edges; a strongly connected set of two or more modules
//! fails the test, naming them.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

fn module_graph() -> BTreeMap<String, BTreeSet<String>> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let mut stack = vec![src.clone()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).expect("read src") {
            let path = entry.expect("entry").path();
            if path.is_dir() {
                stack.push(path);
                continue;
            }
            if path.extension().is_none_or(|e| e != "rs") {
                continue;
            }
            let rel = path.strip_prefix(&src).expect("under src");
            let top = rel.components().next().expect("a component").as_os_str().to_string_lossy().trim_end_matches(".rs").to_string();
            if top == "main" || top == "lib" {
                continue;
            }
            let text = std::fs::read_to_string(&path).expect("read file");
            let code = text.split("#[cfg(test)]").next().unwrap_or_default();
            let deps = graph.entry(top.clone()).or_default();
            for line in code.lines().filter(|l| !l.trim_start().starts_with("//")) {
                for (i, _) in line.match_indices("crate::") {
                    let name: String = line[i + 7..].chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
                    if !name.is_empty() && name != top {
                        deps.insert(name);
                    }
                }
            }
        }
    }
    graph
}

/// Every module that can reach `from` and is reachable from it.
fn circle_through(graph: &BTreeMap<String, BTreeSet<String>>, from: &str) -> BTreeSet<String> {
    let reach = |start: &str, forward: bool| {
        let mut seen = BTreeSet::new();
        let mut todo = vec![start.to_string()];
        while let Some(m) = todo.pop() {
            let next: Vec<String> = if forward {
                graph.get(&m).map(|d| d.iter().cloned().collect()).unwrap_or_default()
            } else {
                graph.iter().filter(|(_, d)| d.contains(&m)).map(|(k, _)| k.clone()).collect()
            };
            for n in next {
                if graph.contains_key(&n) && seen.insert(n.clone()) {
                    todo.push(n);
                }
            }
        }
        seen
    };
    reach(from, true).intersection(&reach(from, false)).cloned().collect()
}

#[test]
fn the_server_modules_form_no_circle() {
    let graph = module_graph();
    assert!(graph.len() > 10, "the modules were found: {graph:?}");
    assert!(graph["server"].contains("rt_loop"), "the edges were found: {graph:?}");
    for m in graph.keys() {
        let circle = circle_through(&graph, m);
        assert!(circle.is_empty(), "a dependency circle through {m}: {circle:?}");
    }
}
