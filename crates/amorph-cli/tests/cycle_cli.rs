//! `amorph cycle` end to end: results.json's stable keys, run files, realisations,
//! refusal to overwrite a run, and clear errors.

use std::path::{Path, PathBuf};
use std::process::Command;

fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("amorph-cli-cycle")
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn amorph(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_amorph"))
        .args(args)
        .output()
        .unwrap()
}

const SMALL: [&str; 8] = [
    "cycle",
    "--n",
    "300",
    "--pressure",
    "20",
    "--inflation",
    "0.1",
    "-q",
];

#[test]
fn cycle_writes_results_with_the_stable_keys_and_refuses_to_overwrite() {
    let d = scratch("basic");
    let out = d.join("run");
    let mut args: Vec<&str> = SMALL.to_vec();
    let o = out.to_str().unwrap();
    args.extend(["--out", o]);
    let r = amorph(&args);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("results.json")).unwrap()).unwrap();
    let row = &v["rows"][0];
    for k in amorph_cycle::STABLE_ROW_KEYS {
        assert!(row.get(k).is_some(), "results.json rows[0] lacks {k}");
    }
    assert!((row["inflation"].as_f64().unwrap() - 0.1).abs() < 1e-15);
    assert!((row["p_b"].as_f64().unwrap() - 20.0).abs() <= 0.01 * 20.0);
    // the printed table names its columns
    assert!(String::from_utf8_lossy(&r.stdout).contains("κo²I"));
    // a second run into the same directory without --resume is refused, with advice
    let again = amorph(&args);
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("--resume"));
    // with --resume every stage comes from its checkpoint and results.json is unchanged
    let before = std::fs::read(out.join("results.json")).unwrap();
    args.push("--resume");
    let resumed = amorph(&args);
    assert!(
        resumed.status.success(),
        "{}",
        String::from_utf8_lossy(&resumed.stderr)
    );
    assert_eq!(before, std::fs::read(out.join("results.json")).unwrap());
}

#[test]
fn run_file_and_realisations() {
    let d = scratch("runfile");
    let toml = d.join("run.toml");
    std::fs::write(
        &toml,
        "inflations = [0.1]\n[pack]\nn = 300\nseed = 4\ntarget = { Pressure = { p = 20.0, rel_tol = 0.02 } }\n",
    )
    .unwrap();
    let out = d.join("runs");
    let r = amorph(&[
        "cycle",
        "--config",
        toml.to_str().unwrap(),
        "--realisations",
        "2",
        "--out",
        out.to_str().unwrap(),
        "-q",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    for seed in [4, 5] {
        let v: serde_json::Value = serde_json::from_slice(
            &std::fs::read(out.join(format!("seed-{seed}/results.json"))).unwrap(),
        )
        .unwrap();
        assert_eq!(v["params"]["pack"]["seed"], seed);
        assert_eq!(v["params"]["pack"]["n"], 300);
    }
}

#[test]
fn bad_input_is_named() {
    let d = scratch("bad");
    let toml = d.join("bad.toml");
    std::fs::write(&toml, "inflations = [0.1]\nbogus = 3\n").unwrap();
    let out = d.join("x");
    let r = amorph(&[
        "cycle",
        "--config",
        toml.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "-q",
    ]);
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("bogus"));
    let r = amorph(&[
        "cycle",
        "--n",
        "100",
        "--inflation",
        "-0.1",
        "--out",
        out.to_str().unwrap(),
        "-q",
    ]);
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("inflation -0.1"));
    let r = amorph(&[
        "cycle",
        "--n",
        "100",
        "--pressure",
        "1",
        "--r-out",
        "20",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        !r.status.success(),
        "a pressure and a wall radius at once must be refused"
    );
}

#[test]
fn many_cycles_print_and_write_one_line_per_cycle() {
    let d = scratch("cycles");
    let out = d.join("run");
    let mut args: Vec<&str> = SMALL.to_vec();
    let o = out.to_str().unwrap();
    args.extend(["--cycles", "3", "--out", o]);
    let r = amorph(&args);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let stdout = String::from_utf8_lossy(&r.stdout);
    assert!(stdout.contains("cumul. ΔE %"), "{stdout}");
    let csv = std::fs::read_to_string(out.join("per-cycle.csv")).unwrap();
    assert_eq!(csv.lines().count(), 4, "{csv}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(v["params"]["cycles"], 3);
    assert_eq!(v["per_cycle"].as_array().unwrap().len(), 3);
    assert_eq!(v["per_cycle"][2]["cycle"], 3);
    // zero cycles is refused before any work, naming the flag's value
    let bad = d.join("bad");
    let mut args: Vec<&str> = SMALL.to_vec();
    args.extend(["--cycles", "0", "--out", bad.to_str().unwrap()]);
    let r = amorph(&args);
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("cycles"));
    assert!(!bad.exists());
}

/// A damped cycle of the kill tests: 600 disks at P = 20, one 10 % inflation.
const DAMPED: [&str; 15] = [
    "cycle",
    "--n",
    "600",
    "--pressure",
    "20",
    "--inflation",
    "0.1",
    "--dynamics",
    "dem",
    "--gamma-n",
    "300",
    "--gamma-viscous",
    "2",
    "--dt",
    "2e-4",
];

/// The uninterrupted run `amorph ARGS DIR` (ARGS ending in `-o`); returns DIR.
fn run_whole(args: &[&str], dir: &Path) -> PathBuf {
    let out = amorph(&[args, &[dir.to_str().unwrap()]].concat());
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    dir.to_path_buf()
}

/// Resume the killed run `killed` of `amorph ARGS` (ARGS ending in `-q -o`, both left
/// out so that the resume's notes show): it says `note`, writes the uninterrupted run's
/// results.json bytes and removes its partial checkpoint.
fn resumes_to_the_same_bytes(
    args: &[&str],
    full: &Path,
    killed: &Path,
    partial: &Path,
    note: &str,
) {
    assert!(
        !killed.join("results.json").exists() && partial.exists(),
        "the kill did not land inside a relaxation"
    );
    let out = Command::new(env!("CARGO_BIN_EXE_amorph"))
        .args(&args[..args.len() - 2])
        .args(["-o", killed.to_str().unwrap(), "--resume"])
        .env("AMORPH_SNAPSHOT_SECS", "0")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains(note), "{err}");
    assert_eq!(
        std::fs::read(full.join("results.json")).unwrap(),
        std::fs::read(killed.join("results.json")).unwrap(),
        "the resumed run's results.json differs from the uninterrupted run's"
    );
    assert!(
        !partial.exists(),
        "the partial checkpoint outlived its stage"
    );
}

/// Run `amorph ARGS DIR` with a snapshot at every chance, and kill it (SIGKILL, no
/// chance to clean up) `linger_ms` after `partial` first appears; `early` is the
/// message if the run ends before that.
fn kill_at_first_snapshot(args: &[&str], dir: &Path, partial: &Path, linger_ms: u64, early: &str) {
    kill_when(args, dir, linger_ms, early, &mut || partial.exists());
}

/// Run `amorph ARGS DIR` with a snapshot at every chance, and kill it (SIGKILL)
/// `linger_ms` after `ready` first holds; `early` is the message if the run ends before.
fn kill_when(
    args: &[&str],
    dir: &Path,
    linger_ms: u64,
    early: &str,
    ready: &mut dyn FnMut() -> bool,
) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_amorph"))
        .args(args)
        .arg(dir)
        .env("AMORPH_SNAPSHOT_SECS", "0")
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    while !ready() {
        assert!(child.try_wait().unwrap().is_none(), "{early}");
        assert!(t0.elapsed().as_secs() < 300, "no snapshot after 300 s");
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    std::thread::sleep(std::time::Duration::from_millis(linger_ms));
    child.kill().unwrap();
    child.wait().unwrap();
}

/// After a damped hand-off the FIRE tail is snapshotted beside the damped part's end
/// state: a run killed in the tail (kill -9) resumes there, without redoing the
/// dynamics, to the same results.json.
#[test]
fn a_damped_run_killed_inside_its_fire_tail_resumes_there_to_the_same_bytes() {
    let d = scratch("killed-tail");
    let args = [
        &DAMPED[..],
        &["--handoff", "--handoff-after", "1000", "-q", "-o"],
    ]
    .concat();
    let full = run_whole(&args, &d.join("full"));

    // the first partial file is the damped part's end state (its 1000 steps); the next,
    // larger one also holds a snapshot of the FIRE tail
    let killed = d.join("killed");
    let partial = killed.join("checkpoints/eps-0.1000-inflated.partial.cbor");
    let mut first = None;
    kill_when(
        &args,
        &killed,
        0,
        "the run ended before a snapshot of its FIRE tail",
        &mut || {
            let Ok(m) = std::fs::metadata(&partial) else {
                return false;
            };
            let size = m.len();
            *first.get_or_insert(size) < size
        },
    );
    resumes_to_the_same_bytes(
        &args,
        &full,
        &killed,
        &partial,
        "resuming its FIRE (after the damped part) relaxation at step",
    );
}

/// A damped relaxation is long at paper size (hours at N = 80,000), so it is
/// snapshotted as it runs: a run killed inside one (kill -9, no chance to clean up)
/// resumes from the snapshot, not from the stage's start, to the same results.json.
#[test]
fn a_damped_run_killed_inside_a_relaxation_resumes_to_the_same_bytes() {
    let d = scratch("killed-dem");
    let args = [&DAMPED[..], &["-q", "-o"]].concat();
    let full = run_whole(&args, &d.join("full"));

    let killed = d.join("killed");
    let partial = killed.join("checkpoints/eps-0.1000-inflated.partial.cbor");
    kill_at_first_snapshot(
        &args,
        &killed,
        &partial,
        300,
        "the run ended before its first snapshot",
    );
    resumes_to_the_same_bytes(
        &args,
        &full,
        &killed,
        &partial,
        "resuming its damped relaxation at step",
    );

    // a bad snapshot interval is refused by name
    let out = Command::new(env!("CARGO_BIN_EXE_amorph"))
        .args(args)
        .arg(d.join("bad"))
        .env("AMORPH_SNAPSHOT_SECS", "soon")
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("AMORPH_SNAPSHOT_SECS"));
    assert!(
        !d.join("bad").exists(),
        "a refused run created its directory"
    );
}

/// FIRE relaxations run for hours at N = 10⁶, so they are snapshotted too: a FIRE run
/// killed inside a relaxation of the cycle or inside its preparation (kill -9) resumes
/// from its snapshot to the same results.json.
#[test]
fn a_fire_run_killed_inside_a_relaxation_resumes_to_the_same_bytes() {
    let d = scratch("killed-fire");
    let args = [
        "cycle",
        "--n",
        "1500",
        "--pressure",
        "0.41",
        "--inflation",
        "0.25",
        "-q",
        "-o",
    ];
    let full = run_whole(&args, &d.join("full"));
    let steps = {
        let v: serde_json::Value =
            serde_json::from_slice(&std::fs::read(full.join("results.json")).unwrap()).unwrap();
        v["rows"][0]["fire_steps"][0].as_u64().unwrap()
    };
    assert!(
        steps > 5000,
        "the inflation relaxed in {steps} FIRE steps: too few to kill inside"
    );

    let killed = d.join("killed");
    let partial = killed.join("checkpoints/eps-0.2500-inflated.partial.cbor");
    kill_at_first_snapshot(
        &args,
        &killed,
        &partial,
        0,
        "the run ended before its first snapshot",
    );
    assert!(
        !killed.join("checkpoints/eps-0.2500-inflated.cbor").exists() && partial.exists(),
        "the kill did not land inside the inflation's relaxation"
    );

    resumes_to_the_same_bytes(
        &args,
        &full,
        &killed,
        &partial,
        "resuming its FIRE relaxation at step",
    );

    // and killed inside the preparation (the enthalpy route's minimisations)
    let prep = d.join("killed-prep");
    let partial = prep.join("checkpoints/prepared.partial.cbor");
    kill_at_first_snapshot(
        &args,
        &prep,
        &partial,
        0,
        "the run ended before the preparation's first snapshot",
    );
    assert!(
        !prep.join("checkpoints/prepared.cbor").exists(),
        "the kill did not land inside the preparation"
    );
    // a resume of another preparation is refused, naming what differs, and keeps the file
    let mut other: Vec<&str> = args[..args.len() - 2].to_vec();
    other[4] = "0.45";
    let out = Command::new(env!("CARGO_BIN_EXE_amorph"))
        .args(&other)
        .args(["-o", prep.to_str().unwrap(), "--resume"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "a resume with another pressure ran");
    assert!(
        err.contains("prepared.partial.cbor") && err.contains("Pressure.p: 0.41 → 0.45"),
        "{err}"
    );
    assert!(partial.exists());
    let out = Command::new(env!("CARGO_BIN_EXE_amorph"))
        .args(&args[..args.len() - 2])
        .args(["-o", prep.to_str().unwrap(), "--resume"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("resuming the preparation inside its"), "{err}");
    assert_eq!(
        std::fs::read(full.join("results.json")).unwrap(),
        std::fs::read(prep.join("results.json")).unwrap(),
        "the run resumed inside its preparation differs from the uninterrupted run"
    );
    assert!(!partial.exists(), "the preparation's snapshot outlived it");
}

#[test]
fn a_cycle_relaxed_by_lbfgs_says_so_and_counts_its_evaluations() {
    let d = scratch("lbfgs");
    let out = d.join("run");
    let mut args: Vec<&str> = SMALL.to_vec();
    args.extend(["--out", out.to_str().unwrap(), "--dynamics", "lbfgs"]);
    let r = amorph(&args);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(
        v["params"]["dynamics"]["Lbfgs"]["memory"], 10,
        "{}",
        v["params"]
    );
    let row = &v["rows"][0];
    for leg in 0..2 {
        let ev = row["lbfgs_evaluations"][leg].as_u64().unwrap();
        assert!(ev > 0, "leg {leg}: no L-BFGS evaluations in {row}");
        assert_eq!(row["dem_steps"][leg], 0);
    }
    // damped-dynamics flags without --dynamics dem are refused
    let bad = amorph(&[
        "cycle",
        "--n",
        "300",
        "--dynamics",
        "lbfgs",
        "--gamma-n",
        "5",
        "--out",
        d.join("bad").to_str().unwrap(),
    ]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--dynamics dem"));
}
