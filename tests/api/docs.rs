//! Relative links in README.md and docs/ point at files (and headings) that exist.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Markdown files to check: README.md and every .md file under docs/ (if there is one).
fn documents(root: &Path) -> Vec<PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "md") {
                out.push(p);
            }
        }
    }
    let mut files = vec![root.join("README.md")];
    walk(&root.join("docs"), &mut files);
    files.sort();
    files
}

/// The lines outside fenced code blocks, with inline code spans blanked if `blank_code`.
fn prose_lines(text: &str, blank_code: bool) -> Vec<String> {
    let mut out = Vec::new();
    let mut fence: Option<String> = None;
    for line in text.lines() {
        let t = line.trim_start();
        let marker: String = t.chars().take_while(|&c| c == '`' || c == '~').collect();
        if marker.len() >= 3 && marker.chars().all(|c| c == marker.chars().next().unwrap()) {
            match &fence {
                None => {
                    fence = Some(marker);
                    continue;
                }
                Some(open) if marker.starts_with(open.as_str()) => {
                    fence = None;
                    continue;
                }
                Some(_) => {}
            }
        }
        if fence.is_some() {
            continue;
        }
        if !blank_code {
            out.push(line.to_string());
            continue;
        }
        // Blank `code spans` (a link inside one is not a link).
        let mut s = String::with_capacity(line.len());
        let mut in_code = false;
        for c in line.chars() {
            if c == '`' {
                in_code = !in_code;
                s.push(' ');
            } else {
                s.push(if in_code { ' ' } else { c });
            }
        }
        out.push(s);
    }
    out
}

/// Targets of the inline links `[text](target)` and images `![alt](target)` in `text`.
fn link_targets(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    for line in prose_lines(text, true) {
        let mut rest = line.as_str();
        while let Some(i) = rest.find("](") {
            let after = &rest[i + 2..];
            // The target ends at the matching parenthesis (targets may hold balanced ones).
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
            // Drop an optional title: [text](target "title").
            let target = if let Some(t) = inner.strip_prefix('<') {
                t.split('>').next().unwrap_or("")
            } else {
                inner.split_whitespace().next().unwrap_or("")
            };
            out.push(target.to_string());
            rest = &after[end..];
        }
    }
    out
}

/// The anchor GitHub generates for a heading: lower case, punctuation dropped (letters, digits,
/// `-` and `_` kept), spaces to hyphens.
fn github_anchor(heading: &str) -> String {
    // Links in headings contribute their text only.
    let mut text = String::new();
    let mut rest = heading;
    while let Some(i) = rest.find("](") {
        text.push_str(&rest[..i]);
        let after = &rest[i + 2..];
        rest = after.find(')').map_or("", |e| &after[e + 1..]);
    }
    text.push_str(rest);
    text.trim()
        .to_lowercase()
        .chars()
        .filter(|c| c.is_alphanumeric() || matches!(c, '-' | '_' | ' '))
        .map(|c| if c == ' ' { '-' } else { c })
        .collect()
}

/// Every anchor the headings of a markdown text generate (repeats get -1, -2, ...).
fn anchors(text: &str) -> Vec<String> {
    let lines = prose_lines(text, false);
    let mut headings = Vec::new();
    for (k, line) in lines.iter().enumerate() {
        let t = line.trim_start();
        let hashes = t.chars().take_while(|&c| c == '#').count();
        if (1..=6).contains(&hashes) && t[hashes..].starts_with(' ') {
            headings.push(t[hashes..].trim().trim_end_matches('#').to_string());
        } else if k + 1 < lines.len()
            && !t.is_empty()
            && !lines[k + 1].trim().is_empty()
            && lines[k + 1].trim().chars().all(|c| c == '=' || c == '-')
            && lines[k + 1].trim().len() >= 2
        {
            // Setext heading: a text line underlined with === or ---.
            headings.push(t.trim().to_string());
        }
    }
    let mut seen: HashMap<String, usize> = HashMap::new();
    headings
        .iter()
        .map(|h| {
            let base = github_anchor(h);
            let n = seen.entry(base.clone()).or_insert(0);
            let anchor = if *n == 0 {
                base.clone()
            } else {
                format!("{base}-{n}")
            };
            *n += 1;
            anchor
        })
        .collect()
}

/// The broken relative links of `files`, as "file: target (why)"; `root` is the repository
/// root (targets starting with `/` are relative to it, as on GitHub).
fn broken_links(root: &Path, files: &[PathBuf]) -> Vec<String> {
    let mut broken = Vec::new();
    for file in files {
        let text = std::fs::read_to_string(file)
            .unwrap_or_else(|e| panic!("cannot read {}: {e}", file.display()));
        let name = file
            .strip_prefix(root)
            .unwrap_or(file)
            .display()
            .to_string();
        for target in link_targets(&text) {
            let lower = target.to_ascii_lowercase();
            if target.is_empty()
                || target.starts_with('#')
                || lower.starts_with("http://")
                || lower.starts_with("https://")
                || lower.starts_with("mailto:")
            {
                continue;
            }
            let (path, anchor) = match target.split_once('#') {
                Some((p, a)) => (p, Some(a)),
                None => (target.as_str(), None),
            };
            let path = path.split('?').next().unwrap().replace("%20", " ");
            let resolved = match path.strip_prefix('/') {
                Some(p) => root.join(p),
                None => file.parent().unwrap().join(&path),
            };
            if !resolved.exists() {
                broken.push(format!("{name}: {target} (no such file)"));
                continue;
            }
            if let Some(anchor) = anchor
                && resolved.extension().is_some_and(|x| x == "md")
            {
                let target_text = std::fs::read_to_string(&resolved).unwrap();
                if !anchors(&target_text).iter().any(|a| a == anchor) {
                    broken.push(format!("{name}: {target} (no heading with that anchor)"));
                }
            }
        }
    }
    broken
}

#[test]
fn relative_links_in_the_documentation_resolve() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let files = documents(root);
    assert!(files[0].ends_with("README.md") && files[0].exists());
    let broken = broken_links(root, &files);
    assert!(broken.is_empty(), "broken links:\n{}", broken.join("\n"));
}

#[test]
fn github_anchors_follow_githubs_rules() {
    assert_eq!(
        github_anchor("Live runs and streams"),
        "live-runs-and-streams"
    );
    assert_eq!(github_anchor("API summary"), "api-summary");
    assert_eq!(github_anchor("`cargo` & Co. (v2)"), "cargo--co-v2");
    assert_eq!(
        github_anchor("snake_case and kebab-case"),
        "snake_case-and-kebab-case"
    );
    assert_eq!(github_anchor("See [the model](model.md)!"), "see-the-model");
    assert_eq!(
        anchors("# A\n\n## A\n\n```\n# not a heading\n```\n\nB\n---\n"),
        vec!["a", "a-1", "b"]
    );
    assert_eq!(anchors("## `--rate` and *more*\n"), vec!["--rate-and-more"]);
}

#[test]
fn the_link_checker_finds_broken_links() {
    let dir = std::env::temp_dir().join(format!("gimbald-link-check-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("docs")).unwrap();
    std::fs::write(dir.join("docs/model.md"), "# Model\n\n## Free motion\n").unwrap();
    std::fs::write(dir.join("api.json"), "{}").unwrap();
    std::fs::write(
        dir.join("README.md"),
        "See [the model](docs/model.md), [free motion](docs/model.md#free-motion),\n\
         [the spec](api.json#anything), [root](/docs/model.md \"title\"), ![img](<api.json>),\n\
         [web](https://example.com/x.md), [mail](mailto:a@b.c), [here](#nowhere).\n\
         Broken: [gone](docs/gone.md), [bad anchor](docs/model.md#forced-motion).\n\
         `[in code](nope.md)`\n\n```\n[in a fence](nope.md)\n```\n",
    )
    .unwrap();
    let broken = broken_links(&dir, &documents(&dir));
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(
        broken,
        vec![
            "README.md: docs/gone.md (no such file)",
            "README.md: docs/model.md#forced-motion (no heading with that anchor)",
        ]
    );
}
