//! `amorph ensemble` end to end: plan (and its refusals), run (idempotent, failures
//! recorded, interrupted members resumed to the same bytes), status, gather (--partial),
//! and the Slurm script. Members are tiny (N = 300, one inflation) so the file runs in
//! well under a minute.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("amorph-cli-ensemble")
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn amorph(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_amorph"))
        .args(args)
        .output()
        .unwrap()
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn ok(args: &[&str]) -> String {
    let o = amorph(args);
    assert!(o.status.success(), "amorph {args:?} failed:\n{}", text(&o));
    text(&o)
}

fn fails(args: &[&str]) -> String {
    let o = amorph(args);
    assert!(
        !o.status.success(),
        "amorph {args:?} succeeded:\n{}",
        text(&o)
    );
    text(&o)
}

const TINY: &str =
    "n = 300\npressures = [20.0]\ninflations = [0.1]\nseeds = { start = 1, count = 2 }\n";

fn member_names(dir: &Path) -> Vec<String> {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("members.json")).unwrap()).unwrap();
    v["members"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["name"].as_str().unwrap().to_string())
        .collect()
}

#[test]
fn run_is_idempotent_records_failures_and_resumes_to_the_same_bytes() {
    let d = scratch("lifecycle");
    let spec = d.join("study.toml");
    std::fs::write(&spec, TINY).unwrap();
    let dir = d.join("ens");
    let ds = dir.to_str().unwrap();
    let out = ok(&["ensemble", "plan", spec.to_str().unwrap(), "--out", ds]);
    assert!(out.contains("2 members"), "{out}");
    let names = member_names(&dir);
    assert_eq!(names.len(), 2);
    let runs = dir.join("runs");

    // member 1's run directory holds a foreign file, so that member fails
    std::fs::create_dir_all(runs.join(&names[1])).unwrap();
    std::fs::write(runs.join(&names[1]).join("thesis.tex"), "mine").unwrap();
    let out = fails(&["ensemble", "run", ds, "--jobs", "2"]);
    assert!(out.contains("1 of 2 members failed"), "{out}");
    assert!(out.contains("not a run directory"), "{out}");
    let st = ok(&["ensemble", "status", ds]);
    assert!(st.contains("1 done, 0 running, 1 failed"), "{st}");
    assert!(
        st.contains(&names[1]) && st.contains("not a run directory"),
        "{st}"
    );

    // gather needs --partial while a member is failed, and lists it
    let out = fails(&["ensemble", "gather", ds]);
    assert!(
        out.contains("1 of 2 members are not done") && out.contains("--partial"),
        "{out}"
    );
    assert!(!dir.join("summary.json").exists());
    ok(&["ensemble", "gather", ds, "--partial"]);
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["partial"], true);
    assert_eq!(s["failed"][0]["name"], names[1].as_str());
    assert_eq!(s["groups"][0]["members"], 1);
    assert!(
        s["groups"][0]["delta_e_percent_se"].is_null(),
        "one member: no error bar"
    );

    // the second run runs the failed member only; the done one is not touched
    let results0 = runs.join(&names[0]).join("results.json");
    let bytes0 = std::fs::read(&results0).unwrap();
    let mtime0 = std::fs::metadata(&results0).unwrap().modified().unwrap();
    std::fs::remove_file(runs.join(&names[1]).join("thesis.tex")).unwrap();
    let out = ok(&["ensemble", "run", ds, "--jobs", "2"]);
    assert!(
        out.contains("1 of 2 members to run (1 done already)"),
        "{out}"
    );
    assert_eq!(
        std::fs::metadata(&results0).unwrap().modified().unwrap(),
        mtime0
    );
    let st = ok(&["ensemble", "status", ds]);
    assert!(
        st.contains("2 done, 0 running, 0 failed, 0 interrupted, 0 missing"),
        "{st}"
    );
    assert!(
        !dir.join("failed")
            .join(format!("{}.txt", names[1]))
            .exists()
    );

    // a third run does nothing, nor does a task for a done member
    let out = ok(&["ensemble", "run", ds, "--jobs", "2"]);
    assert!(
        out.contains("all 2 members are done; nothing to run"),
        "{out}"
    );
    let out = ok(&["ensemble", "run", ds, "--member", "0"]);
    assert!(out.contains("done already"), "{out}");
    assert_eq!(
        std::fs::metadata(&results0).unwrap().modified().unwrap(),
        mtime0
    );

    // a member that lost its results (killed before the end) resumes from its checkpoints
    // and writes the same bytes
    std::fs::remove_file(&results0).unwrap();
    let st = ok(&["ensemble", "status", ds]);
    assert!(
        st.contains("1 interrupted") && st.contains("checkpointed"),
        "{st}"
    );
    let out = ok(&["ensemble", "run", ds]);
    assert!(out.contains("resuming from its checkpoints"), "{out}");
    let log = std::fs::read_to_string(dir.join("logs").join(format!("{}.log", names[0]))).unwrap();
    assert!(log.contains("taken from its checkpoint"), "{log}");
    assert_eq!(std::fs::read(&results0).unwrap(), bytes0);

    let md = ok(&["ensemble", "gather", ds]);
    assert!(md.contains("2 of 2 members summarised"), "{md}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["partial"], false);
    assert_eq!(s["groups"][0]["members"], 2);
    assert_eq!(s["groups"][0]["n"], 300);
    assert_eq!(s["groups"][0]["pressure"], 20.0);
    assert_eq!(s["groups"][0]["dynamics"], "fire");
    assert!(s["groups"][0]["delta_e_percent_se"].is_number());
    for f in ["summary.csv", "summary.md", "summary.svg", "summary.png"] {
        assert!(dir.join(f).is_file(), "{f}");
    }
}

#[test]
fn plan_refuses_another_spec_and_bad_specs_say_what_is_wrong() {
    let d = scratch("plan");
    let spec = d.join("study.toml");
    std::fs::write(&spec, TINY).unwrap();
    let dir = d.join("ens");
    let (sp, ds) = (spec.to_str().unwrap(), dir.to_str().unwrap());
    ok(&["ensemble", "plan", sp, "--out", ds]);
    let out = ok(&["ensemble", "plan", sp, "--out", ds]);
    assert!(out.contains("holds this study already"), "{out}");
    let other = d.join("other.toml");
    std::fs::write(&other, TINY.replace("count = 2", "count = 3")).unwrap();
    let out = fails(&["ensemble", "plan", other.to_str().unwrap(), "--out", ds]);
    assert!(out.contains("holds a different study"), "{out}");
    assert!(out.contains("choose another --out"), "{out}");

    for (bad, what) in [
        (
            format!("{TINY}pressure_tolerance = 0.1\n"),
            "pressure_tolerance",
        ),
        (format!("{TINY}cycles = 0\n"), "cycles = 0: give the number"),
        (
            format!("{TINY}[base.pack]\nseed = 4\n"),
            "[base] sets pack.seed",
        ),
    ] {
        std::fs::write(&other, &bad).unwrap();
        let out = fails(&[
            "ensemble",
            "plan",
            other.to_str().unwrap(),
            "--out",
            d.join("never").to_str().unwrap(),
        ]);
        assert!(
            out.contains("bad study spec") && out.contains(what),
            "{out}"
        );
        assert!(!d.join("never").exists());
    }
    let out = fails(&["ensemble", "status", d.to_str().unwrap()]);
    assert!(out.contains("not an ensemble directory"), "{out}");
    let out = fails(&["ensemble", "run", ds, "--member", "7"]);
    assert!(out.contains("members 0 to 1"), "{out}");
}

#[test]
fn slurm_writes_a_job_array_with_one_member_per_task() {
    let d = scratch("slurm");
    let spec = d.join("study.toml");
    std::fs::write(&spec, format!("name = \"tiny\"\n{TINY}")).unwrap();
    let dir = d.join("ens");
    let ds = dir.to_str().unwrap();
    ok(&["ensemble", "plan", spec.to_str().unwrap(), "--out", ds]);
    let o = amorph(&[
        "ensemble",
        "slurm",
        ds,
        "--partition",
        "short",
        "--time",
        "0:30:00",
        "--cpus-per-task",
        "2",
        "--mem",
        "2G",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let script_path = std::fs::canonicalize(&dir).unwrap().join("slurm.sbatch");
    assert_eq!(
        String::from_utf8_lossy(&o.stdout).trim(),
        format!("sbatch {}", script_path.display())
    );
    let s = std::fs::read_to_string(&script_path).unwrap();
    for line in [
        "#SBATCH --job-name=tiny",
        "#SBATCH --array=0-1",
        "#SBATCH --cpus-per-task=2",
        "#SBATCH --partition=short",
        "#SBATCH --time=0:30:00",
        "#SBATCH --mem=2G",
        "--member \"$SLURM_ARRAY_TASK_ID\"",
        "ensemble run",
    ] {
        assert!(s.contains(line), "{line} missing:\n{s}");
    }
    assert!(
        dir.join("logs").is_dir(),
        "Slurm does not create the output directory"
    );
    let out = fails(&["ensemble", "slurm", ds, "--time", "2h"]);
    assert!(out.contains("not a Slurm time limit"), "{out}");
}
