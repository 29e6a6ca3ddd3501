//! The docs hold together: every `physics.md §n` cited in the code or in a tracked
//! Markdown file names a heading of docs/physics.md, and no doc or comment points outside
//! the repository (into `shared/` or `spec/`).

use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            if p.file_name().is_some_and(|n| n != "target") {
                rust_files(&p, out);
            }
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// Every Markdown file git tracks in the repository (falling back to every `.md` file in
/// the tree, outside `target/` and hidden directories, where git or its metadata is absent).
fn markdown_files() -> Vec<PathBuf> {
    let root = root();
    let tracked = std::process::Command::new("git")
        .args(["ls-files", "-z", "--", "*.md"])
        .current_dir(&root)
        .output()
        .ok()
        .filter(|o| o.status.success());
    if let Some(o) = tracked {
        let files: Vec<PathBuf> = o
            .stdout
            .split(|&b| b == 0)
            .filter(|p| !p.is_empty())
            .map(|p| root.join(String::from_utf8_lossy(p).as_ref()))
            .filter(|p| p.is_file())
            .collect();
        if !files.is_empty() {
            return files;
        }
    }
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            if p.is_dir() {
                if name != "target" && !name.starts_with('.') {
                    walk(&p, out);
                }
            } else if name.ends_with(".md") {
                out.push(p);
            }
        }
    }
    let mut out = Vec::new();
    walk(&root, &mut out);
    out
}

/// The code and the docs: every Rust file under crates/, xtask/ and tests/ and every
/// tracked Markdown file, except this test (which names what it looks for).
fn scanned_files() -> Vec<PathBuf> {
    let mut files = markdown_files();
    for d in ["crates", "xtask", "tests"] {
        rust_files(&root().join(d), &mut files);
    }
    files.retain(|f| !f.ends_with("tests/tests/docs.rs"));
    files
}

/// Section numbers ("2", "2.1", …) of the `##`/`###` headings of docs/physics.md.
fn sections() -> Vec<String> {
    headings().into_iter().map(|(n, _)| n).collect()
}

/// The numbered `##`/`###` headings of docs/physics.md: (number, title).
fn headings() -> Vec<(String, String)> {
    let text = std::fs::read_to_string(root().join("docs/physics.md")).unwrap();
    text.lines()
        .filter_map(|l| l.strip_prefix("### ").or_else(|| l.strip_prefix("## ")))
        .filter_map(|l| {
            let (n, title) = l.split_once(' ')?;
            Some((
                n.trim_end_matches('.').to_string(),
                title.trim().to_string(),
            ))
        })
        .filter(|(n, _)| n.chars().next().is_some_and(|c| c.is_ascii_digit()))
        .collect()
}

#[test]
fn every_physics_md_section_cited_exists() {
    let secs = sections();
    let titles = headings();
    assert!(secs.len() > 10, "headings not found: {secs:?}");
    let files = scanned_files();
    assert!(
        files.iter().any(|f| f.ends_with("data/paper/README.md")),
        "the Markdown files are not all scanned"
    );
    let mut bad = Vec::new();
    let mut cited = 0;
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        for (ln, line) in text.lines().enumerate() {
            let mut rest = line;
            while let Some(i) = rest.find("physics.md §") {
                rest = &rest[i + "physics.md §".len()..];
                let num: String = rest
                    .chars()
                    .take_while(|c| c.is_ascii_digit() || *c == '.')
                    .collect();
                let num = num.trim_end_matches('.').to_string();
                cited += 1;
                if !secs.contains(&num) {
                    bad.push(format!("{}:{}: §{num}", f.display(), ln + 1));
                }
                // a quoted heading after the number (`§4, "The cycle …"`) must be its title
                let after = &rest[num.len()..];
                if let Some(q) = after
                    .strip_prefix(", \"")
                    .or_else(|| after.strip_prefix(" (\""))
                    .and_then(|q| q.split_once('"'))
                    .map(|(q, _)| q)
                {
                    let title = titles.iter().find(|(n, _)| *n == num).map(|(_, t)| t);
                    if title.is_none_or(|t| t != q) {
                        bad.push(format!(
                            "{}:{}: §{num} is titled {title:?}, not {q:?}",
                            f.display(),
                            ln + 1
                        ));
                    }
                }
            }
        }
    }
    assert!(
        cited > 20,
        "only {cited} citations found: the scan is broken"
    );
    assert!(
        bad.is_empty(),
        "citations of missing sections of docs/physics.md:\n{}",
        bad.join("\n")
    );
}

/// Where `text` points into a directory `dir` ("shared/", "spec/") as a path, i.e. with
/// no letter, digit, `_` or `-` right before it: the byte offsets.
fn pointers(text: &str, dir: &str) -> Vec<usize> {
    text.match_indices(dir)
        .filter(|&(i, _)| {
            text[..i]
                .chars()
                .next_back()
                .is_none_or(|c| !(c.is_alphanumeric() || c == '_' || c == '-'))
        })
        .map(|(i, _)| i)
        .collect()
}

#[test]
fn docs_stand_alone() {
    // spelt in pieces so that this file does not match itself
    let dirs = [["sha", "red/"].concat(), ["sp", "ec/"].concat()];
    assert_eq!(pointers("see shared/x and (spec/y)", &dirs[0]), vec![4]);
    assert_eq!(pointers("see (spec/y), unshared/z", &dirs[1]), vec![5]);
    let mut hits = Vec::new();
    for f in scanned_files() {
        let text = std::fs::read_to_string(&f).unwrap();
        for (ln, line) in text.lines().enumerate() {
            if dirs.iter().any(|dir| !pointers(line, dir).is_empty()) {
                hits.push(format!("{}:{}: {}", f.display(), ln + 1, line.trim()));
            }
        }
    }
    assert!(
        hits.is_empty(),
        "these point at files outside the repository:\n{}",
        hits.join("\n")
    );
}
