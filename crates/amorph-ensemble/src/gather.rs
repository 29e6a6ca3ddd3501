//! Gathering: the members' `results.json` pooled over seeds into `summary.json`,
//! `summary.csv` and `summary.md` (and the figure of `figure.rs`).
//!
//! Members are read through the JSON form of their results only (`rows[0]` and
//! `params`), so this module does not depend on the cycle's Rust types.

use std::fmt::Write as _;

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::EnsembleError;
use crate::plan::{Ensemble, Member};
use crate::status::{MemberState, member_state};

/// The quantities summarised: (name in summary.json, key in a results.json row).
pub const QUANTITIES: [(&str, &str); 6] = [
    ("delta_e_percent", "delta_e_percent"),
    ("delta_p_percent", "delta_p_percent"),
    ("kappa_e", "kappa_e"),
    ("kappa_o", "kappa_o"),
    ("chi2_dof", "chi2_dof"),
    // (ΔE/A) / (κo² I)
    ("dissipation_ratio", "ratio"),
];

/// Mean and standard error of one quantity over a group's members.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stat {
    /// Mean of the finite values; `None` if there are none.
    pub mean: Option<f64>,
    /// Standard error of the mean, s/√n with the sample standard deviation s (n − 1 in its
    /// denominator); `None` for fewer than 2 finite values.
    pub se: Option<f64>,
    /// How many members had a finite value (a failed fit gives NaN, null in JSON).
    pub n: usize,
}

impl Stat {
    /// The statistics of the finite values among `xs`.
    pub fn of(xs: &[f64]) -> Stat {
        let v: Vec<f64> = xs.iter().copied().filter(|x| x.is_finite()).collect();
        let n = v.len();
        if n == 0 {
            return Stat {
                mean: None,
                se: None,
                n,
            };
        }
        let mean = v.iter().sum::<f64>() / n as f64;
        let se = (n >= 2).then(|| {
            let ss: f64 = v.iter().map(|x| (x - mean) * (x - mean)).sum();
            (ss / (n - 1) as f64).sqrt() / (n as f64).sqrt()
        });
        Stat {
            mean: Some(mean),
            se,
            n,
        }
    }
}

/// One point of the product, its seeds pooled. For each quantity q of [`QUANTITIES`]:
/// `q_mean`, `q_se` (null when fewer than two members have a finite value) and `q_n`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Group {
    /// Number of mobile disks.
    pub n: usize,
    /// Central disk radius.
    pub r_in: f64,
    /// Target pressure.
    pub pressure: f64,
    /// Inflation ε.
    pub inflation: f64,
    /// The dynamics' name in the spec.
    pub dynamics: String,
    /// Cycles per member.
    pub cycles: u64,
    /// Members pooled (done members of this point).
    pub members: usize,
    /// Members of this point in the plan.
    pub members_planned: usize,
    /// Seeds pooled.
    pub seeds: Vec<u64>,
    /// Mean of ΔE % = 100 (E_b − E_f)/E_b.
    pub delta_e_percent_mean: Option<f64>,
    /// Its standard error.
    pub delta_e_percent_se: Option<f64>,
    /// Members with a finite value.
    pub delta_e_percent_n: usize,
    /// Mean of ΔP % = 100 (P_b − P_f)/P_b.
    pub delta_p_percent_mean: Option<f64>,
    /// Its standard error.
    pub delta_p_percent_se: Option<f64>,
    /// Members with a finite value.
    pub delta_p_percent_n: usize,
    /// Mean of κe (inflation-leg fit).
    pub kappa_e_mean: Option<f64>,
    /// Its standard error.
    pub kappa_e_se: Option<f64>,
    /// Members with a finite value.
    pub kappa_e_n: usize,
    /// Mean of κo.
    pub kappa_o_mean: Option<f64>,
    /// Its standard error.
    pub kappa_o_se: Option<f64>,
    /// Members with a finite value.
    pub kappa_o_n: usize,
    /// Mean of χ²/dof of the inflation-leg fit.
    pub chi2_dof_mean: Option<f64>,
    /// Its standard error.
    pub chi2_dof_se: Option<f64>,
    /// Members with a finite value.
    pub chi2_dof_n: usize,
    /// Mean of (ΔE/A)/(κo² I) (the row's `ratio`).
    pub dissipation_ratio_mean: Option<f64>,
    /// Its standard error.
    pub dissipation_ratio_se: Option<f64>,
    /// Members with a finite value.
    pub dissipation_ratio_n: usize,
}

impl Group {
    /// The statistics of quantity `k` of [`QUANTITIES`].
    pub fn stat(&self, k: usize) -> Stat {
        let (mean, se, n) = match k {
            0 => (
                self.delta_e_percent_mean,
                self.delta_e_percent_se,
                self.delta_e_percent_n,
            ),
            1 => (
                self.delta_p_percent_mean,
                self.delta_p_percent_se,
                self.delta_p_percent_n,
            ),
            2 => (self.kappa_e_mean, self.kappa_e_se, self.kappa_e_n),
            3 => (self.kappa_o_mean, self.kappa_o_se, self.kappa_o_n),
            4 => (self.chi2_dof_mean, self.chi2_dof_se, self.chi2_dof_n),
            _ => (
                self.dissipation_ratio_mean,
                self.dissipation_ratio_se,
                self.dissipation_ratio_n,
            ),
        };
        Stat { mean, se, n }
    }
}

/// A member left out of the summary.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LeftOut {
    /// Its index.
    pub index: usize,
    /// Its directory name.
    pub name: String,
    /// missing, interrupted, running or failed.
    pub state: String,
    /// The error, for a failed member.
    pub error: Option<String>,
}

/// `summary.json`. Stable for scripts: fields are only ever added.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// `amorph-ensemble-summary`.
    pub format: String,
    /// Format version (1).
    pub version: u32,
    /// The study's name.
    pub name: String,
    /// True if members were left out (`gather --partial`).
    pub partial: bool,
    /// Members in the plan.
    pub members_planned: usize,
    /// Members summarised.
    pub members_done: usize,
    /// Members that are not done (not started, interrupted or running).
    pub missing: Vec<LeftOut>,
    /// Members whose last attempt failed, with the error.
    pub failed: Vec<LeftOut>,
    /// The points of the product, in plan order.
    pub groups: Vec<Group>,
}

/// The quantities of one done member, in [`QUANTITIES`] order (NaN where results.json has
/// null: a quantity that could not be obtained).
pub fn member_values(e: &Ensemble, m: &Member) -> Result<[f64; 6], EnsembleError> {
    let path = e.run_dir(m).join("results.json");
    let bad = |why: String| EnsembleError::Results {
        path: path.clone(),
        why,
    };
    let text = std::fs::read_to_string(&path).map_err(|io| bad(io.to_string()))?;
    let v: Value = serde_json::from_str(&text).map_err(|err| bad(err.to_string()))?;
    let planned = serde_json::to_value(&m.params).map_err(|err| bad(err.to_string()))?;
    if v.get("params") != Some(&planned) {
        return Err(bad(format!(
            "it was made with other run parameters than member {}'s in the plan; move the run directory away and run the member again",
            m.index
        )));
    }
    let row = v
        .get("rows")
        .and_then(|r| r.get(0))
        .ok_or_else(|| bad("it has no rows[0]".into()))?;
    let mut out = [f64::NAN; 6];
    for (k, (_, key)) in QUANTITIES.iter().enumerate() {
        out[k] = match row.get(key) {
            Some(Value::Null) => f64::NAN,
            Some(x) => x
                .as_f64()
                .ok_or_else(|| bad(format!("rows[0].{key} is {x}, not a number")))?,
            None => {
                return Err(bad(format!(
                    "rows[0] has no `{key}` (written by another amorph version?)"
                )));
            }
        };
    }
    Ok(out)
}

/// Summarise the ensemble. Members that are not done are listed; without `partial` any
/// such member is an error that lists them.
pub fn gather(e: &Ensemble, partial: bool) -> Result<Summary, EnsembleError> {
    let mut missing = Vec::new();
    let mut failed = Vec::new();
    let mut done = Vec::new();
    for m in &e.plan.members {
        let st = member_state(e, m);
        let left = |error| LeftOut {
            index: m.index,
            name: m.name.clone(),
            state: st.word().into(),
            error,
        };
        match &st {
            MemberState::Done => done.push(m),
            MemberState::Failed(err) => failed.push(left(Some(err.clone()))),
            _ => missing.push(left(None)),
        }
    }
    if !partial && (!missing.is_empty() || !failed.is_empty()) {
        let mut msg = format!(
            "{} of {} members are not done",
            missing.len() + failed.len(),
            e.plan.members.len()
        );
        for l in failed.iter().chain(&missing).take(10) {
            write!(msg, "\n  member {} {}: {}", l.index, l.name, l.state).unwrap();
            if let Some(err) = &l.error {
                write!(msg, " ({err})").unwrap();
            }
        }
        if missing.len() + failed.len() > 10 {
            write!(msg, "\n  …").unwrap();
        }
        write!(
            msg,
            "\nrun them (`amorph ensemble run {}`), or summarise without them with --partial",
            e.dir.display()
        )
        .unwrap();
        return Err(EnsembleError::Incomplete(msg));
    }
    let mut values = vec![None; e.plan.members.len()];
    for m in &done {
        values[m.index] = Some(member_values(e, m)?);
    }
    // groups in plan order (a group's members are consecutive, but do not rely on it)
    // per group: its members, the done members' values and their seeds
    type Pool<'a> = (Vec<&'a Member>, Vec<[f64; 6]>, Vec<u64>);
    let mut groups: Vec<Pool> = Vec::new();
    let mut keys = Vec::new();
    for m in &e.plan.members {
        let key = m.group_key();
        let g = match keys.iter().position(|k| *k == key) {
            Some(g) => g,
            None => {
                keys.push(key);
                groups.push((Vec::new(), Vec::new(), Vec::new()));
                groups.len() - 1
            }
        };
        groups[g].0.push(m);
        if let Some(v) = values[m.index] {
            groups[g].1.push(v);
            groups[g].2.push(m.seed);
        }
    }
    let groups = groups
        .into_iter()
        .map(|(ms, vs, seeds)| {
            let m = ms[0];
            let s: Vec<Stat> = (0..6)
                .map(|k| Stat::of(&vs.iter().map(|v| v[k]).collect::<Vec<_>>()))
                .collect();
            Group {
                n: m.n,
                r_in: m.r_in,
                pressure: m.pressure,
                inflation: m.inflation,
                dynamics: m.dynamics.clone(),
                cycles: m.cycles,
                members: vs.len(),
                members_planned: ms.len(),
                seeds,
                delta_e_percent_mean: s[0].mean,
                delta_e_percent_se: s[0].se,
                delta_e_percent_n: s[0].n,
                delta_p_percent_mean: s[1].mean,
                delta_p_percent_se: s[1].se,
                delta_p_percent_n: s[1].n,
                kappa_e_mean: s[2].mean,
                kappa_e_se: s[2].se,
                kappa_e_n: s[2].n,
                kappa_o_mean: s[3].mean,
                kappa_o_se: s[3].se,
                kappa_o_n: s[3].n,
                chi2_dof_mean: s[4].mean,
                chi2_dof_se: s[4].se,
                chi2_dof_n: s[4].n,
                dissipation_ratio_mean: s[5].mean,
                dissipation_ratio_se: s[5].se,
                dissipation_ratio_n: s[5].n,
            }
        })
        .collect();
    Ok(Summary {
        format: "amorph-ensemble-summary".into(),
        version: 1,
        name: e.plan.name.clone(),
        partial: !missing.is_empty() || !failed.is_empty(),
        members_planned: e.plan.members.len(),
        members_done: done.len(),
        missing,
        failed,
        groups,
    })
}

/// Write `summary.json`, `summary.csv` and `summary.md` into the ensemble directory, and
/// the figure `summary.svg`, `summary.png` ([`write_figure`](crate::write_figure)).
/// Nothing in them depends on where or when the members ran.
pub fn write_summary(e: &Ensemble, s: &Summary) -> Result<(), EnsembleError> {
    let json = serde_json::to_vec_pretty(s)
        .map_err(|err| EnsembleError::Io(format!("cannot encode the summary: {err}")))?;
    amorph_io::write_atomic(&e.dir.join("summary.json"), &json)?;
    amorph_io::write_atomic(&e.dir.join("summary.csv"), summary_csv(s).as_bytes())?;
    amorph_io::write_atomic(&e.dir.join("summary.md"), summary_md(s).as_bytes())?;
    crate::figure::write_figure(&e.dir, s)
}

fn cell(x: Option<f64>) -> String {
    x.map_or_else(String::new, |x| format!("{x:?}"))
}

/// One line per group; empty cells where summary.json has null.
pub fn summary_csv(s: &Summary) -> String {
    let mut out = String::from("n,r_in,pressure,inflation,dynamics,cycles,members,seeds");
    for (q, _) in QUANTITIES {
        write!(out, ",{q}_mean,{q}_se,{q}_n").unwrap();
    }
    out.push('\n');
    for g in &s.groups {
        let seeds: Vec<String> = g.seeds.iter().map(u64::to_string).collect();
        write!(
            out,
            "{},{:?},{:?},{:?},{},{},{},{}",
            g.n,
            g.r_in,
            g.pressure,
            g.inflation,
            g.dynamics,
            g.cycles,
            g.members,
            seeds.join(" ")
        )
        .unwrap();
        for k in 0..QUANTITIES.len() {
            let st = g.stat(k);
            write!(out, ",{},{},{}", cell(st.mean), cell(st.se), st.n).unwrap();
        }
        out.push('\n');
    }
    out
}

fn pm(st: Stat, digits: usize) -> String {
    match (st.mean, st.se) {
        (None, _) => "—".into(),
        (Some(m), None) => format!("{m:.digits$}"),
        (Some(m), Some(se)) => format!("{m:.digits$} ± {se:.digits$}"),
    }
}

/// A Markdown table of means ± standard errors, and the members left out.
pub fn summary_md(s: &Summary) -> String {
    let mut out = format!("# Ensemble {}: summary\n\n", s.name);
    writeln!(
        out,
        "{} of {} members summarised{}. Each cell is the mean ± its standard error (sample standard deviation / √n) over the seeds; a single value has no error bar, and — means no member had a finite value (a failed fit).\n",
        s.members_done,
        s.members_planned,
        if s.partial { " (partial)" } else { "" }
    )
    .unwrap();
    out.push_str("| N | r_in | P | ε | dynamics | members | ΔE % | ΔP % | κe | κo | χ²/dof | (ΔE/A)/(κo² I) |\n");
    out.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for g in &s.groups {
        writeln!(
            out,
            "| {} | {} | {} | {} | {} | {}/{} | {} | {} | {} | {} | {} | {} |",
            g.n,
            g.r_in,
            g.pressure,
            g.inflation,
            g.dynamics,
            g.members,
            g.members_planned,
            pm(g.stat(0), 2),
            pm(g.stat(1), 2),
            pm(g.stat(2), 4),
            pm(g.stat(3), 4),
            pm(g.stat(4), 3),
            pm(g.stat(5), 3),
        )
        .unwrap();
    }
    for (title, list) in [("Failed", &s.failed), ("Not done", &s.missing)] {
        if list.is_empty() {
            continue;
        }
        writeln!(out, "\n## {title}\n").unwrap();
        for l in list {
            write!(out, "- member {} `{}`: {}", l.index, l.name, l.state).unwrap();
            if let Some(err) = &l.error {
                write!(out, ": {err}").unwrap();
            }
            out.push('\n');
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::plan;

    fn scratch(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("amorph-gather-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    /// A results.json as `amorph cycle` writes it, as far as gather reads it.
    fn fake_results(e: &Ensemble, m: &Member, q: [Option<f64>; 6]) {
        let mut row = serde_json::Map::new();
        for (k, (_, key)) in QUANTITIES.iter().enumerate() {
            row.insert((*key).into(), q[k].map_or(Value::Null, Value::from));
        }
        row.insert("e_b".into(), Value::from(1.0));
        let v = serde_json::json!({
            "version": "amorph test",
            "params": serde_json::to_value(&m.params).unwrap(),
            "rows": [row],
        });
        let dir = e.run_dir(m);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("results.json"), serde_json::to_vec(&v).unwrap()).unwrap();
    }

    const SPEC: &str =
        "n = 300\npressures = [1.0, 2.0]\ninflations = 0.1\nseeds = { start = 1, count = 3 }\n";

    fn all(x: f64) -> [Option<f64>; 6] {
        [Some(x); 6]
    }

    #[test]
    fn means_and_standard_errors_are_the_hand_computed_ones() {
        assert_eq!(Stat::of(&[]).mean, None);
        let one = Stat::of(&[5.0, f64::NAN]);
        assert_eq!((one.mean, one.se, one.n), (Some(5.0), None, 1));
        // 1, 2, 6: mean 3, s² = (4 + 1 + 9)/2 = 7, se = √(7/3)
        let s = Stat::of(&[1.0, 2.0, 6.0]);
        assert_eq!(s.mean, Some(3.0));
        assert!((s.se.unwrap() - (7.0f64 / 3.0).sqrt()).abs() < 1e-15);

        let d = scratch("stats");
        let (e, _) = plan(SPEC, &d).unwrap();
        let m = &e.plan.members;
        // group P = 1: values 1, 2, 6 in every quantity
        for (k, x) in [1.0, 2.0, 6.0].into_iter().enumerate() {
            fake_results(&e, &m[k], all(x));
        }
        // group P = 2: 2, 4 and a member whose fit failed (κ, χ², ratio null)
        fake_results(&e, &m[3], all(2.0));
        fake_results(&e, &m[4], all(4.0));
        fake_results(&e, &m[5], [Some(10.0), Some(10.0), None, None, None, None]);
        let s = gather(&e, false).unwrap();
        assert!(!s.partial && s.missing.is_empty() && s.failed.is_empty());
        assert_eq!(s.groups.len(), 2);
        let (g1, g2) = (&s.groups[0], &s.groups[1]);
        assert_eq!(
            (g1.pressure, g1.members, g1.seeds.clone()),
            (1.0, 3, vec![1, 2, 3])
        );
        for k in 0..6 {
            let st = g1.stat(k);
            assert_eq!(st.mean, Some(3.0), "{}", QUANTITIES[k].0);
            assert!((st.se.unwrap() - (7.0f64 / 3.0).sqrt()).abs() < 1e-15);
        }
        // ΔE %: 2, 4, 10 → mean 16/3, s² = ((10/3)² + (4/3)² + (14/3)²)/2 = 52/3, se² = s²/3 = 52/9
        let de = g2.stat(0);
        assert!((de.mean.unwrap() - 16.0 / 3.0).abs() < 1e-14);
        assert!((de.se.unwrap() - (52.0f64 / 9.0).sqrt()).abs() < 1e-14);
        // κo: 2, 4 → mean 3, se = √2/√2 = 1, from 2 of the 3 members
        let ko = g2.stat(3);
        assert_eq!((ko.mean, ko.n), (Some(3.0), 2));
        assert!((ko.se.unwrap() - 1.0).abs() < 1e-15);
        write_summary(&e, &s).unwrap();
        let json: Value =
            serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap())
                .unwrap();
        let g = &json["groups"][1];
        for key in ["n", "pressure", "inflation", "dynamics", "members"] {
            assert!(g.get(key).is_some(), "{key}");
        }
        for (q, _) in QUANTITIES {
            assert!(g.get(format!("{q}_mean")).is_some() && g.get(format!("{q}_se")).is_some());
        }
        assert_eq!(g["kappa_o_mean"], Value::from(3.0));
        let csv = std::fs::read_to_string(d.join("summary.csv")).unwrap();
        assert_eq!(csv.lines().count(), 3);
        assert!(csv.starts_with(
            "n,r_in,pressure,inflation,dynamics,cycles,members,seeds,delta_e_percent_mean"
        ));
        let md = std::fs::read_to_string(d.join("summary.md")).unwrap();
        assert!(md.contains("3.0000 ± 1.0000"), "{md}");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn missing_and_failed_members_need_partial_and_are_listed() {
        let d = scratch("partial");
        let (e, _) = plan(SPEC, &d).unwrap();
        let m = &e.plan.members;
        for k in [0, 1, 2, 3] {
            fake_results(&e, &m[k], all(k as f64));
        }
        // member 4 failed, member 5 was never run
        std::fs::create_dir_all(d.join(crate::FAILED_DIR)).unwrap();
        std::fs::write(
            e.failure_file(&m[4]),
            "prepare: the pressure search did not bracket\n",
        )
        .unwrap();
        assert_eq!(
            member_state(&e, &m[4]),
            MemberState::Failed("prepare: the pressure search did not bracket".into())
        );
        assert_eq!(member_state(&e, &m[5]), MemberState::Missing);
        let err = gather(&e, false).unwrap_err().to_string();
        assert!(err.contains("2 of 6 members are not done"), "{err}");
        assert!(
            err.contains(&m[4].name) && err.contains("did not bracket"),
            "{err}"
        );
        assert!(
            err.contains(&m[5].name) && err.contains("--partial"),
            "{err}"
        );
        assert!(!d.join("summary.json").exists());
        let s = gather(&e, true).unwrap();
        assert!(s.partial);
        assert_eq!(s.members_done, 4);
        assert_eq!(s.failed.len(), 1);
        assert_eq!(s.failed[0].index, 4);
        assert!(s.failed[0].error.as_deref().unwrap().contains("bracket"));
        assert_eq!(s.missing.len(), 1);
        assert_eq!(
            (s.missing[0].index, s.missing[0].state.as_str()),
            (5, "missing")
        );
        assert_eq!((s.groups[1].members, s.groups[1].members_planned), (1, 3));
        assert_eq!(s.groups[1].kappa_o_mean, Some(3.0));
        assert_eq!(s.groups[1].kappa_o_se, None, "one member has no error bar");
        // a results.json of another run is refused, not pooled
        let mut other = m[5].clone();
        other.params.bin_width = 3.0;
        fake_results(&e, &other, all(1.0));
        let err = gather(&e, true).unwrap_err().to_string();
        assert!(err.contains("other run parameters"), "{err}");
        std::fs::remove_dir_all(&d).unwrap();
    }
}
