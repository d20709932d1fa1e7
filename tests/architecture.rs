//! `docs/architecture.md` describes the code as it is: its module table names every module of
//! the library (and the binary), and each row's "depends on" column lists exactly the modules
//! that module's code refers to (`crate::…` paths outside its tests, `afc_allocation::…`; for
//! the binary, `afc::…`). The module graph read from the code has no cycle.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// The top-level modules of the library: `src/NAME.rs` or `src/NAME/`, but not `lib.rs` nor
/// the binary's folder.
fn library_modules() -> BTreeSet<String> {
    let src = Path::new(ROOT).join("src");
    std::fs::read_dir(&src)
        .expect("src/ lists")
        .flatten()
        .filter_map(|e| {
            let p = e.path();
            let name = p.file_stem()?.to_string_lossy().into_owned();
            let module = (p.is_dir() && p.join("mod.rs").exists()) || (p.extension().is_some_and(|x| x == "rs") && name != "lib");
            module.then_some(name)
        })
        .collect()
}

/// Every `.rs` file below `path` (or `path` itself), minus the files a `#[cfg(test)] mod x;`
/// declares.
fn sources(path: &Path) -> Vec<PathBuf> {
    let mut files = Vec::new();
    if path.is_file() {
        files.push(path.to_path_buf());
    } else if let Ok(dir) = std::fs::read_dir(path) {
        let mut entries: Vec<PathBuf> = dir.flatten().map(|e| e.path()).collect();
        entries.sort();
        for p in entries {
            files.extend(sources(&p));
        }
    }
    let test_only: BTreeSet<PathBuf> = files
        .iter()
        .flat_map(|f| {
            let text = std::fs::read_to_string(f).unwrap_or_default();
            let lines: Vec<String> = text.lines().map(|l| l.trim().to_string()).collect();
            let dir = f.parent().map(Path::to_path_buf).unwrap_or_default();
            let own = if f.file_name().is_some_and(|n| n == "mod.rs") {
                dir
            } else {
                dir.join(f.file_stem().unwrap_or_default())
            };
            lines
                .windows(2)
                .filter(|w| w[0] == "#[cfg(test)]")
                .filter_map(|w| {
                    let name = w[1]
                        .strip_prefix("mod ")
                        .or_else(|| w[1].strip_prefix("pub mod "))?
                        .strip_suffix(';')?;
                    Some([own.join(format!("{name}.rs")), own.join(name)])
                })
                .flatten()
                .collect::<Vec<_>>()
        })
        .collect();
    files.retain(|f| !test_only.iter().any(|t| f.starts_with(t)));
    files
}

/// The names `prefix::NAME` refers to in the code of `files`: doc comments, comments and the
/// `#[cfg(test)] mod tests { … }` at the end of a file left out.
fn referenced(files: &[PathBuf], prefix: &str) -> BTreeSet<String> {
    let mut names = BTreeSet::new();
    for f in files {
        let text = std::fs::read_to_string(f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        let mut lines = text.lines().map(str::trim).peekable();
        while let Some(line) = lines.next() {
            if line == "#[cfg(test)]" && lines.peek().is_some_and(|l| l.starts_with("mod ") && l.ends_with('{')) {
                break;
            }
            let code = line.split("//").next().unwrap_or("");
            let mut rest = code;
            while let Some(at) = rest.find(prefix) {
                let before = rest[..at].chars().last();
                let after = &rest[at + prefix.len()..];
                rest = after;
                if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
                    continue;
                }
                // `use crate::{a, b::c}` names several
                let group = after.strip_prefix('{').map(|g| g.split('}').next().unwrap_or(""));
                for part in group.map_or_else(|| vec![after], |g| g.split(',').collect()) {
                    let name: String = part.trim().chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
                    if !name.is_empty() {
                        names.insert(name);
                    }
                }
            }
        }
    }
    names
}

/// The module table of docs/architecture.md: module → the modules its "depends on" cell names
/// (words outside parentheses that are modules of `known`).
fn documented(known: &BTreeSet<String>) -> BTreeMap<String, BTreeSet<String>> {
    let path = Path::new(ROOT).join("docs/architecture.md");
    let text = std::fs::read_to_string(&path).expect("docs/architecture.md");
    let mut table = BTreeMap::new();
    let mut in_table = false;
    for line in text.lines() {
        let cells: Vec<&str> = line.trim().trim_matches('|').split('|').map(str::trim).collect();
        if cells.first() == Some(&"module") && cells.last() == Some(&"depends on") {
            in_table = true;
            continue;
        }
        if !in_table {
            continue;
        }
        if !line.trim_start().starts_with('|') {
            break;
        }
        if cells[0].starts_with("---") {
            continue;
        }
        let name = cells[0].split('`').nth(1).unwrap_or(cells[0]).to_string();
        let mut depth = 0;
        let mut outside = String::new();
        for c in cells.last().copied().unwrap_or("").chars() {
            match c {
                '(' => depth += 1,
                ')' => depth -= 1,
                _ if depth == 0 => outside.push(c),
                _ => {}
            }
        }
        let deps = outside
            .split(|c: char| !(c.is_alphanumeric() || c == '_'))
            .filter(|w| known.contains(*w))
            .map(str::to_string)
            .collect();
        table.insert(name, deps);
    }
    table
}

/// The modules each module's code uses.
fn from_code(modules: &BTreeSet<String>) -> BTreeMap<String, BTreeSet<String>> {
    let src = Path::new(ROOT).join("src");
    let mut graph = BTreeMap::new();
    for m in modules {
        let path = if src.join(m).is_dir() {
            src.join(m)
        } else {
            src.join(format!("{m}.rs"))
        };
        let files = sources(&path);
        let mut uses: BTreeSet<String> = referenced(&files, "crate::")
            .into_iter()
            .filter(|n| modules.contains(n) && n != m)
            .collect();
        if !referenced(&files, "afc_allocation::").is_empty() {
            uses.insert("afc_allocation".into());
        }
        graph.insert(m.clone(), uses);
    }
    let bin = sources(&src.join("bin/afc"));
    let mut uses: BTreeSet<String> = referenced(&bin, "afc::").into_iter().filter(|n| modules.contains(n)).collect();
    if !referenced(&bin, "afc_allocation::").is_empty() {
        uses.insert("afc_allocation".into());
    }
    graph.insert("afc".into(), uses);
    graph
}

#[test]
fn the_module_table_matches_the_code() {
    let modules = library_modules();
    assert!(modules.contains("sim") && modules.contains("control"), "{modules:?}");
    let code = from_code(&modules);
    let mut known = modules.clone();
    known.insert("afc_allocation".into());
    let table = documented(&known);
    let mut wrong = Vec::new();
    for (m, uses) in &code {
        match table.get(m) {
            None => wrong.push(format!("`{m}` has no row")),
            Some(doc) if doc != uses => wrong.push(format!("`{m}`: the code uses {uses:?}, the table says {doc:?}")),
            Some(_) => {}
        }
    }
    for m in table.keys() {
        if !code.contains_key(m) && m != "afc_allocation" {
            wrong.push(format!("the table has a row `{m}` that is no module"));
        }
    }
    assert!(wrong.is_empty(), "docs/architecture.md's module table:\n{}", wrong.join("\n"));
}

#[test]
fn the_module_graph_has_no_cycle() {
    let code = from_code(&library_modules());
    // depth-first search; a module met again while on the stack closes a cycle
    fn visit(
        m: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        stack: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if done.contains(m) {
            return None;
        }
        if let Some(at) = stack.iter().position(|s| s == m) {
            let mut cycle = stack[at..].to_vec();
            cycle.push(m.to_string());
            return Some(cycle);
        }
        stack.push(m.to_string());
        for next in graph.get(m).into_iter().flatten() {
            if let Some(c) = visit(next, graph, stack, done) {
                return Some(c);
            }
        }
        stack.pop();
        done.insert(m.to_string());
        None
    }
    let mut done = BTreeSet::new();
    for m in code.keys() {
        if let Some(cycle) = visit(m, &code, &mut Vec::new(), &mut done) {
            panic!("import cycle: {}", cycle.join(" → "));
        }
    }
}

/// The checker reads what it claims: a `use crate::{a, b::c}` group names both, a doc comment
/// names nothing, and the table's parenthesised notes are not dependencies.
#[test]
fn the_checker_reads_groups_and_skips_comments() {
    let dir = std::env::temp_dir().join(format!("afc-architecture-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("m.rs");
    std::fs::write(
        &f,
        "//! see [`crate::docs_only`]\nuse crate::{alpha, beta::Gamma};\nfn f() { crate::delta::g(); } // crate::comment\n#[cfg(test)]\nmod tests {\n    use crate::test_only;\n}\n",
    )
    .unwrap();
    let names = referenced(std::slice::from_ref(&f), "crate::");
    std::fs::remove_dir_all(&dir).ok();
    assert_eq!(names, ["alpha", "beta", "delta"].iter().map(|s| s.to_string()).collect());
}
