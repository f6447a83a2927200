//! Every relative link of the user guide (`docs/src/**/*.md`), the README, ARCHITECTURE.md and
//! CHANGELOG.md points at a file that exists and, with a `#fragment`, at a heading that exists
//! there (the ids mdBook and GitHub give headings); a link of the guide stays inside the guide
//! (a file outside `docs/src` is not in the built book); every chapter is in `SUMMARY.md`.
//!
//!     cargo test --release -p windmpc-suite --test doc_links
//!
//! `{{#include FILE}}` is expanded as mdBook expands it, so the included file's links are
//! resolved from the chapter that includes it. Links to `http(s)://` addresses are not fetched.
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Component, Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A Markdown source: its path and its text with includes expanded.
struct Doc {
    path: PathBuf,
    text: String,
}

/// `a/b/../c` as `a/c`, without touching the file system (a missing file stays checkable).
fn normalize(path: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for c in path.components() {
        match c {
            Component::ParentDir => {
                out.pop();
            }
            Component::CurDir => {}
            other => out.push(other),
        }
    }
    out
}

/// The text of `path` with every `{{#include FILE}}` (optionally `FILE:anchor`) replaced by the
/// file's text, resolved from `path`'s folder as mdBook does.
fn expand_includes(path: &Path, errors: &mut Vec<String>) -> String {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) => {
            errors.push(format!("{}: cannot read: {e}", path.display()));
            return String::new();
        }
    };
    let mut out = String::new();
    let mut rest = text.as_str();
    while let Some(start) = rest.find("{{#include ") {
        out.push_str(&rest[..start]);
        let after = &rest[start + "{{#include ".len()..];
        let Some(end) = after.find("}}") else {
            errors.push(format!("{}: unterminated {{{{#include", path.display()));
            break;
        };
        let target = after[..end].trim();
        let file = target.split(':').next().unwrap_or(target);
        let included = normalize(&path.parent().unwrap().join(file));
        if included.is_file() {
            out.push_str(&expand_includes(&included, errors));
        } else {
            errors.push(format!("{}: {{{{#include {target}}}}}: no file {}", path.display(), included.display()));
        }
        rest = &after[end + 2..];
    }
    out.push_str(rest);
    out
}

/// The lines of `text` outside code: fenced blocks and indented blocks after a blank line are
/// dropped, and inline code spans are blanked out.
fn prose_lines(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut fence: Option<&str> = None;
    let mut prev_blank = true;
    let mut in_indented = false;
    for line in text.lines() {
        let trimmed = line.trim_start();
        if let Some(f) = fence {
            if trimmed.starts_with(f) {
                fence = None;
            }
            out.push(String::new());
            continue;
        }
        if trimmed.starts_with("```") || trimmed.starts_with("~~~") {
            fence = Some(&trimmed[..3]);
            out.push(String::new());
            continue;
        }
        let indented = line.starts_with("    ") || line.starts_with('\t');
        in_indented = indented && (prev_blank || in_indented);
        prev_blank = trimmed.is_empty();
        if in_indented {
            out.push(String::new());
            continue;
        }
        out.push(blank_code_spans(line));
    }
    out
}

/// `line` with the contents of every `` `code` `` span replaced by spaces.
fn blank_code_spans(line: &str) -> String {
    let mut out = String::with_capacity(line.len());
    let mut in_code = false;
    for ch in line.chars() {
        if ch == '`' {
            in_code = !in_code;
            out.push(ch);
        } else if in_code {
            out.push(' ');
        } else {
            out.push(ch);
        }
    }
    out
}

/// The link destinations in one line of prose: `[text](dest)`, `![alt](dest)` and reference
/// definitions `[label]: dest`.
fn links_in(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let trimmed = line.trim_start();
    if trimmed.starts_with('[')
        && let Some(close) = trimmed.find(']')
        && trimmed[close..].starts_with("]:")
    {
        let dest = trimmed[close + 2..].split_whitespace().next().unwrap_or("");
        if !dest.is_empty() {
            out.push(dest.to_string());
        }
        return out;
    }
    let bytes = line.as_bytes();
    let mut i = 0;
    while let Some(pos) = line[i..].find("](") {
        let open = i + pos + 2;
        let mut depth = 1;
        let mut j = open;
        while j < bytes.len() {
            match bytes[j] {
                b'(' => depth += 1,
                b')' => {
                    depth -= 1;
                    if depth == 0 {
                        break;
                    }
                }
                _ => {}
            }
            j += 1;
        }
        let dest = line[open..j.min(bytes.len())].split_whitespace().next().unwrap_or("");
        let dest = dest.trim_start_matches('<').trim_end_matches('>');
        if !dest.is_empty() {
            out.push(dest.to_string());
        }
        i = j.min(bytes.len());
    }
    out
}

/// A heading's id as mdBook (`normalize_id`) and GitHub make it: its text without Markdown
/// marks, lower case, whitespace as `-`, only alphanumerics, `-` and `_` kept.
fn heading_id(text: &str) -> String {
    // `[text](url)` in a heading keeps its text.
    let mut plain = String::new();
    let mut rest = text;
    while let Some(open) = rest.find('[') {
        plain.push_str(&rest[..open]);
        let after = &rest[open + 1..];
        match after.find("](") {
            Some(close) => {
                plain.push_str(&after[..close]);
                let tail = &after[close + 2..];
                rest = tail.find(')').map_or("", |e| &tail[e + 1..]);
            }
            None => {
                plain.push('[');
                rest = after;
            }
        }
    }
    plain.push_str(rest);
    plain
        .trim()
        .chars()
        .filter_map(|c| {
            if c.is_alphanumeric() || c == '_' || c == '-' {
                Some(c.to_ascii_lowercase())
            } else if c.is_whitespace() {
                Some('-')
            } else {
                None
            }
        })
        .collect()
}

/// Every heading id of a document, with the `-1`, `-2` suffixes of repeated headings.
fn heading_ids(text: &str) -> BTreeSet<String> {
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    let mut ids = BTreeSet::new();
    let mut fence = false;
    for line in text.lines() {
        let t = line.trim_start();
        if t.starts_with("```") || t.starts_with("~~~") {
            fence = !fence;
            continue;
        }
        if fence || line.starts_with("    ") {
            continue;
        }
        let hashes = t.chars().take_while(|&c| c == '#').count();
        if (1..=6).contains(&hashes) && t[hashes..].starts_with(' ') {
            let mut title = t[hashes..].trim().trim_end_matches('#').trim().to_string();
            // An explicit `{#id}` wins.
            if let Some(open) = title.rfind("{#")
                && title.ends_with('}')
            {
                ids.insert(title[open + 2..title.len() - 1].to_string());
                title.truncate(open);
                continue;
            }
            let id = heading_id(&title);
            let n = seen.entry(id.clone()).or_insert(0);
            ids.insert(if *n == 0 { id.clone() } else { format!("{id}-{n}") });
            *n += 1;
        }
    }
    ids
}

/// The problems of every relative link in `docs`; `book` is the guide's source folder, which
/// links of files inside it must not leave.
fn check(docs: &[Doc], book: &Path) -> Vec<String> {
    let mut errors = Vec::new();
    let mut anchors: BTreeMap<PathBuf, BTreeSet<String>> = BTreeMap::new();
    let lines = docs.iter().flat_map(|d| prose_lines(&d.text).into_iter().enumerate().map(move |(i, l)| (d, i, l)));
    for (doc, index, line) in lines {
        for dest in links_in(&line) {
            if dest.contains("://") || dest.starts_with("mailto:") {
                continue;
            }
            let at = format!("{}:{}: link `{dest}`", doc.path.display(), index + 1);
            let (file, fragment) = match dest.split_once('#') {
                Some((f, a)) => (f, Some(a)),
                None => (dest.as_str(), None),
            };
            let target =
                if file.is_empty() { doc.path.clone() } else { normalize(&doc.path.parent().unwrap().join(file)) };
            if !target.exists() {
                errors.push(format!("{at}: no such file {}", target.display()));
                continue;
            }
            if doc.path.starts_with(book) && !target.starts_with(book) {
                errors.push(format!(
                    "{at}: points outside the guide's source ({}), so the built book cannot follow it",
                    book.display()
                ));
                continue;
            }
            let Some(fragment) = fragment else { continue };
            if target.extension().is_none_or(|e| e != "md") {
                continue;
            }
            let ids = anchors.entry(target.clone()).or_insert_with(|| {
                let text = docs
                    .iter()
                    .find(|d| d.path == target)
                    .map(|d| d.text.clone())
                    .unwrap_or_else(|| expand_includes(&target, &mut Vec::new()));
                heading_ids(&text)
            });
            if !ids.contains(fragment) {
                errors.push(format!("{at}: {} has no heading `#{fragment}`", target.display()));
            }
        }
    }
    errors
}

fn markdown_under(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().path()).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            markdown_under(&p, out);
        } else if p.extension().is_some_and(|e| e == "md") {
            out.push(p);
        }
    }
}

#[test]
fn every_relative_link_and_anchor_resolves() {
    let root = root();
    let book = root.join("docs/src");
    let mut paths: Vec<PathBuf> =
        ["README.md", "ARCHITECTURE.md", "CHANGELOG.md"].iter().map(|p| root.join(p)).filter(|p| p.is_file()).collect();
    markdown_under(&book, &mut paths);
    let mut errors = Vec::new();
    let docs: Vec<Doc> = paths.iter().map(|p| Doc { path: p.clone(), text: expand_includes(p, &mut errors) }).collect();
    assert!(docs.len() > 20, "found only {} Markdown files", docs.len());
    errors.extend(check(&docs, &book));
    assert!(errors.is_empty(), "{} broken links:\n{}", errors.len(), errors.join("\n"));
}

#[test]
fn every_chapter_is_in_the_summary() {
    let book = root().join("docs/src");
    let summary = std::fs::read_to_string(book.join("SUMMARY.md")).unwrap();
    let listed: BTreeSet<PathBuf> = prose_lines(&summary)
        .iter()
        .flat_map(|l| links_in(l))
        .map(|d| normalize(&book.join(d.split('#').next().unwrap())))
        .collect();
    let mut chapters = Vec::new();
    markdown_under(&book, &mut chapters);
    let missing: Vec<String> = chapters
        .iter()
        .filter(|p| p.file_name().unwrap() != "SUMMARY.md" && !listed.contains(*p))
        .map(|p| p.display().to_string())
        .collect();
    assert!(missing.is_empty(), "chapters the book does not list in docs/src/SUMMARY.md: {missing:?}");
}

/// The checker finds what it is for: a missing file, a missing heading, a link out of the book;
/// and passes a good link, a code span and a code block.
#[test]
fn the_checker_catches_broken_links() {
    let dir = std::env::temp_dir().join(format!("windmpc-doc-links-{}", std::process::id()));
    let book = dir.join("src");
    std::fs::create_dir_all(&book).unwrap();
    std::fs::write(book.join("a.md"), "# Title\n\n## The `sitl`: what it models\n").unwrap();
    std::fs::write(dir.join("outside.md"), "# Out\n").unwrap();
    let doc = |text: &str| Doc { path: book.join("b.md"), text: text.to_string() };
    let good = doc(
        "See [a](a.md#the-sitl-what-it-models) and [top](a.md#title), `[x](nope.md)`.\n\n    [y](nope.md)\n\n```\n[z](nope.md)\n```\n",
    );
    assert_eq!(check(&[good], &book), Vec::<String>::new());
    let bad = doc("[a](missing.md) and [b](a.md#no-such-heading) and [c](../outside.md)\n[d]: gone.md\n");
    let errors = check(&[bad], &book);
    assert_eq!(errors.len(), 4, "{errors:#?}");
    assert!(errors[0].contains("no such file"), "{}", errors[0]);
    assert!(errors[1].contains("no heading `#no-such-heading`"), "{}", errors[1]);
    assert!(errors[2].contains("outside the guide"), "{}", errors[2]);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The dotted keys of a TOML file, read line by line: `[table]` headers and `key = value` lines,
/// commented-out ones included when `commented` (the deployed fly config shows its optional
/// fields as `# key = value`). A `pitot_profiles.NAME` table counts as `pitot_profiles.NAME`.
fn toml_keys(text: &str, commented: bool) -> Vec<String> {
    let mut keys = Vec::new();
    let mut table = String::new();
    for line in text.lines() {
        let mut l = line.trim();
        if commented && let Some(rest) = l.strip_prefix('#') {
            l = rest.trim();
        } else if l.starts_with('#') {
            continue;
        }
        if l.starts_with('[') && l.ends_with(']') && !l.contains('=') {
            table = l.trim_matches(['[', ']']).trim().to_string();
            if table.starts_with("pitot_profiles.") {
                table = "pitot_profiles.NAME".into();
            }
            continue;
        }
        let Some((key, _)) = l.split_once(" = ") else { continue };
        let key = key.trim();
        if key.is_empty() || !key.chars().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_') {
            continue;
        }
        keys.push(if table.is_empty() { key.to_string() } else { format!("{table}.{key}") });
    }
    keys.dedup();
    keys
}

fn missing_from(reference: &str, keys: &[String]) -> Vec<String> {
    let text = std::fs::read_to_string(root().join(reference)).unwrap();
    keys.iter().filter(|k| !text.contains(&format!("`{k}`"))).cloned().collect()
}

/// Every field of the deployed fly config has its row in the fly-config reference.
#[test]
fn the_fly_config_reference_lists_every_field() {
    let text = std::fs::read_to_string(root().join("runtime/deploy/windmpc.toml")).unwrap();
    let keys = toml_keys(&text, true);
    assert!(keys.len() >= 35 && keys.contains(&"signing.key_file".to_string()), "{keys:?}");
    let missing = missing_from("docs/src/reference/fly-config.md", &keys);
    assert!(
        missing.is_empty(),
        "docs/src/reference/fly-config.md lacks these fields of runtime/deploy/windmpc.toml: {missing:?}"
    );
}

/// Every field of both model files has its row in the model-file reference.
#[test]
fn the_model_file_reference_lists_every_field() {
    for file in ["models/s500.toml", "models/hexa.toml"] {
        let text = std::fs::read_to_string(root().join(file)).unwrap();
        let keys = toml_keys(&text, false);
        assert!(keys.len() > 90 && keys.contains(&"simulator.aero.hub_height".to_string()), "{file}: {keys:?}");
        let missing = missing_from("docs/src/reference/model-file.md", &keys);
        assert!(missing.is_empty(), "docs/src/reference/model-file.md lacks these fields of {file}: {missing:?}");
    }
}
