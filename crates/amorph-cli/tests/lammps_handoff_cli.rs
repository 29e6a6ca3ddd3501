//! The LAMMPS hand-off as a user runs it: `amorph cycle` with the paper's damped dynamics
//! (stopped on the total force, as LAMMPS's loop is), then `amorph lammps-deck` on the
//! same prepared packing, `lmp -in in.cycle` in the deck directory, and `amorph analyze`;
//! both engines' results are compared. Needs `lmp` (Debian: `apt-get install lammps`;
//! .ci/run installs it); without it the test says so and passes. AMORPH_HANDOFF_N sets
//! N (default 400, about 11 s of LAMMPS on one core) to measure larger systems by hand:
//! N = 2000 takes about 45 s of LAMMPS on one core, too long for a test. Measured on both:
//! the same step counts in both legs and E_1, E_f equal to ~1e-14 relative.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use amorph_cycle::CycleResults;
use amorph_cycle::lammps::lmp_available;

fn amorph(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_amorph"))
        .args(args)
        .output()
        .expect("amorph runs")
}

fn ok(args: &[&str]) -> String {
    let o = amorph(args);
    assert!(
        o.status.success(),
        "amorph {args:?} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn fails(args: &[&str]) -> String {
    let o = amorph(args);
    assert!(!o.status.success(), "amorph {args:?} should have failed");
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn dir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("lammps-handoff")
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn results(run: &Path) -> CycleResults {
    serde_json::from_slice(&std::fs::read(run.join("results.json")).unwrap()).unwrap()
}

fn lmp(deck: &Path) -> f64 {
    let t0 = Instant::now();
    let o = Command::new("lmp")
        .current_dir(deck)
        .args(["-in", "in.cycle", "-log", "log.lammps", "-nocite"])
        .output()
        .expect("lmp runs");
    assert!(
        o.status.success(),
        "LAMMPS failed: {}",
        String::from_utf8_lossy(&o.stdout)
    );
    t0.elapsed().as_secs_f64()
}

/// Per-disk contact counts of a stored state (the contact network, up to which pairs).
fn state(path: &Path) -> (amorph_io::Config, Vec<u32>) {
    let f = amorph_io::read_config(path).unwrap();
    let c = f.meta.contact.unwrap();
    let (_, counts) = amorph_contact::observe(&f.config, c).unwrap();
    (f.config, counts)
}

const DAMPING: [&str; 6] = ["--dt", "5e-4", "--gamma-n", "50", "--gamma-viscous", "2"];

#[test]
fn a_cycle_handed_to_lammps_gives_our_results() {
    if !lmp_available() {
        eprintln!("SKIPPED a_cycle_handed_to_lammps_gives_our_results: lmp not on PATH");
        return;
    }
    let n = std::env::var("AMORPH_HANDOFF_N").unwrap_or_else(|_| "400".into());
    let d = dir(&format!("n{n}"));
    let s = |f: &str| d.join(f).to_str().unwrap().to_string();
    // our cycle: P = 30, ε = 5 %, damped dynamics stopped on the total force
    let t0 = Instant::now();
    let mut a = vec![
        "cycle",
        "--n",
        &n,
        "--pressure",
        "30",
        "--seed",
        "1",
        "--wall-reff",
        "lammps",
        "--inflation",
        "0.05",
        "--dynamics",
        "dem",
        "--stop-on",
        "total",
        "--dem-max-steps",
        "2000000",
        "--quiet",
    ];
    a.extend_from_slice(&DAMPING);
    let ours_dir = s("ours");
    a.extend_from_slice(&["--out", &ours_dir]);
    ok(&a);
    let t_ours = t0.elapsed().as_secs_f64();
    // the same packing handed to LAMMPS
    let deck = s("deck");
    let mut a = vec![
        "lammps-deck",
        &ours_dir,
        "--inflation",
        "0.05",
        "--max-steps",
        "2000000",
        "--out",
        &deck,
        "--quiet",
    ];
    let prepared = format!("{ours_dir}/configs/prepared.cbor");
    a[1] = &prepared;
    a.extend_from_slice(&DAMPING);
    ok(&a);
    // analyze before LAMMPS ran: a clear error
    let e = fails(&["analyze", &deck, "--out", &s("early")]);
    assert!(e.contains("has not run"), "{e}");
    let t_lmp = lmp(Path::new(&deck));
    let theirs_dir = s("theirs");
    ok(&["analyze", &deck, "--out", &theirs_dir, "--quiet"]);
    // analysing the same deck again replaces its analysis, to the same bytes; an
    // `amorph cycle` run directory is refused and left as it was
    let first = std::fs::read(Path::new(&theirs_dir).join("results.json")).unwrap();
    ok(&["analyze", &deck, "--out", &theirs_dir, "--quiet"]);
    assert_eq!(
        first,
        std::fs::read(Path::new(&theirs_dir).join("results.json")).unwrap()
    );
    let before = std::fs::read(Path::new(&ours_dir).join("results.json")).unwrap();
    let e = fails(&["analyze", &deck, "--out", &ours_dir]);
    assert!(e.contains("would overwrite"), "{e}");
    assert_eq!(
        before,
        std::fs::read(Path::new(&ours_dir).join("results.json")).unwrap()
    );

    let (ours, theirs) = (
        results(Path::new(&ours_dir)),
        results(Path::new(&theirs_dir)),
    );
    let (a, b) = (&ours.rows[0], &theirs.rows[0]);
    let rel = |x: f64, y: f64| (x - y).abs() / y.abs();
    eprintln!(
        "N = {n}, P_b = {:.4}: amorph cycle {t_ours:.1} s (pack included), LAMMPS {t_lmp:.1} s (1 rank)",
        a.p_b
    );
    eprintln!("| | amorph | LAMMPS | relative difference |\n|---|---|---|---|");
    for (name, x, y) in [
        ("E_b", a.e_b, b.e_b),
        ("E_1", a.e_1, b.e_1),
        ("E_f", a.e_f, b.e_f),
        ("P_1", a.p_1, b.p_1),
        ("P_f", a.p_f, b.p_f),
        ("ΔE %", a.delta_e_percent, b.delta_e_percent),
    ] {
        eprintln!("| {name} | {x:.15e} | {y:.15e} | {:.1e} |", rel(x, y));
    }
    eprintln!(
        "| steps (inflation, deflation) | {:?} | {:?} | |",
        a.dem_steps, b.dem_steps
    );
    assert!(rel(a.e_b, b.e_b) < 1e-12, "the same start");

    // the same contact network in the relaxed states?
    let tag = "eps-0.0500";
    let mut same = true;
    let mut dx = 0.0f64;
    for st in ["inflated", "final"] {
        let f = format!("configs/{tag}-{st}.cbor");
        let (x, cx) = state(&Path::new(&ours_dir).join(&f));
        let (y, cy) = state(&Path::new(&theirs_dir).join(&f));
        same &= cx == cy;
        for (p, q) in x.pos.iter().zip(&y.pos) {
            dx = dx.max((*p - *q).length());
        }
    }
    eprintln!("same contact network: {same}; max |Δx| over both states {dx:.2e}");
    if same {
        assert!(
            rel(a.e_1, b.e_1) < 1e-6,
            "E_1 differs by {:e}",
            rel(a.e_1, b.e_1)
        );
        assert!(
            rel(a.e_f, b.e_f) < 1e-6,
            "E_f differs by {:e}",
            rel(a.e_f, b.e_f)
        );
    }
    // the profiles within their error bars
    for leg in ["inflation", "deflation"] {
        let f = format!("profiles/{tag}-{leg}.csv");
        let p = amorph_io::read_profile_csv(&Path::new(&ours_dir).join(&f)).unwrap();
        let q = amorph_io::read_profile_csv(&Path::new(&theirs_dir).join(&f)).unwrap();
        // (the deflation leg's bins are at the inflated positions: the same to round-off)
        assert_eq!(p.len(), q.len(), "{leg}: the same bins");
        for (x, y) in p.r.iter().zip(&q.r) {
            assert!((x - y).abs() < 1e-9, "{leg}: bins at r = {x} and {y}");
        }
        let worst = (0..p.len())
            .filter(|&k| p.count[k] > 1)
            .map(|k| {
                let e = p.err_r[k].hypot(q.err_r[k]).max(1e-300);
                (p.d_r[k] - q.d_r[k]).abs() / e
            })
            .fold(0.0, f64::max);
        eprintln!("{leg}: largest |Δd_r| / error bar = {worst:.2e}");
        if same {
            assert!(worst < 1e-3, "{leg}: profiles differ by {worst} error bars");
        }
    }
}
