//! The docs hold together: every `physics.md §n` cited in the code names a heading of
//! docs/physics.md, and no doc or comment points outside the repository.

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

/// Section numbers ("2", "2.1", …) of the `##`/`###` headings of docs/physics.md.
fn sections() -> Vec<String> {
    let text = std::fs::read_to_string(root().join("docs/physics.md")).unwrap();
    text.lines()
        .filter_map(|l| l.strip_prefix("### ").or_else(|| l.strip_prefix("## ")))
        .filter_map(|l| l.split_whitespace().next())
        .map(|n| n.trim_end_matches('.').to_string())
        .filter(|n| n.chars().next().is_some_and(|c| c.is_ascii_digit()))
        .collect()
}

#[test]
fn every_physics_md_section_cited_in_code_exists() {
    let secs = sections();
    assert!(secs.len() > 10, "headings not found: {secs:?}");
    let mut files = Vec::new();
    for d in ["crates", "xtask", "tests"] {
        rust_files(&root().join(d), &mut files);
    }
    let mut bad = Vec::new();
    let mut cited = 0;
    for f in files.iter().filter(|f| !f.ends_with("tests/tests/docs.rs")) {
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

#[test]
fn docs_stand_alone() {
    let mut files = vec![root().join("README.md"), root().join("ARCHITECTURE.md")];
    for e in std::fs::read_dir(root().join("docs")).unwrap() {
        files.push(e.unwrap().path());
    }
    for d in ["crates", "xtask", "tests"] {
        rust_files(&root().join(d), &mut files);
    }
    let needle = ["shared/", "spec/"].concat();
    let hits: Vec<String> = files
        .iter()
        .filter(|f| !f.ends_with("tests/tests/docs.rs"))
        .filter(|f| std::fs::read_to_string(f).unwrap().contains(&needle))
        .map(|f| f.display().to_string())
        .collect();
    assert!(
        hits.is_empty(),
        "these point at files outside the repository: {hits:?}"
    );
}
