//! `amorph md` and `--dynamics dem` as a user runs them: a run split in two through a
//! file (CBOR or LAMMPS data, velocities included) is the same trajectory as one run, and
//! bad damped-dynamics values are refused by name.

use std::path::{Path, PathBuf};
use std::process::Command;

fn amorph(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_amorph"))
        .args(args)
        .output()
        .expect("amorph runs")
}

fn ok(args: &[&str]) {
    let o = amorph(args);
    assert!(
        o.status.success(),
        "amorph {args:?} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

fn dir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("md-cli")
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn state(path: &Path) -> (Vec<[f64; 2]>, Vec<[f64; 2]>) {
    let l = amorph_io::read_any(path, None).unwrap();
    let v = l.velocities.expect("md writes velocities");
    (
        l.config.pos.iter().map(|p| [p.x, p.y]).collect(),
        v.iter().map(|p| [p.x, p.y]).collect(),
    )
}

#[test]
fn a_run_continues_through_either_file_format_exactly() {
    // `amorph md` on a file with velocities continues from them; CBOR and LAMMPS data
    // keep positions and velocities exactly, so both continuations give the same bits.
    // (Like LAMMPS's `run`, a continuation evaluates the dashpots at the stored
    // full-step velocities, so it differs at O(dt) from one uninterrupted run.)
    let d = dir("split");
    let s = |f: &str| d.join(f).to_str().unwrap().to_string();
    ok(&[
        "pack",
        "--n",
        "300",
        "--pressure",
        "1",
        "--seed",
        "2",
        "-o",
        &s("p.cbor"),
        "--quiet",
    ]);
    let common = [
        "--dt",
        "2e-4",
        "--gamma-n",
        "200",
        "--gamma-viscous",
        "0.5",
        "--r-in",
        "0.75",
        "--quiet",
    ];
    let run = |inp: &str, out: &str, steps: &str| {
        let mut a = vec!["md", inp, "-o", out, "--steps", steps];
        a.extend_from_slice(&common);
        ok(&a);
    };
    run(&s("p.cbor"), &s("whole.cbor"), "400");
    for ext in ["cbor", "data"] {
        let half = s(&format!("half.{ext}"));
        run(&s("p.cbor"), &half, "200");
        let (_, v) = state(Path::new(&half));
        assert!(
            v.iter().any(|v| v[0] != 0.0),
            "the inflation sets disks moving"
        );
        run(&half, &s(&format!("rest-{ext}.cbor")), "200");
    }
    assert_eq!(state(&d.join("half.cbor")), state(&d.join("half.data")));
    let (a, b) = (
        state(&d.join("rest-cbor.cbor")),
        state(&d.join("rest-data.cbor")),
    );
    assert_eq!(a, b, "continuing from .cbor and from .data differ");
    let (w, _) = state(&d.join("whole.cbor"));
    let dx = w
        .iter()
        .zip(&a.0)
        .map(|(p, q)| (p[0] - q[0]).abs().max((p[1] - q[1]).abs()))
        .fold(0.0, f64::max);
    assert!(
        dx > 0.0 && dx < 1e-3,
        "continuation vs one run: max |Δx| = {dx}"
    );
}

#[test]
fn bad_damped_dynamics_values_are_refused_by_name() {
    let d = dir("bad");
    let p = d.join("p.cbor");
    let p = p.to_str().unwrap();
    ok(&[
        "pack", "--n", "50", "--r-out", "8", "--seed", "1", "-o", p, "--quiet",
    ]);
    let out = d.join("o.cbor");
    let out = out.to_str().unwrap();
    for (flags, name) in [
        (vec!["--dt", "0"], "dt"),
        (vec!["--dt", "-1e-3"], "dt"),
        (vec!["--dt", "inf"], "dt"),
        (vec!["--gamma-n", "-1"], "gamma_n"),
        (vec!["--gamma-n", "nan"], "gamma_n"),
        (vec!["--gamma-viscous", "-2"], "gamma_viscous"),
    ] {
        let mut a = vec!["md", p, "-o", out, "--steps", "10"];
        a.extend_from_slice(&flags);
        let o = amorph(&a);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && err.contains(name),
            "{flags:?}: {err}"
        );
        assert!(!Path::new(out).exists(), "{flags:?} wrote an output");
    }
    // damped-dynamics flags without --dynamics dem are an error, not ignored
    let o = amorph(&["relax", p, "-o", out, "--gamma-n", "3"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--dynamics dem"));
    // relax with the paper's dynamics reaches F_max < f_tol and says how
    let o = amorph(&[
        "relax",
        p,
        "-o",
        out,
        "--dynamics",
        "dem",
        "--gamma-n",
        "200",
        "--gamma-viscous",
        "2",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("damped"));
    let l = amorph_io::read_any(Path::new(out), None).unwrap();
    let (obs, _) =
        amorph_contact::observe(&l.config, amorph_contact::ContactParams::default()).unwrap();
    assert!(obs.f_max < 1e-6, "F_max {}", obs.f_max);
}
