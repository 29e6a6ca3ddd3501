//! `cargo xtask protocol-size`: each protocol's loss against the number of disks, pooled
//! from the runs CSVs that `cargo xtask protocol` writes (one per size and preparation).
//!
//! The question it answers is the one the protocol study leaves open at any one size:
//! does a protocol's ΔE % stay put as N grows to the paper's 80,000, or fall (FIRE's
//! falls like 1/N)? Each CSV's name gives its N, pressure and preparation
//! (`protocol-n{N}[-p{P}][-{variant}]-runs.csv`, as written to `target/paper/` or
//! committed to `docs/figures/` without the `-p0.41`), so no column is added to the
//! runs files. A protocol is a (group, preparation) pair: the same group on packings
//! prepared differently is two protocols.
//!
//! Writes `target/paper/protocol-size.{md,csv,png,svg}`: per protocol, ε and N the mean ±
//! standard error of ΔE % and the seeds behind it, the ratio of the largest size's mean
//! to the smallest's and the paper's value at N = 80,000 (the table and the figure); the
//! CSV adds ΔP %.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;

use crate::protocol::{RunRow, mean_se, parse_runs};

/// Arguments of `cargo xtask protocol-size`.
#[derive(clap::Args, Debug)]
pub struct SizeArgs {
    /// Runs CSVs of `cargo xtask protocol`, comma-separated; N, P and the preparation are
    /// read from each file's name. Default: every `docs/figures/protocol-n*-runs.csv`.
    #[arg(long, value_delimiter = ',')]
    pub runs: Vec<PathBuf>,
    /// Inflations ε to tabulate and plot.
    #[arg(long, value_delimiter = ',', default_value = "0.05,0.25")]
    pub inflations: Vec<f64>,
}

/// What a runs file's name says about its study.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Study {
    pub n: usize,
    pub pressure: f64,
    /// The preparation variant (`""` for FIRE from random placement, the plain wall).
    pub variant: String,
}

/// Parse `protocol-n{N}[-p{P}][-{variant}]-runs.csv`. `protocol-runs.csv` (the default
/// study's stem) is N = 10,000 at P = 0.41.
pub(crate) fn parse_name(path: &Path) -> anyhow::Result<Study> {
    let name = path
        .file_name()
        .and_then(|s| s.to_str())
        .with_context(|| format!("{}: not a file name", path.display()))?;
    let bad = || {
        anyhow::anyhow!(
            "{name}: not the name of a protocol study's runs file; expected protocol-n{{N}}[-p{{P}}][-{{preparation}}]-runs.csv (rename it, or give N in the name)"
        )
    };
    let stem = name.strip_suffix("-runs.csv").ok_or_else(bad)?;
    if stem == "protocol" {
        return Ok(Study {
            n: 10_000,
            pressure: 0.41,
            variant: String::new(),
        });
    }
    let rest = stem.strip_prefix("protocol-n").ok_or_else(bad)?;
    let digits = rest.bytes().take_while(u8::is_ascii_digit).count();
    let n: usize = rest[..digits].parse().map_err(|_| bad())?;
    let mut rest = &rest[digits..];
    let mut pressure = 0.41;
    if let Some(p) = rest.strip_prefix("-p") {
        let len = p
            .find(|c: char| !(c.is_ascii_digit() || c == '.'))
            .unwrap_or(p.len());
        pressure = p[..len].parse().map_err(|_| bad())?;
        rest = &p[len..];
    }
    let variant = rest.strip_prefix('-').unwrap_or(rest).to_string();
    if !rest.is_empty() && !rest.starts_with('-') {
        return Err(bad());
    }
    Ok(Study {
        n,
        pressure,
        variant,
    })
}

/// A protocol's label: the group, and the preparation when it is not the plain one.
fn label(group: &str, s: &Study) -> String {
    let mut l = group.to_string();
    if !s.variant.is_empty() {
        let _ = write!(l, " [{}]", s.variant);
    }
    if s.pressure != 0.41 {
        let _ = write!(l, " (P = {})", s.pressure);
    }
    l
}

/// Runs pooled by (protocol, ε, N).
type Pool = BTreeMap<(String, u64, usize), Vec<RunRow>>;

/// The paper's ΔE % for a protocol's row: its table's at P = 0.41; at P = 30 only its
/// statement that ΔE/E_b ~ 10⁻⁵ (so ~0.001 %); none at other pressures.
fn paper_cell(pressure: f64, eps: u64, paper: &[crate::paper::PaperRow]) -> String {
    if pressure == 0.41 {
        paper
            .iter()
            .find(|r| eps_key(r.epsilon()) == eps)
            .map_or("–".to_string(), |r| format!("{:.2}", r.delta_e_percent))
    } else if pressure == 30.0 {
        "~0.001 (ΔE/E_b ~ 10⁻⁵)".to_string()
    } else {
        "–".to_string()
    }
}

fn eps_key(eps: f64) -> u64 {
    (eps * 1e6).round() as u64
}

/// The runs pooled, and each protocol label's pressure.
pub(crate) fn pool(files: &[(Study, Vec<RunRow>)]) -> (Pool, BTreeMap<String, f64>) {
    let mut pool: Pool = BTreeMap::new();
    let mut pressure = BTreeMap::new();
    for (study, rows) in files {
        for r in rows {
            let l = label(&r.group, study);
            pressure.insert(l.clone(), study.pressure);
            pool.entry((l, eps_key(r.eps), study.n))
                .or_default()
                .push(r.clone());
        }
    }
    (pool, pressure)
}

fn cell(rows: &[RunRow], f: fn(&RunRow) -> f64) -> String {
    let v: Vec<f64> = rows.iter().map(f).collect();
    let (m, se, k) = mean_se(&v);
    match k {
        0 => "–".into(),
        1 => format!("{m:.2} (1)"),
        _ => format!("{m:.2} ± {se:.2} ({k})"),
    }
}

/// The markdown table: one row per (protocol, ε), one column per N, then the ratio of
/// the largest size's mean to the smallest's.
pub(crate) fn table(
    (pool, pressure): &(Pool, BTreeMap<String, f64>),
    inflations: &[f64],
    paper: &[crate::paper::PaperRow],
) -> String {
    let mut sizes: Vec<usize> = pool.keys().map(|k| k.2).collect();
    sizes.sort_unstable();
    sizes.dedup();
    let mut md = String::from("| protocol [preparation] | ε |");
    for n in &sizes {
        let _ = write!(md, " ΔE % at N = {n} |");
    }
    md.push_str(" largest N / smallest N | paper (N = 80,000; at P = 0.41 its table) |\n|---|---|");
    for _ in 0..sizes.len() + 2 {
        md.push_str("---|");
    }
    md.push('\n');
    let mut labels: Vec<&String> = pool.keys().map(|k| &k.0).collect();
    labels.dedup();
    for l in labels {
        for &eps in inflations {
            let e = eps_key(eps);
            let at: Vec<(usize, &Vec<RunRow>)> = sizes
                .iter()
                .filter_map(|&n| pool.get(&(l.clone(), e, n)).map(|r| (n, r)))
                .collect();
            if at.is_empty() {
                continue;
            }
            let _ = write!(md, "| {l} | {eps} |");
            for n in &sizes {
                let c = pool
                    .get(&(l.clone(), e, *n))
                    .map_or("–".to_string(), |r| cell(r, |r| r.delta_e_percent));
                let _ = write!(md, " {c} |");
            }
            let mean =
                |r: &[RunRow]| mean_se(&r.iter().map(|r| r.delta_e_percent).collect::<Vec<_>>()).0;
            let ratio = if at.len() >= 2 {
                let (first, last) = (at[0], at[at.len() - 1]);
                format!(
                    "{:.2} ({} → {})",
                    mean(last.1) / mean(first.1),
                    first.0,
                    last.0
                )
            } else {
                "–".into()
            };
            let p = paper_cell(pressure.get(l).copied().unwrap_or(0.41), e, paper);
            let _ = writeln!(md, " {ratio} | {p} |");
        }
    }
    md
}

fn csv(pool: &Pool) -> String {
    let mut s = String::from(
        "protocol,inflation,n,seeds,delta_e_percent_mean,delta_e_percent_se,delta_p_percent_mean,delta_p_percent_se\n",
    );
    for ((l, e, n), rows) in pool {
        let de = mean_se(&rows.iter().map(|r| r.delta_e_percent).collect::<Vec<_>>());
        let dp = mean_se(&rows.iter().map(|r| r.delta_p_percent).collect::<Vec<_>>());
        let _ = writeln!(
            s,
            "\"{l}\",{},{n},{},{},{},{},{}",
            *e as f64 / 1e6,
            de.2,
            de.0,
            de.1,
            dp.0,
            dp.1
        );
    }
    s
}

/// One panel per ε: ΔE % against log₁₀ N, one series per protocol measured at two
/// sizes or more, and the paper's value at N = 80,000.
fn panels(
    pool: &Pool,
    inflations: &[f64],
    paper: &[crate::paper::PaperRow],
) -> Vec<amorph_plot::Panel> {
    use amorph_plot::{Panel, Series};
    let mut out = Vec::new();
    for (k, &eps) in inflations.iter().enumerate() {
        let e = eps_key(eps);
        let mut by_label: BTreeMap<&str, Vec<(usize, &Vec<RunRow>)>> = BTreeMap::new();
        for ((l, ek, n), rows) in pool {
            if *ek == e {
                by_label.entry(l).or_default().push((*n, rows));
            }
        }
        let mut points = Vec::new();
        for (l, at) in by_label.into_iter().filter(|(_, at)| at.len() >= 2) {
            let (mut x, mut y, mut err) = (Vec::new(), Vec::new(), Vec::new());
            for (n, rows) in at {
                let (m, se, _) =
                    mean_se(&rows.iter().map(|r| r.delta_e_percent).collect::<Vec<_>>());
                x.push((n as f64).log10());
                y.push(m);
                err.push(if se.is_finite() { se } else { 0.0 });
            }
            points.push(Series::with_err(l, x, y, err));
        }
        if let Some(p) = paper.iter().find(|r| eps_key(r.epsilon()) == e) {
            points.push(Series::new(
                "paper",
                vec![80_000f64.log10()],
                vec![p.delta_e_percent],
            ));
        }
        if points.is_empty() {
            continue;
        }
        out.push(Panel {
            title: format!("({}) ε = {eps}", (b'a' + k as u8) as char),
            x_label: "log₁₀ N".into(),
            y_label: "ΔE % (mean ± standard error over seeds)".into(),
            points,
            lines: Vec::new(),
        });
    }
    out
}

/// Run `cargo xtask protocol-size`.
pub fn run(args: &SizeArgs) -> anyhow::Result<()> {
    let root = crate::root();
    let files: Vec<PathBuf> = if args.runs.is_empty() {
        let dir = root.join("docs/figures");
        let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
            .with_context(|| format!("reading {}", dir.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.file_name()
                    .and_then(|s| s.to_str())
                    .is_some_and(|s| s.starts_with("protocol-n") && s.ends_with("-runs.csv"))
            })
            .collect();
        v.sort();
        v
    } else {
        args.runs.clone()
    };
    anyhow::ensure!(
        !files.is_empty(),
        "no runs CSVs: give --runs, or commit protocol-n{{N}}-…-runs.csv files to docs/figures"
    );
    let mut loaded = Vec::new();
    for f in &files {
        let study = parse_name(f)?;
        let text =
            std::fs::read_to_string(f).with_context(|| format!("reading {}", f.display()))?;
        let rows = parse_runs(&text).with_context(|| format!("in {}", f.display()))?;
        loaded.push((study, rows));
    }
    let pooled = pool(&loaded);
    let paper = crate::paper::paper_table(&root)?;
    let mut md = format!(
        "# ΔE % against N, per protocol (mean ± standard error, seeds in brackets)\n\nFrom: {}\n\n",
        files
            .iter()
            .map(|f| f
                .file_name()
                .unwrap_or_default()
                .to_string_lossy()
                .into_owned())
            .collect::<Vec<_>>()
            .join(", ")
    );
    md.push_str(&table(&pooled, &args.inflations, &paper));
    let out = root.join("target/paper");
    std::fs::create_dir_all(&out)?;
    amorph_io::write_atomic(&out.join("protocol-size.md"), md.as_bytes())?;
    amorph_io::write_atomic(&out.join("protocol-size.csv"), csv(&pooled.0).as_bytes())?;
    let panels = panels(&pooled.0, &args.inflations, &paper);
    if !panels.is_empty() {
        amorph_plot::plot_panels(&out.join("protocol-size"), &panels, panels.len().min(2))?;
    }
    println!("{md}");
    println!(
        "wrote {}/protocol-size.{{md,csv{}}}",
        out.display(),
        if panels.is_empty() { "" } else { ",png,svg" }
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_give_size_pressure_and_preparation() {
        let s = |n: &str| parse_name(Path::new(n));
        assert_eq!(
            s("docs/figures/protocol-n10000-compress-dem-wall5-dt5e-4-runs.csv").unwrap(),
            Study {
                n: 10_000,
                pressure: 0.41,
                variant: "compress-dem-wall5-dt5e-4".into()
            }
        );
        assert_eq!(
            s("protocol-n80000-p30-runs.csv").unwrap(),
            Study {
                n: 80_000,
                pressure: 30.0,
                variant: String::new()
            }
        );
        assert_eq!(
            s("protocol-n3000-p0.41-compress-dem-wall5-runs.csv").unwrap(),
            Study {
                n: 3000,
                pressure: 0.41,
                variant: "compress-dem-wall5".into()
            }
        );
        assert_eq!(s("protocol-runs.csv").unwrap().n, 10_000);
        for bad in [
            "protocol-n80000.csv",
            "runs.csv",
            "protocol-nX-runs.csv",
            "protocol-n10x-runs.csv",
        ] {
            let e = s(bad).unwrap_err().to_string();
            assert!(e.contains("expected protocol-n{N}"), "{bad}: {e}");
        }
    }

    #[test]
    fn pooled_by_protocol_and_size_with_the_ratio() {
        let row = |group: &str, seed: u64, eps: f64, de: f64| {
            let line = format!("{group},{seed},{eps},{de},1,1,1,0.4,0.2,0.1,3,1,0.01,0,10,0,1");
            parse_runs(&format!("{}\n{line}\n", crate::protocol::RUNS_HEADER))
                .unwrap()
                .remove(0)
        };
        let small = Study {
            n: 10_000,
            pressure: 0.41,
            variant: String::new(),
        };
        let big = Study {
            n: 80_000,
            ..small.clone()
        };
        let paper = crate::paper::paper_table(&crate::root()).unwrap();
        let prepared = Study {
            variant: "compress".into(),
            ..small.clone()
        };
        let files = vec![
            (
                small,
                vec![row("fire", 1, 0.05, 2.0), row("fire", 2, 0.05, 4.0)],
            ),
            (
                big.clone(),
                vec![row("fire", 1, 0.05, 0.5), row("fire", 2, 0.05, 1.5)],
            ),
            (prepared, vec![row("fire", 1, 0.05, 9.0)]),
            (
                Study {
                    pressure: 30.0,
                    ..big
                },
                vec![row("fire", 1, 0.05, 0.01)],
            ),
        ];
        let p = pool(&files);
        assert_eq!(p.0.len(), 4, "{:?}", p.0.keys().collect::<Vec<_>>());
        let md = table(&p, &[0.05], &[]);
        // fire: 3.00 ± 1.00 at 10,000, 1.00 ± 0.50 at 80,000: ratio 1/3
        let line = md.lines().find(|l| l.starts_with("| fire |")).unwrap();
        assert!(
            line.contains("3.00 ± 1.00 (2)") && line.contains("1.00 ± 0.50 (2)"),
            "{line}"
        );
        assert!(line.contains("0.33 (10000 → 80000)"), "{line}");
        let other = md
            .lines()
            .find(|l| l.starts_with("| fire [compress] |"))
            .unwrap();
        assert!(
            other.contains("9.00 (1)") && other.contains("| – |"),
            "{other}"
        );
        // the paper's column: its table at P = 0.41, its ΔE/E_b ~ 10⁻⁵ at P = 30 (the
        // table's 7.94 there was a P = 0.41 number beside a P = 30 run)
        let md = table(&p, &[0.05], &paper);
        let at = |start: &str| {
            md.lines()
                .find(|l| l.starts_with(start))
                .unwrap()
                .to_string()
        };
        assert!(at("| fire | 0.05 |").ends_with("| 7.94 |"), "{md}");
        let p30 = at("| fire (P = 30) | 0.05 |");
        assert!(
            p30.contains("0.01 (1)") && p30.ends_with("| ~0.001 (ΔE/E_b ~ 10⁻⁵) |"),
            "{p30}"
        );
    }
}
