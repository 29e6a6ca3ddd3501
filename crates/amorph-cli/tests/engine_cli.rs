//! End-to-end tests of the engine subcommands `pack`, `relax`, `eval` and `convert`,
//! through the `amorph` binary:
//! - a packing is relaxed (f_max < 1e-6) and `eval` prints one JSON object with the
//!   documented keys;
//! - CBOR → LAMMPS → CBOR changes no number `eval` reports;
//! - relaxing a relaxed file changes nothing;
//! - bad arguments and bad files exit non-zero with a message naming the problem.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use amorph_io as io;
use serde_json::Value;

fn amorph(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_amorph"))
        .args(args)
        .output()
        .expect("run amorph")
}

fn ok(args: &[&str]) -> Output {
    let o = amorph(args);
    assert!(
        o.status.success(),
        "amorph {args:?} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// Runs amorph, expects failure, returns stderr.
fn fails(args: &[&str]) -> String {
    let o = amorph(args);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(
        !o.status.success(),
        "amorph {args:?} should fail; stdout {}",
        String::from_utf8_lossy(&o.stdout)
    );
    assert!(o.stdout.is_empty(), "nothing on stdout on failure");
    err
}

fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("amorph-cli-engine")
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn eval(args: &[&str]) -> serde_json::Map<String, Value> {
    let o = ok(&[&["eval"], args].concat());
    let text = String::from_utf8(o.stdout).unwrap();
    assert_eq!(text.trim().lines().count(), 1, "one JSON object: {text}");
    match serde_json::from_str(&text).unwrap() {
        Value::Object(m) => m,
        v => panic!("not an object: {v}"),
    }
}

fn pack_phi(dir: &Path, extra: &[&str]) -> PathBuf {
    let p = dir.join("p.cbor");
    ok(&[
        &[
            "pack",
            "--n",
            "200",
            "--phi",
            "0.9",
            "--seed",
            "7",
            "-o",
            s(&p),
            "--quiet",
        ],
        extra,
    ]
    .concat());
    p
}

const KEYS: &[&str] = &[
    "n",
    "r_in",
    "r_out",
    "energy",
    "energy_per_disk",
    "pressure",
    "p_wall",
    "p_in",
    "f_max",
    "contacts",
    "rattlers",
    "phi",
    "z",
    "kn",
    "wall_reff",
    "format",
];

/// The numbers of an eval that describe the configuration (not the file).
const NUMBERS: &[&str] = &[
    "n",
    "r_in",
    "r_out",
    "energy",
    "energy_per_disk",
    "pressure",
    "p_wall",
    "p_in",
    "f_max",
    "contacts",
    "rattlers",
    "phi",
    "z",
    "inner_force_vec",
    "wall_force_vec",
];

#[test]
fn pack_then_eval_reports_a_relaxed_packing() {
    let d = scratch("pack_eval");
    let p = pack_phi(&d, &[]);
    let m = eval(&[s(&p)]);
    for k in KEYS {
        assert!(m.contains_key(*k), "eval JSON lacks {k}: {m:?}");
    }
    assert_eq!(m["n"], 200);
    assert!(m["f_max"].as_f64().unwrap() < 1e-6, "{}", m["f_max"]);
    assert!((m["phi"].as_f64().unwrap() - 0.9).abs() < 1e-12);
    assert!(m["energy"].as_f64().unwrap() > 0.0);
    assert!(m["pressure"].as_f64().unwrap() > 0.0);
    assert_eq!(m["seed"], 7);
    assert_eq!(m["format"], "cbor");
    assert_eq!(m["wall_reff"], "flat");
    // the file itself records how it was made
    let f = io::read_config(&p).unwrap();
    assert_eq!(f.meta.seed, Some(7));
    assert_eq!(f.meta.n, Some(200));
    assert!(f.meta.provenance["pack"].contains("--phi 0.9"));
}

#[test]
fn pack_is_deterministic_and_prints_a_summary() {
    let d = scratch("pack_summary");
    let (a, b) = (d.join("a.cbor"), d.join("b.cbor"));
    let o = ok(&[
        "pack",
        "--n",
        "60",
        "--phi",
        "0.88",
        "--seed",
        "3",
        "-o",
        s(&a),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    for word in [
        "N = 60",
        "r_out",
        "Φ",
        "P =",
        "E =",
        "F_max",
        "relaxations",
        "FIRE steps",
        "wall",
    ] {
        assert!(err.contains(word), "summary lacks {word:?}: {err}");
    }
    let o = ok(&[
        "pack",
        "--n",
        "60",
        "--phi",
        "0.88",
        "--seed",
        "3",
        "-o",
        s(&b),
        "--quiet",
    ]);
    assert!(
        o.stderr.is_empty(),
        "--quiet: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(
        io::read_config(&a).unwrap().config,
        io::read_config(&b).unwrap().config
    );
}

#[test]
fn pack_to_a_pressure_reaches_it() {
    let d = scratch("pack_pressure");
    let p = d.join("p.cbor");
    ok(&[
        "pack",
        "--n",
        "120",
        "--pressure",
        "50",
        "--pressure-tol",
        "0.02",
        "--seed",
        "2",
        "-o",
        s(&p),
        "--quiet",
    ]);
    let m = eval(&[s(&p)]);
    let pr = m["pressure"].as_f64().unwrap();
    assert!((pr - 50.0).abs() <= 0.02 * 50.0, "P = {pr}");
    assert!(m["f_max"].as_f64().unwrap() < 1e-6);
}

#[test]
fn convert_to_lammps_and_back_changes_no_number() {
    let d = scratch("convert");
    let p = pack_phi(&d, &[]);
    let (l, back, back2) = (d.join("p.data"), d.join("back.cbor"), d.join("back2.cbor"));
    ok(&["convert", s(&p), s(&l)]);
    assert!(
        std::fs::read_to_string(&l)
            .unwrap()
            .contains("Atoms # sphere")
    );
    // the wall radius comes from --r-out, or from the note amorph writes in the title
    let r_out = eval(&[s(&p)])["r_out"].as_f64().unwrap();
    let r = format!("{r_out:?}");
    ok(&["convert", s(&l), s(&back), "--r-out", &r]);
    ok(&["convert", s(&l), "--to", "cbor", s(&back2)]);
    let a = eval(&[s(&p)]);
    for other in [
        eval(&[s(&l)]),
        eval(&[s(&l), "--r-out", &r]),
        eval(&[s(&back)]),
        eval(&[s(&back2)]),
    ] {
        for k in NUMBERS {
            assert_eq!(a[*k], other[*k], "{k} differs after conversion");
        }
    }
    assert_eq!(
        io::read_config(&back).unwrap().config,
        io::read_config(&p).unwrap().config
    );
}

#[test]
fn relaxing_a_relaxed_file_is_a_no_op() {
    let d = scratch("relax_noop");
    let p = pack_phi(&d, &[]);
    let r = d.join("r.cbor");
    let o = ok(&["relax", s(&p), "-o", s(&r)]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains(" 0 FIRE steps"), "{err}");
    let (a, b) = (io::read_config(&p).unwrap(), io::read_config(&r).unwrap());
    assert_eq!(a.config, b.config);
    assert_eq!(a.meta.seed, b.meta.seed);
    let (ea, eb) = (eval(&[s(&p)]), eval(&[s(&r)]));
    for k in NUMBERS {
        assert_eq!(ea[*k], eb[*k], "{k}");
    }
}

/// `--scale-to R` moves the wall and scales the positions with it before relaxing: with
/// a tolerance no state misses, the output is the input scaled exactly (and compressed,
/// its pressure higher), and otherwise relaxed; R inside the central disk and R with
/// --r-out are refused.
#[test]
fn relax_scale_to_compresses_affinely() {
    let d = scratch("relax_scale_to");
    let p = pack_phi(&d, &[]);
    let a = io::read_config(&p).unwrap().config;
    let r_new = a.r_out * (1.0 - 1e-3);
    let scaled = d.join("scaled.cbor");
    let r = format!("{r_new:?}");
    ok(&[
        "relax",
        s(&p),
        "-o",
        s(&scaled),
        "--scale-to",
        &r,
        "--f-tol",
        "1e9",
        "--quiet",
    ]);
    let b = io::read_config(&scaled).unwrap().config;
    assert_eq!(b.r_out, r_new);
    assert_eq!((b.r_in, &b.radius), (a.r_in, &a.radius));
    for (x, y) in a.pos.iter().zip(&b.pos) {
        assert_eq!(*y, *x * (r_new / a.r_out), "not the affine image");
    }
    // every overlap grows under the affine compression, so the pressure does
    let (before, after) = (eval(&[s(&p)]), eval(&[s(&scaled)]));
    assert!(
        after["pressure"].as_f64().unwrap() > before["pressure"].as_f64().unwrap(),
        "compressed by 0.1 %, the pressure must rise: {} -> {}",
        before["pressure"],
        after["pressure"]
    );
    let relaxed = d.join("relaxed.cbor");
    ok(&[
        "relax",
        s(&p),
        "-o",
        s(&relaxed),
        "--scale-to",
        &r,
        "--quiet",
    ]);
    assert!(eval(&[s(&relaxed)])["f_max"].as_f64().unwrap() < 1e-6);
    let err = fails(&[
        "relax",
        s(&p),
        "-o",
        s(&relaxed),
        "--scale-to",
        "0.5",
        "--quiet",
    ]);
    assert!(err.contains("outside the central disk"), "{err}");
    let err = fails(&[
        "relax",
        s(&p),
        "-o",
        s(&relaxed),
        "--scale-to",
        &r,
        "--r-out",
        &r,
    ]);
    assert!(err.contains("cannot be used with"), "{err}");
}

/// Four disks piled onto each other around the central disk: far from relaxed.
const OVERLAPPING: &str = "amorph test: overlapping disks; r_out = 4\n\n5 atoms\n2 atom types\n\
-4 4 xlo xhi\n-4 4 ylo yhi\n-0.5 0.5 zlo zhi\n\nAtoms # sphere\n\n\
1 1 0.9 1 1.0 0.1 0\n2 1 1.3 1 1.3 0.4 0\n3 1 0.9 1 0.2 1.1 0\n4 1 1.3 1 -1.2 -0.3 0\n5 2 1.3 1 0 0 0\n";

#[test]
fn relax_reads_lammps_and_relaxes() {
    let d = scratch("relax_lammps");
    let inp = d.join("in.data");
    std::fs::write(&inp, OVERLAPPING).unwrap();
    let before = eval(&[s(&inp)]);
    assert!(before["f_max"].as_f64().unwrap() > 1.0);
    let out = d.join("out.cbor");
    ok(&[
        "relax",
        s(&inp),
        "-o",
        s(&out),
        "--quiet",
        "--wall-reff",
        "lammps",
    ]);
    let after = eval(&[s(&out)]);
    assert!(after["f_max"].as_f64().unwrap() < 1e-6);
    assert_eq!(
        after["wall_reff"], "lammps",
        "the relaxation's convention is recorded"
    );
    assert_eq!(after["n"], 4);
}

#[test]
fn non_convergence_is_an_error_that_says_how_far_it_got() {
    let d = scratch("relax_fail");
    let inp = d.join("in.data");
    std::fs::write(&inp, OVERLAPPING).unwrap();
    let out = d.join("out.cbor");
    let err = fails(&[
        "relax",
        s(&inp),
        "-o",
        s(&out),
        "--max-steps",
        "3",
        "--quiet",
    ]);
    assert!(err.contains("did not converge"), "{err}");
    assert!(
        err.contains("F_max") && err.contains("after 3 steps"),
        "{err}"
    );
    assert!(err.contains("--max-steps"), "advice: {err}");
    assert!(!out.exists(), "nothing written on failure");
}

#[test]
fn wall_reff_is_accepted_and_recorded() {
    let d = scratch("wall_reff");
    let p = pack_phi(&d, &["--wall-reff", "lammps"]);
    let m = eval(&[s(&p)]);
    assert_eq!(m["wall_reff"], "lammps");
    assert!(m["f_max"].as_f64().unwrap() < 1e-6);
    // evaluated with the other convention, the wall contacts change the energy
    let flat = eval(&[s(&p), "--wall-reff", "flat"]);
    assert_eq!(flat["wall_reff"], "flat");
    assert_ne!(flat["energy"], m["energy"]);
}

#[test]
fn bad_arguments_are_named() {
    let d = scratch("bad_args");
    let o = d.join("o.cbor");
    let o = s(&o);
    let cases: &[(&[&str], &[&str])] = &[
        (
            &["pack", "--n", "0", "--phi", "0.9", "--seed", "1", "-o", o],
            &["--n", "at least 1"],
        ),
        (
            &[
                "pack",
                "--n",
                "10",
                "--phi",
                "0.9",
                "--pressure",
                "1",
                "--seed",
                "1",
                "-o",
                o,
            ],
            &["--pressure", "--phi", "cannot be used with"],
        ),
        (
            &[
                "pack",
                "--n",
                "10",
                "--pressure",
                "-1",
                "--seed",
                "1",
                "-o",
                o,
            ],
            &["--pressure", "positive"],
        ),
        (
            &["pack", "--n", "10", "--phi", "1.5", "--seed", "1", "-o", o],
            &["--phi", "between 0 and 1"],
        ),
        (
            &["pack", "--n", "10", "--seed", "1", "-o", o],
            &["--pressure", "--phi", "--r-out"],
        ),
        (
            &[
                "pack",
                "--n",
                "10",
                "--phi",
                "0.9",
                "--pressure-tol",
                "0.1",
                "--seed",
                "1",
                "-o",
                o,
            ],
            &["--pressure-tol", "--phi"],
        ),
        (
            &[
                "pack", "--n", "10", "--phi", "0.9", "--seed", "1", "-o", o, "--f-tol", "0",
            ],
            &["--f-tol", "positive"],
        ),
        (
            &[
                "pack",
                "--n",
                "10",
                "--phi",
                "0.9",
                "--seed",
                "1",
                "-o",
                o,
                "--wall-reff",
                "round",
            ],
            &["--wall-reff", "flat", "lammps"],
        ),
        (
            &["eval", "/nonexistent/amorph.cbor"],
            &["cannot read", "/nonexistent/amorph.cbor"],
        ),
        (&["convert", "a.cbor"], &["<OUT>"]),
    ];
    for (args, words) in cases {
        let err = fails(args);
        for w in *words {
            assert!(
                err.contains(w),
                "amorph {args:?}: message lacks {w:?}: {err}"
            );
        }
    }
    assert!(!Path::new(o).exists());
}

#[test]
fn bad_files_are_named() {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/bad");
    let f = |n: &str| data.join(n).to_str().unwrap().to_string();
    let err = fails(&["eval", &f("missing_r_out.data")]);
    assert!(err.contains("--r-out"), "{err}");
    let err = fails(&["eval", &f("truncated.cbor")]);
    assert!(
        err.contains("truncated") && err.contains("re-generate"),
        "{err}"
    );
    let err = fails(&[
        "relax",
        &f("wrong_version.cbor"),
        "-o",
        "/nonexistent/x.cbor",
    ]);
    assert!(err.contains("version 99"), "{err}");
    let err = fails(&[
        "convert",
        &f("no_central.data"),
        "/nonexistent/x.cbor",
        "--r-out",
        "3",
    ]);
    assert!(err.contains("origin"), "{err}");
    let err = fails(&["eval", &f("malformed_atoms.data")]);
    assert!(err.contains("malformed_atoms.data:10:"), "{err}");
    // an output format that cannot be told from the extension
    let d = scratch("bad_files");
    let p = pack_phi(&d, &[]);
    let err = fails(&["convert", s(&p), s(&d.join("x.txt"))]);
    assert!(err.contains("--to"), "{err}");
    // a wall radius that cuts through the disks: the library names r_out, the CLI its flag
    let err = fails(&["eval", s(&p), "--r-out", "1.0"]);
    assert!(
        err.contains("r_out = 1") && err.contains("--r-out"),
        "{err}"
    );
}

#[test]
fn convert_writes_xyz_and_standard_output() {
    let d = scratch("outputs");
    let p = pack_phi(&d, &[]);
    let cfg = io::read_config(&p).unwrap().config;
    // `.xyz` picks extended XYZ
    let x = d.join("p.xyz");
    ok(&["convert", s(&p), s(&x)]);
    let text = std::fs::read_to_string(&x).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some((cfg.n() + 1).to_string().as_str()));
    let header = lines.next().unwrap();
    assert!(
        header.contains("Properties=species:S:1:pos:R:3:radius:R:1"),
        "{header}"
    );
    assert_eq!(lines.count(), cfg.n() + 1);
    // `-` is standard output: LAMMPS text, byte for byte what the file would hold
    let o = ok(&["convert", s(&p), "-", "--to", "lammps"]);
    assert_eq!(o.stdout, io::format_lammps_data(&cfg).into_bytes());
    assert!(!d.join("-").exists(), "`-` is not a file name");
    // binary CBOR to a pipe (not a terminal) is allowed and reads back
    let o = ok(&["convert", s(&p), "-", "--to", "cbor"]);
    let back = io::decode_config(&o.stdout, Path::new("stdout")).unwrap();
    assert_eq!(back.config, cfg);
    // `-` without --to: the format cannot be told
    let err = fails(&["convert", s(&p), "-"]);
    assert!(err.contains("--to"), "{err}");
}

#[cfg(unix)]
#[test]
fn convert_into_a_fifo_writes_through() {
    use std::os::unix::fs::FileTypeExt;
    let d = scratch("fifo");
    let p = pack_phi(&d, &[]);
    let fifo = d.join("pipe.data");
    assert!(
        Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success()
    );
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || std::fs::read(&fifo).unwrap())
    };
    ok(&["convert", s(&p), s(&fifo)]);
    let got = reader.join().unwrap();
    let cfg = io::read_config(&p).unwrap().config;
    assert_eq!(got, io::format_lammps_data(&cfg).into_bytes());
    assert!(std::fs::metadata(&fifo).unwrap().file_type().is_fifo());
}
