//! The layers of ARCHITECTURE.md hold in the code: every `crate::` path in a
//! module names a module its row allows, the allowed graph has no cycle, and
//! a module marked as touching no files does not use `std::fs`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

struct Row {
    allowed: BTreeSet<String>,
    files: bool,
}

/// The table between the `layers` markers of ARCHITECTURE.md.
fn layer_table() -> BTreeMap<String, Row> {
    let text =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("ARCHITECTURE.md"))
            .expect("ARCHITECTURE.md");
    let begin = text
        .find("<!-- layers:begin -->")
        .expect("layers:begin marker");
    let end = text.find("<!-- layers:end -->").expect("layers:end marker");
    let mut rows = BTreeMap::new();
    for line in text[begin..end].lines().filter(|l| l.starts_with('|')) {
        let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
        assert_eq!(cells.len(), 3, "a layer row has three cells: {line}");
        if cells[0] == "module" || cells[0].starts_with('-') {
            continue;
        }
        let files = match cells[2] {
            "yes" => true,
            "no" => false,
            other => panic!("files must be yes or no, not {other:?}: {line}"),
        };
        let allowed = cells[1].split_whitespace().map(str::to_string).collect();
        rows.insert(cells[0].to_string(), Row { allowed, files });
    }
    rows
}

/// The library's top-level modules (files and directories of src/, without
/// lib.rs and main.rs), each with its source files.
fn modules() -> BTreeMap<String, Vec<PathBuf>> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut out = BTreeMap::new();
    for e in std::fs::read_dir(&src).unwrap() {
        let path = e.unwrap().path();
        let name = path.file_stem().unwrap().to_string_lossy().to_string();
        if path.is_dir() {
            out.insert(name, rust_files(&path));
        } else if path.extension().is_some_and(|x| x == "rs") && name != "lib" && name != "main" {
            out.insert(name, vec![path]);
        }
    }
    out
}

fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut files = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let path = e.unwrap().path();
        if path.is_dir() {
            files.extend(rust_files(&path));
        } else if path.extension().is_some_and(|x| x == "rs") {
            files.push(path);
        }
    }
    files.sort();
    files
}

/// The modules named by `crate::name` anywhere in `text` (including inside
/// `use crate::{a, b}` groups).
fn crate_paths(text: &str) -> BTreeSet<String> {
    let mut found = BTreeSet::new();
    let ident = |s: &str| -> String {
        s.chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect()
    };
    for (i, _) in text.match_indices("crate::") {
        let rest = &text[i + "crate::".len()..];
        if let Some(group) = rest.strip_prefix('{') {
            let inner = &group[..group.find('}').unwrap_or(group.len())];
            found.extend(inner.split(',').map(|p| ident(p.trim())));
        } else {
            found.insert(ident(rest));
        }
    }
    found.retain(|m| !m.is_empty());
    found
}

#[test]
fn every_module_imports_only_what_its_layer_allows() {
    let table = layer_table();
    let modules = modules();
    let mut wrong = Vec::new();
    for (name, files) in &modules {
        let row = table
            .get(name)
            .unwrap_or_else(|| panic!("module {name} has no row in ARCHITECTURE.md's layer table"));
        for f in files {
            let text = std::fs::read_to_string(f).unwrap();
            for m in crate_paths(&text) {
                if m != *name && !row.allowed.contains(&m) {
                    wrong.push(format!("{} uses crate::{m}", f.display()));
                }
            }
            if !row.files && (text.contains("std::fs") || text.contains("File::")) {
                wrong.push(format!(
                    "{} touches the filesystem, which layer {name} may not",
                    f.display()
                ));
            }
        }
    }
    for name in table.keys() {
        assert!(
            modules.contains_key(name),
            "the layer table names {name}, which src/ lacks"
        );
    }
    assert!(
        wrong.is_empty(),
        "outside the layers:\n{}",
        wrong.join("\n")
    );
}

#[test]
fn the_allowed_graph_has_no_cycle() {
    let table = layer_table();
    // Depth-first search with colours: 1 on the path, 2 finished.
    fn visit(
        m: &str,
        table: &BTreeMap<String, Row>,
        colour: &mut BTreeMap<String, u8>,
        path: &mut Vec<String>,
    ) {
        match colour.get(m) {
            Some(2) => return,
            Some(1) => panic!("cycle in the layer table: {} -> {m}", path.join(" -> ")),
            _ => {}
        }
        colour.insert(m.to_string(), 1);
        path.push(m.to_string());
        let row = table
            .get(m)
            .unwrap_or_else(|| panic!("{m} is allowed but has no row"));
        for d in &row.allowed {
            visit(d, table, colour, path);
        }
        path.pop();
        colour.insert(m.to_string(), 2);
    }
    let mut colour = BTreeMap::new();
    for m in table.keys() {
        visit(m, &table, &mut colour, &mut Vec::new());
    }
}

#[test]
fn the_path_reader_sees_groups_and_plain_paths() {
    let found =
        crate_paths("use crate::{flow::Flow, scene};\nlet x = crate::numerics::fnv1a64(b);");
    assert_eq!(
        found.into_iter().collect::<Vec<_>>(),
        ["flow", "numerics", "scene"]
    );
}
