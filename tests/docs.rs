//! The repository's pages: every relative link in README.md, CHANGELOG.md and `docs/**/*.md`
//! resolves, README.md stays short, and no page speaks of how the work was done instead of
//! what the project is.
//!
//! A link `[text](target)` (or `![alt](target)`, or a reference definition `[label]: target`)
//! resolves when the file it names exists, relative to the page, and when its `#anchor`, if
//! any, is the slug of a heading of the target page (GitHub's rule: lower case, every
//! character that is not a letter, a digit, `_`, `-` or a space dropped, spaces turned into
//! `-`, a repeated slug numbered `-1`, `-2`, …). Links to web pages (`http:`, `https:`) and
//! `mailto:` are not followed. Links inside code spans and fenced code blocks are not links.

use std::collections::{BTreeMap, HashSet};
use std::path::{Component, Path, PathBuf};

/// Most lines README.md may have: a newcomer reads it in minutes; the detail lives in docs/.
const README_MAX_LINES: usize = 250;

/// Words that describe the history of the work rather than the project (matched without
/// regard to case). History goes to CHANGELOG.md, which is not scanned for them.
const HISTORY_WORDS: &[&str] = &[
    "session",
    "earlier machine",
    "previous day",
    "latest round",
    "this round",
    "reverted",
];

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every file under `dir`, recursively, in a stable order.
fn files_under(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display())) {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else {
                out.push(path);
            }
        }
    }
    out.sort();
    out
}

/// The markdown pages whose links are checked: README.md, CHANGELOG.md and docs/**/*.md.
fn pages(root: &Path) -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = ["README.md", "CHANGELOG.md"]
        .iter()
        .map(|p| root.join(p))
        .filter(|p| p.is_file())
        .collect();
    out.extend(
        files_under(&root.join("docs"))
            .into_iter()
            .filter(|p| p.extension().is_some_and(|e| e == "md")),
    );
    out
}

/// The lines of a page that are prose: fenced code blocks (```` ``` ```` or `~~~`) blanked.
fn prose_lines(text: &str) -> Vec<(usize, String)> {
    let mut fence: Option<&str> = None;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let t = line.trim_start();
        let marker = if t.starts_with("```") {
            Some("```")
        } else if t.starts_with("~~~") {
            Some("~~~")
        } else {
            None
        };
        match (fence, marker) {
            (None, Some(m)) => fence = Some(m),
            (Some(f), Some(m)) if f == m => fence = None,
            (None, None) => out.push((i + 1, line.to_string())),
            _ => {}
        }
    }
    out
}

/// A line with its code spans (`` `…` ``, any number of backticks) removed.
fn without_code_spans(line: &str) -> String {
    let chars: Vec<char> = line.chars().collect();
    let mut out = String::new();
    let mut i = 0;
    while i < chars.len() {
        if chars[i] == '`' {
            let run = chars[i..].iter().take_while(|&&c| c == '`').count();
            // the closing run of the same length
            let mut j = i + run;
            let mut close = None;
            while j < chars.len() {
                if chars[j] == '`' {
                    let r = chars[j..].iter().take_while(|&&c| c == '`').count();
                    if r == run {
                        close = Some(j + r);
                        break;
                    }
                    j += r;
                } else {
                    j += 1;
                }
            }
            match close {
                Some(end) => {
                    out.push(' ');
                    i = end;
                }
                None => {
                    out.extend(&chars[i..i + run]);
                    i += run;
                }
            }
        } else {
            out.push(chars[i]);
            i += 1;
        }
    }
    out
}

/// The link targets of a page, with their line numbers: inline links and images
/// `[text](target "title")`, and reference definitions `[label]: target`.
fn links(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    for (n, line) in prose_lines(text) {
        let line = without_code_spans(&line);
        let t = line.trim_start();
        // a reference definition: `[label]:` opens the line, the label holding no `]`
        if let Some(label_end) = t.strip_prefix('[').and_then(|r| r.find(']')).map(|k| k + 1) {
            if let Some(after) = t[label_end + 1..].strip_prefix(':') {
                if let Some(target) = after.split_whitespace().next() {
                    out.push((n, target.trim_matches(|c| c == '<' || c == '>').to_string()));
                }
                continue;
            }
        }
        let mut rest = line.as_str();
        while let Some(at) = rest.find("](") {
            let after = &rest[at + 2..];
            // the target runs to the matching `)` (a target may hold balanced parentheses)
            let mut depth = 0usize;
            let mut end = None;
            for (k, c) in after.char_indices() {
                match c {
                    '(' => depth += 1,
                    ')' if depth == 0 => {
                        end = Some(k);
                        break;
                    }
                    ')' => depth -= 1,
                    _ => {}
                }
            }
            let Some(end) = end else { break };
            let inner = after[..end].trim();
            let target = if let Some(stripped) = inner.strip_prefix('<') {
                stripped.split('>').next().unwrap_or("")
            } else {
                inner.split_whitespace().next().unwrap_or("")
            };
            if !target.is_empty() {
                out.push((n, target.to_string()));
            }
            rest = &after[end..];
        }
    }
    out
}

/// GitHub's anchor of a heading's text.
fn slug(heading: &str) -> String {
    // inline links in a heading contribute their text only
    let mut text = String::new();
    let mut rest = heading;
    while let Some(open) = rest.find('[') {
        match rest[open..]
            .find("](")
            .and_then(|mid| rest[open + mid..].find(')').map(|close| (mid, close)))
        {
            Some((mid, close)) => {
                text.push_str(&rest[..open]);
                text.push_str(&rest[open + 1..open + mid]);
                rest = &rest[open + mid + close + 1..];
            }
            None => break,
        }
    }
    text.push_str(rest);
    text.trim()
        .to_lowercase()
        .chars()
        .filter(|&c| c.is_alphanumeric() || c == '_' || c == '-' || c == ' ')
        .map(|c| if c == ' ' { '-' } else { c })
        .collect()
}

/// The anchors of a page: the slugs of its ATX headings (`#` … `######`), repeats numbered.
fn anchors(text: &str) -> HashSet<String> {
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    let mut out = HashSet::new();
    for (_, line) in prose_lines(text) {
        let t = line.trim_start();
        let hashes = t.chars().take_while(|&c| c == '#').count();
        if !(1..=6).contains(&hashes) || !t[hashes..].starts_with(' ') {
            continue;
        }
        let heading = t[hashes..].trim().trim_end_matches('#').trim_end();
        let base = slug(heading);
        let count = seen.entry(base.clone()).or_insert(0);
        out.insert(if *count == 0 { base.clone() } else { format!("{base}-{count}") });
        *count += 1;
    }
    out
}

/// `%XX` escapes decoded (a link may spell `χ` or a space that way).
fn percent_decoded(s: &str) -> String {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        let hex = |b: u8| (b as char).to_digit(16);
        if bytes[i] == b'%' && i + 2 < bytes.len() {
            if let (Some(h), Some(l)) = (hex(bytes[i + 1]), hex(bytes[i + 2])) {
                out.push((h * 16 + l) as u8);
                i += 3;
                continue;
            }
        }
        out.push(bytes[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// `path` with `.` and `..` resolved without touching the file system.
fn normalize(path: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for c in path.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                out.pop();
            }
            other => out.push(other),
        }
    }
    out
}

/// Every relative link of `pages` that does not resolve, as `page:line: target: why`.
fn broken_links(root: &Path, pages: &[PathBuf]) -> Vec<String> {
    let mut problems = Vec::new();
    for page in pages {
        let text = std::fs::read_to_string(page).unwrap_or_else(|e| panic!("{}: {e}", page.display()));
        let shown = page.strip_prefix(root).unwrap_or(page).display().to_string();
        for (line, target) in links(&text) {
            let lower = target.to_lowercase();
            if lower.starts_with("http://") || lower.starts_with("https://") || lower.starts_with("mailto:") {
                continue;
            }
            let (file, anchor) = match target.split_once('#') {
                Some((f, a)) => (percent_decoded(f), Some(percent_decoded(a))),
                None => (percent_decoded(&target), None),
            };
            let resolved = if file.is_empty() {
                page.clone()
            } else {
                normalize(&page.parent().unwrap().join(&file))
            };
            if !resolved.starts_with(root) {
                problems.push(format!("{shown}:{line}: {target}: leaves the repository"));
                continue;
            }
            if !resolved.exists() {
                problems.push(format!("{shown}:{line}: {target}: no such file"));
                continue;
            }
            if let Some(anchor) = anchor {
                if resolved.extension().is_none_or(|e| e != "md") {
                    problems.push(format!("{shown}:{line}: {target}: an anchor into a file that is not markdown"));
                    continue;
                }
                let target_text = std::fs::read_to_string(&resolved).unwrap();
                if !anchors(&target_text).contains(&anchor) {
                    problems.push(format!("{shown}:{line}: {target}: no heading with the anchor `#{anchor}`"));
                }
            }
        }
    }
    problems
}

/// Every line of `files` that holds one of the history words, as `file:line: word`.
fn history_words(root: &Path, files: &[PathBuf]) -> Vec<String> {
    let mut found = Vec::new();
    for file in files {
        let Ok(text) = std::fs::read_to_string(file) else { continue };
        let shown = file.strip_prefix(root).unwrap_or(file).display().to_string();
        for (i, line) in text.lines().enumerate() {
            let lower = line.to_lowercase();
            for word in HISTORY_WORDS {
                if lower.contains(word) {
                    found.push(format!("{shown}:{}: {word}", i + 1));
                }
            }
        }
    }
    found
}

#[test]
fn every_relative_link_resolves() {
    let root = root();
    let pages = pages(&root);
    assert!(
        pages.iter().any(|p| p.ends_with("README.md")),
        "README.md not found under {}",
        root.display()
    );
    let problems = broken_links(&root, &pages);
    assert!(problems.is_empty(), "{} broken link(s):\n{}", problems.len(), problems.join("\n"));
}

#[test]
fn readme_is_short() {
    let text = std::fs::read_to_string(root().join("README.md")).unwrap();
    let lines = text.lines().count();
    assert!(
        lines < README_MAX_LINES,
        "README.md has {lines} lines; keep it under {README_MAX_LINES} and move detail to docs/"
    );
}

#[test]
fn pages_speak_of_the_project_not_its_history() {
    let root = root();
    let mut files = vec![root.join("README.md")];
    files.extend(files_under(&root.join("docs")));
    let found = history_words(&root, &files);
    assert!(found.is_empty(), "history belongs in CHANGELOG.md:\n{}", found.join("\n"));
}

#[test]
fn the_checker_finds_a_broken_file_and_a_broken_anchor() {
    let dir = tempfile::Builder::new().prefix("afc-docs-").tempdir().unwrap();
    let root = dir.path().to_path_buf();
    std::fs::create_dir_all(root.join("docs")).unwrap();
    std::fs::write(
        root.join("docs/a.md"),
        "# Shared room in χ order\n\n## Limits: one rule, two priorities\n\n## Notes\n\n## Notes\n\n```sh\n[not](a-link.md)\n```\n",
    )
    .unwrap();
    let readme = "# t\n\n\
        [ok](docs/a.md) [ok](docs/a.md#shared-room-in-χ-order) [ok](docs/a.md#limits-one-rule-two-priorities)\n\
        [ok](docs/a.md#notes-1) [ok](#t) [web](https://example.com/x.md) `[code](nowhere.md)`\n\
        [gone](docs/missing.md) [bad anchor](docs/a.md#nowhere) [ok](<docs/a.md> \"title\")\n\
        ![figure](docs/figure.svg)\n\n\
        [ref]: docs/also-missing.md\n\
        [2], [3]: 0.5, 0.25 are numbers, not a definition\n";
    std::fs::write(root.join("README.md"), readme).unwrap();
    let problems = broken_links(&root, &pages(&root));
    assert_eq!(
        problems,
        vec![
            "README.md:5: docs/missing.md: no such file".to_string(),
            "README.md:5: docs/a.md#nowhere: no heading with the anchor `#nowhere`".to_string(),
            "README.md:6: docs/figure.svg: no such file".to_string(),
            "README.md:8: docs/also-missing.md: no such file".to_string(),
        ]
    );
    std::fs::write(root.join("docs/b.md"), "Measured in this Session.\n").unwrap();
    assert_eq!(
        history_words(&root, &[root.join("docs/b.md")]),
        vec!["docs/b.md:1: session".to_string()]
    );
}

#[test]
fn slugs_follow_github() {
    assert_eq!(
        slug("Limits and rate limits: one rule, two priorities"),
        "limits-and-rate-limits-one-rule-two-priorities"
    );
    assert_eq!(
        slug("ch. 8 — helicopter landing (`helicopter_ch8`)"),
        "ch-8--helicopter-landing-helicopter_ch8"
    );
    assert_eq!(slug("`[sweep]`"), "sweep");
    assert_eq!(slug("The QP (`allocation/src/lib.rs`)"), "the-qp-allocationsrclibrs");
    assert_eq!(slug("See [the docs](docs/README.md)"), "see-the-docs");
}
