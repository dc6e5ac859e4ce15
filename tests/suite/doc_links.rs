//! Every relative link of README.md and docs/*.md (`[text](path)` and `![alt](path)`) points
//! to a file of the repository, and every `#anchor` into a Markdown file to one of its headings.

use crate::common::root;
use std::path::Path;

/// The targets of the Markdown links of `text`, outside code (fences and backticks).
fn links(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut fenced = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced || line.starts_with("    ") {
            continue;
        }
        let mut rest = line;
        while let Some(at) = rest.find("](") {
            let after = &rest[at + 2..];
            let Some(end) = after.find(')') else { break };
            out.push(after[..end].to_string());
            rest = &after[end..];
        }
    }
    out
}

/// GitHub's anchor of a heading: lower case, spaces to `-`, punctuation but `-` and `_` dropped.
fn anchor(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
            _ => None,
        })
        .collect()
}

fn check(doc: &Path, problems: &mut Vec<String>) {
    let text = std::fs::read_to_string(doc).unwrap();
    let name = doc.strip_prefix(root()).unwrap().display().to_string();
    for link in links(&text) {
        if link.contains("://") || link.starts_with("mailto:") {
            continue;
        }
        let (path, fragment) = match link.split_once('#') {
            Some((p, f)) => (p, Some(f)),
            None => (link.as_str(), None),
        };
        let target = if path.is_empty() {
            doc.to_path_buf()
        } else {
            doc.parent().unwrap().join(path)
        };
        if !target.exists() {
            problems.push(format!("{name}: `{link}`: no such file"));
            continue;
        }
        if let (Some(fragment), Some("md")) =
            (fragment, target.extension().and_then(|e| e.to_str()))
        {
            let headings = std::fs::read_to_string(&target).unwrap();
            let found = headings
                .lines()
                .filter_map(|l| l.strip_prefix('#'))
                .map(|l| anchor(l.trim_start_matches('#')))
                .any(|a| a == fragment);
            if !found {
                problems.push(format!("{name}: `{link}`: no such heading"));
            }
        }
    }
}

#[test]
fn every_relative_link_of_the_documentation_resolves() {
    let mut docs = vec![root().join("README.md")];
    for e in std::fs::read_dir(root().join("docs")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|e| e == "md") {
            docs.push(p);
        }
    }
    let mut problems = Vec::new();
    for doc in &docs {
        check(doc, &mut problems);
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn links_and_anchors_are_read_as_github_does() {
    let text = "See [a](docs/a.md) and ![b](img.png).\n```\n[c](no.md)\n```\n    [d](no.md)\n";
    assert_eq!(links(text), vec!["docs/a.md", "img.png"]);
    assert_eq!(anchor(" Adding a controller"), "adding-a-controller");
    assert_eq!(anchor(" `[slider]`"), "slider");
}
