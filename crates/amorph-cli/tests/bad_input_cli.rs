//! Bad input and faults, tried as a careless or hostile user would (issue 10, Part 2):
//! each case is refused before any work, with a message that names what is wrong, and
//! leaves nothing behind; run directories are locked while a process writes them.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn amorph(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_amorph"))
        .args(args)
        .output()
        .expect("run amorph")
}

/// Runs amorph, expects an ordinary failure (exit 1, not a crash), returns stderr.
fn fails(args: &[&str]) -> String {
    let o = amorph(args);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(
        o.status.code(),
        Some(1),
        "amorph {args:?} should fail with exit 1; stderr {err}"
    );
    err
}

fn ok(args: &[&str]) -> String {
    let o = amorph(args);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "amorph {args:?} failed: {err}");
    err
}

fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("amorph-cli-bad")
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

const SMALL: [&str; 7] = [
    "cycle",
    "--n",
    "300",
    "--pressure",
    "20",
    "--inflation",
    "0.1",
];

fn cycle_into(out: &Path, extra: &[&str]) -> Output {
    let mut a: Vec<&str> = SMALL.to_vec();
    a.extend(["--out", s(out), "-q"]);
    a.extend(extra);
    amorph(&a)
}

#[test]
fn unknown_keys_are_errors_in_every_section_naming_key_and_section() {
    let d = scratch("keys");
    for (text, key, section) in [
        ("[pack]\nseeed = 3\n", "seeed", "[pack]"),
        ("[fit]\nkapa_max = 1\n", "kapa_max", "[fit]"),
        ("[pack.contact]\nk_n = 5\n", "k_n", "[pack.contact]"),
        ("[pack.fire]\nftol = 1e-6\n", "ftol", "[pack.fire]"),
        (
            "[pack]\ntarget = { Pressure = { p = 0.4, tol = 0.1 } }\n",
            "tol",
            "[pack]",
        ),
        (
            "dynamics = { Dem = { params = { dtt = 1e-4 } } }\n",
            "dtt",
            "top level",
        ),
        (
            "dynamics = { Dem = { handoff = { fmax = 1e-3 } } }\n",
            "fmax",
            "top level",
        ),
        ("inertial = { gama = 0.1 }\n", "gama", "`inertial`"),
        (
            "[fit]\nbc = { fixed = { iner = \"free\" } }\n",
            "iner",
            "[fit]",
        ),
    ] {
        let toml = d.join("run.toml");
        std::fs::write(&toml, text).unwrap();
        let out = d.join("out");
        let err = fails(&["cycle", "--config", s(&toml), "--out", s(&out), "-q"]);
        assert!(
            err.contains(key) && err.contains(section),
            "{text:?}: the message should name {key} and {section}: {err}"
        );
        assert!(!out.exists(), "nothing is created for a refused run file");
    }
}

#[test]
fn the_run_file_takes_the_cli_spellings_of_bc() {
    let d = scratch("bc");
    for bc in [
        "best",
        "free",
        "Dirichlet",
        "dirichlet,free",
        "FREE, dirichlet",
    ] {
        let toml = d.join("run.toml");
        // n_kappa = 1 makes the run refused after the bc is read: no work is done
        std::fs::write(&toml, format!("[fit]\nbc = {bc:?}\nn_kappa = 1\n")).unwrap();
        let err = fails(&[
            "cycle",
            "--config",
            s(&toml),
            "--out",
            s(&d.join("o")),
            "-q",
        ]);
        assert!(err.contains("n_kappa"), "bc = {bc:?} should be read: {err}");
    }
    std::fs::write(d.join("run.toml"), "[fit]\nbc = \"sticky\"\n").unwrap();
    let err = fails(&[
        "cycle",
        "--config",
        s(&d.join("run.toml")),
        "--out",
        s(&d.join("o")),
    ]);
    assert!(err.contains("sticky") && err.contains("[fit]"), "{err}");
}

#[test]
fn a_cycle_is_validated_whole_before_any_work_and_leaves_nothing() {
    let d = scratch("validate");
    let toml = d.join("run.toml");
    std::fs::write(&toml, "[fit]\nn_kappa = 0\n").unwrap();
    let out = d.join("out");
    let t0 = Instant::now();
    let err = fails(&[
        "cycle",
        "--config",
        s(&toml),
        "--n",
        "300",
        "--pressure",
        "20",
        "--out",
        s(&out),
    ]);
    assert!(err.contains("n_kappa"), "{err}");
    assert!(
        t0.elapsed() < Duration::from_secs(5),
        "refused before the cycle"
    );
    for (extra, what) in [
        (&["--inflation", "0.10001,0.10004"][..], "eps-0.1000"),
        (&["--inflation", "0.1,0.1"][..], "twice"),
        (&["--inflation", "1.5"][..], "(0, 1)"),
        (&["--bin-width", "100"][..], "wider than the annulus"),
        (
            &["--inertial-time", "1", "--inertial-gamma", "-1"][..],
            "≥ 0",
        ),
    ] {
        let r = cycle_into(&out, extra);
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(
            !r.status.success() && err.contains(what),
            "{extra:?}: {err}"
        );
        assert!(!out.exists(), "{extra:?} left {}", out.display());
    }
    // the fixed wall radius of a Φ > 1 packing
    let err = fails(&["cycle", "--n", "300", "--r-out", "5", "--out", s(&out)]);
    assert!(err.contains("Φ = ") && err.contains("> 1"), "{err}");
    assert!(!out.exists());
}

/// A lock file as amorph writes it.
fn lock_text(pid: u32) -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .or_else(|_| std::fs::read_to_string("/etc/hostname"))
        .map(|h| h.trim().to_string())
        .unwrap_or_else(|_| "unknown".into());
    format!("pid={pid}\nhost={host}\n")
}

/// A pid that ran and has exited.
fn dead_pid() -> u32 {
    let mut c = Command::new("true").spawn().unwrap();
    let pid = c.id();
    c.wait().unwrap();
    pid
}

#[test]
fn a_run_directory_is_locked_while_a_process_writes_it() {
    let d = scratch("lock");
    let out = d.join("run");
    std::fs::create_dir_all(&out).unwrap();
    // a live writer: this test process
    let me = std::process::id();
    std::fs::write(out.join(".lock"), lock_text(me)).unwrap();
    for extra in [&[][..], &["--resume"][..]] {
        let r = cycle_into(&out, extra);
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(
            !r.status.success() && err.contains(&format!("process {me}")),
            "{extra:?}: {err}"
        );
    }
    assert!(
        !out.join("checkpoints").exists(),
        "a refused run writes nothing"
    );

    // two processes at once: the second is refused while the first runs (a larger run,
    // in a directory of its own, so that it is still running when the second starts)
    let busy = d.join("busy");
    let first = Command::new(env!("CARGO_BIN_EXE_amorph"))
        .args([
            "cycle",
            "--n",
            "1500",
            "--pressure",
            "20",
            "--inflation",
            "0.1",
            "-q",
            "--out",
            s(&busy),
        ])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let first_pid = first.id();
    let t0 = Instant::now();
    while !busy.join(".lock").exists() && t0.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(2));
    }
    for extra in [&[][..], &["--resume"][..]] {
        let mut a = vec![
            "cycle",
            "--n",
            "1500",
            "--pressure",
            "20",
            "--inflation",
            "0.1",
            "-q",
            "--out",
            s(&busy),
        ];
        a.extend(extra);
        let second = amorph(&a);
        let err = String::from_utf8_lossy(&second.stderr);
        assert!(
            !second.status.success() && err.contains(&format!("process {first_pid}")),
            "a second run {extra:?} while the first writes should be refused naming it: {err}"
        );
    }
    let first = first.wait_with_output().unwrap();
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    assert!(busy.join("results.json").exists());
    assert!(
        !busy.join(".lock").exists(),
        "the lock is removed at the end"
    );

    // a stale lock (a dead process) is taken over with a message
    let dead = dead_pid();
    std::fs::write(out.join(".lock"), lock_text(dead)).unwrap();
    let err = ok(&[&SMALL[..], &["--out", s(&out), "-q", "--resume"]].concat());
    assert!(
        err.contains("stale lock") && err.contains(&dead.to_string()),
        "{err}"
    );
    assert!(!out.join(".lock").exists());
}

#[test]
fn outputs_go_only_where_they_belong() {
    let d = scratch("outputs");
    // a directory of the user's files is not a run directory
    let mine = d.join("mine");
    std::fs::create_dir_all(&mine).unwrap();
    std::fs::write(mine.join("notes.txt"), "keep me").unwrap();
    let r = cycle_into(&mine, &[]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("not a run directory"),
        "{err}"
    );
    assert_eq!(
        std::fs::read_to_string(mine.join("notes.txt")).unwrap(),
        "keep me"
    );
    assert_eq!(std::fs::read_dir(&mine).unwrap().count(), 1);

    // a finished run; a killed atomic write's temporary files are removed on resume
    let run = d.join("run");
    let r = cycle_into(&run, &[]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let before = std::fs::read(run.join("results.json")).unwrap();
    let stale = [
        run.join(".results.json.4242.0.tmp"),
        run.join("checkpoints/.prepared.cbor.4242.3.tmp"),
    ];
    for t in &stale {
        std::fs::write(t, "partial").unwrap();
    }
    let r = cycle_into(&run, &["--resume"]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "{err}");
    assert!(err.contains("removed 2 temporary"), "{err}");
    for t in &stale {
        assert!(!t.exists(), "{} was left", t.display());
    }
    assert_eq!(before, std::fs::read(run.join("results.json")).unwrap());

    // --realisations writes DIR/seed-S: a single run's directory is refused
    let r = cycle_into(&run, &["--realisations", "2"]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success() && err.contains("single run"), "{err}");
    assert!(!run.join("seed-1").exists());

    // pack: an output that cannot be written is refused before the computation
    let t0 = Instant::now();
    let err = fails(&[
        "pack",
        "--n",
        "20000",
        "--pressure",
        "0.41",
        "--seed",
        "1",
        "-o",
        "/nonexistent/x.cbor",
    ]);
    assert!(
        err.contains("/nonexistent") && err.contains("nothing was computed"),
        "{err}"
    );
    assert!(
        t0.elapsed() < Duration::from_secs(5),
        "refused before packing"
    );
}

#[test]
fn sizes_are_checked_before_allocation() {
    let d = scratch("sizes");
    let o = d.join("x.cbor");
    for n in ["1000000000000", "1e12", "18446744073709551615"] {
        let err = fails(&["pack", "--n", n, "--phi", "0.8", "--seed", "1", "-o", s(&o)]);
        assert!(err.contains("memory"), "--n {n}: {err}");
    }
    let err = fails(&["cycle", "--n", "1000000000000", "--out", s(&d.join("run"))]);
    assert!(err.contains("memory"), "{err}");
    assert!(!d.join("run").exists());
    let err = fails(&[
        "profile",
        "--kappa-e",
        "0.07",
        "--kappa-o",
        "0.14",
        "--lambda",
        "1",
        "--r-in",
        "0.65",
        "--r-out",
        "30",
        "--d0",
        "0.1",
        "--points",
        "18446744073709551615",
    ]);
    assert!(err.contains("--points") && err.contains("memory"), "{err}");
    let csv = d.join("p.csv");
    let mut text = String::from("r,d_r,d_theta,err_r,err_theta,count\n");
    for k in 0..8 {
        let r = 2.0 + 3.0 * k as f64;
        text.push_str(&format!("{r},{},0.0,0.001,0.001,10\n", 0.1 * 0.65 / r));
    }
    std::fs::write(&csv, text).unwrap();
    let geo = ["--r-in", "0.65", "--r-out", "30", "--d0", "0.1"];
    let err = fails(&[&["fit", s(&csv)], &geo[..], &["--n-kappa", "10000000"]].concat());
    assert!(err.contains("--n-kappa") && err.contains("memory"), "{err}");
    let err = fails(&[&["fit", s(&csv)], &geo[..], &["--n-kappa", "0"]].concat());
    assert!(err.contains("n_kappa"), "{err}");
}

#[test]
fn configurations_and_values_that_make_no_sense_are_refused_with_a_reason() {
    // --d0 0: nothing imposed
    let base = [
        "--kappa-e",
        "0.07",
        "--kappa-o",
        "0.14",
        "--lambda",
        "1",
        "--r-in",
        "0.65",
        "--r-out",
        "30",
    ];
    let err = fails(&[&["profile"], &base[..], &["--d0", "0", "--points", "3"]].concat());
    assert!(err.contains("--d0 0"), "{err}");
    // a λ̃ the solver cannot represent is named
    let err = fails(&[
        "profile",
        "--kappa-e",
        "0.07",
        "--kappa-o",
        "0.14",
        "--lambda",
        "1e300",
        "--r-in",
        "0.65",
        "--r-out",
        "30",
        "--d0",
        "0.1",
        "--points",
        "3",
    ]);
    assert!(err.contains("lambda = 1e300") && err.contains("λ̃"), "{err}");
    // too few disks: the message is about N, not about an r_out the user never gave
    let d = scratch("sense");
    for n in ["1", "3", "5"] {
        let err = fails(&[
            "pack",
            "--n",
            n,
            "--pressure",
            "0.41",
            "--seed",
            "1",
            "-o",
            s(&d.join("x.cbor")),
        ]);
        assert!(err.contains("too few") && !err.contains("r_out ="), "{err}");
    }
    // an unreachable pressure says why, and does not advise a tolerance
    let err = fails(&[
        "pack",
        "--n",
        "100",
        "--pressure",
        "1e12",
        "--seed",
        "1",
        "-o",
        s(&d.join("x.cbor")),
    ]);
    assert!(
        err.contains("Hertz") && !err.contains("tolerance") && !err.contains("--pressure-tol"),
        "{err}"
    );
    // Φ > 1 for a fixed wall radius
    let err = fails(&[
        "pack",
        "--n",
        "100",
        "--r-out",
        "3",
        "--seed",
        "1",
        "-o",
        s(&d.join("x.cbor")),
    ]);
    assert!(err.contains("Φ = ") && err.contains("cannot fit"), "{err}");
    // two disks at one place: eval refuses, naming both
    let bad = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/bad/coincident.data");
    let err = fails(&["eval", s(&bad)]);
    assert!(
        err.contains("atom 1") && err.contains("atom 2") && err.contains("same position"),
        "{err}"
    );
}

// ---------------------------------------------------------------- item 3: checkpoints

// A damaged, swapped or foreign checkpoint is refused by name on resume, and results.json
// is left as it was (the issue: one flipped bit gave E_f = 32,346 with exit 0, and a resume
// of a finished run overwrote the correct results.json).
fn refused(o: &Output, says: &str) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success(),
        "resume should have been refused: {err}"
    );
    assert!(err.contains(says), "expected {says:?} in: {err}");
}

#[test]
fn damaged_swapped_and_foreign_checkpoints_are_refused_and_results_kept() {
    let d = scratch("checkpoint-run");
    let o = cycle_into(&d, &["--seed", "1"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let results = std::fs::read(d.join("results.json")).unwrap();
    let ck = d.join("checkpoints");
    let inflated = ck.join("eps-0.1000-inflated.cbor");
    let good = std::fs::read(&inflated).unwrap();

    // one flipped bit in the middle of the file (inside a float of the configuration)
    let mut bad = good.clone();
    let k = bad.len() / 2;
    bad[k] ^= 0x10;
    std::fs::write(&inflated, &bad).unwrap();
    refused(
        &cycle_into(&d, &["--seed", "1", "--resume"]),
        "eps-0.1000-inflated.cbor",
    );
    assert_eq!(std::fs::read(d.join("results.json")).unwrap(), results);

    // the final state's checkpoint put in the inflated one's place
    std::fs::copy(ck.join("eps-0.1000-final.cbor"), &inflated).unwrap();
    refused(&cycle_into(&d, &["--seed", "1", "--resume"]), "holds stage");
    assert_eq!(std::fs::read(d.join("results.json")).unwrap(), results);

    // the same stage from a run with another seed
    let other = scratch("checkpoint-other");
    assert!(cycle_into(&other, &["--seed", "2"]).status.success());
    std::fs::copy(
        other.join("checkpoints/eps-0.1000-inflated.cbor"),
        &inflated,
    )
    .unwrap();
    refused(
        &cycle_into(&d, &["--seed", "1", "--resume"]),
        "eps-0.1000-inflated.cbor",
    );
    assert_eq!(std::fs::read(d.join("results.json")).unwrap(), results);

    // with the right file back, the resume reproduces the run's results exactly
    std::fs::write(&inflated, &good).unwrap();
    let o = cycle_into(&d, &["--seed", "1", "--resume"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read(d.join("results.json")).unwrap(), results);
}

/// The writers (`pack`, `relax`, `md`) take the format from `--to`, a known extension, or,
/// for a name without one, CBOR; an extension amorph does not write (`-o relaxed.txt`) is
/// refused before any work instead of getting binary CBOR under a text file's name.
#[test]
fn an_output_extension_amorph_does_not_write_is_refused() {
    let d = scratch("out-ext");
    let p = d.join("p.cbor");
    let pack = ["pack", "--n", "60", "--phi", "0.8", "--seed", "1", "-o"];
    ok(&[&pack[..], &[s(&p), "-q"]].concat());
    let txt = d.join("out.txt");
    for a in [
        [&pack[..], &[s(&txt)]].concat(),
        vec!["relax", s(&p), "-o", s(&txt)],
        vec![
            "md",
            s(&p),
            "-o",
            s(&txt),
            "--steps",
            "5",
            "--dt",
            "1e-3",
            "--gamma-n",
            "50",
        ],
    ] {
        let err = fails(&a);
        assert!(
            err.contains("out.txt") && err.contains("--to") && err.contains(".data"),
            "{a:?}: {err}"
        );
        assert!(!txt.exists(), "{a:?} wrote {}", txt.display());
    }
    // --to overrides the extension; no extension is CBOR, and both read back
    ok(&["relax", s(&p), "-o", s(&txt), "--to", "lammps", "-q"]);
    assert!(std::fs::read_to_string(&txt).unwrap().contains("atoms"));
    let bare = d.join("relaxed");
    ok(&["relax", s(&p), "-o", s(&bare), "-q"]);
    assert_eq!(
        amorph_io::read_any(&bare, None).unwrap().config,
        amorph_io::read_any(&p, None).unwrap().config
    );
}
