//! The preparation flags as a user gives them: `--compress` (the research line's stepwise
//! compression), `--anneal` and `--wall-kn-factor` reach the packing, `amorph pack` and a
//! run file agree, and misuse is refused by name.

use std::path::{Path, PathBuf};
use std::process::Command;

fn amorph(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_amorph"))
        .args(args)
        .output()
        .expect("amorph runs")
}

fn dir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("prep-cli")
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `amorph cycle ARGS -q --out OUT`, which must succeed; its results.json.
fn cycle_results(args: &[&str], out: &Path) -> serde_json::Value {
    let mut a = vec!["cycle"];
    a.extend_from_slice(args);
    a.extend_from_slice(&["-q", "--out", out.to_str().unwrap()]);
    let o = amorph(&a);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&std::fs::read(out.join("results.json")).unwrap()).unwrap()
}

#[test]
fn compression_and_a_stiff_wall_reach_the_packing() {
    let d = dir("compress");
    let out = d.join("p.cbor");
    let o = amorph(&[
        "pack",
        "--n",
        "300",
        "--pressure",
        "2",
        "--seed",
        "1",
        "--compress",
        "0.05",
        "--phi-dilute",
        "0.8",
        "--wall-kn-factor",
        "5",
        "-q",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let l = amorph_io::read_any(&out, None).unwrap();
    let c = l
        .meta
        .and_then(|m| m.contact)
        .expect("the contact law is recorded");
    assert_eq!(c.wall_kn_factor, 5.0);
    let obs = amorph_contact::observe(&l.config, c).unwrap().0;
    assert!((obs.pressure - 2.0).abs() <= 0.02, "P = {}", obs.pressure);
    assert!(obs.f_max < 1e-6);
    // the same packing without the stiff wall is another packing
    let soft = d.join("soft.cbor");
    let o = amorph(&[
        "pack",
        "--n",
        "300",
        "--pressure",
        "2",
        "--seed",
        "1",
        "--compress",
        "0.05",
        "--phi-dilute",
        "0.8",
        "-q",
        "-o",
        soft.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = amorph_io::read_any(&soft, None).unwrap();
    assert_ne!(s.config.r_out, l.config.r_out);
}

#[test]
fn preparation_flags_are_checked() {
    let d = dir("bad");
    let out = d.join("p.cbor");
    let o = out.to_str().unwrap();
    for (args, says) in [
        (
            vec![
                "pack",
                "--n",
                "300",
                "--pressure",
                "2",
                "--seed",
                "1",
                "--phi-dilute",
                "0.8",
                "-o",
                o,
            ],
            "--compress",
        ),
        (
            vec![
                "pack",
                "--n",
                "300",
                "--pressure",
                "2",
                "--seed",
                "1",
                "--compress",
                "-0.05",
                "-o",
                o,
            ],
            "--compress",
        ),
        (
            vec![
                "pack",
                "--n",
                "300",
                "--pressure",
                "2",
                "--seed",
                "1",
                "--anneal",
                "0",
                "-o",
                o,
            ],
            "--anneal",
        ),
        (
            vec![
                "pack",
                "--n",
                "300",
                "--pressure",
                "2",
                "--seed",
                "1",
                "--wall-kn-factor",
                "0",
                "-o",
                o,
            ],
            "--wall-kn-factor",
        ),
        (
            vec![
                "pack",
                "--n",
                "300",
                "--phi",
                "0.85",
                "--seed",
                "1",
                "--compress",
                "0.05",
                "--phi-dilute",
                "0.9",
                "-o",
                o,
            ],
            "already denser",
        ),
    ] {
        let r = amorph(&args);
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(!r.status.success(), "{args:?} should fail");
        assert!(err.contains(says), "{args:?}: {err}");
    }
    assert!(!out.exists(), "a refused run writes nothing");
}

/// A run file's `route` and `anneal` under `[pack]` are the flags' equivalents.
#[test]
fn run_file_takes_the_route_and_annealing() {
    let d = dir("runfile");
    let f = d.join("run.toml");
    std::fs::write(
        &f,
        "inflations = [0.05]\n[pack]\nn = 200\nseed = 4\nroute = { Compress = { step = 0.05, phi_dilute = 0.8 } }\nanneal = { cycles = 1, inflation = 0.05 }\n[pack.target]\nPressure = { p = 30.0, rel_tol = 0.01 }\n",
    )
    .unwrap();
    let out = d.join("run");
    let res = cycle_results(&["--config", f.to_str().unwrap()], &out);
    let pack = &res["params"]["pack"];
    assert_eq!(pack["route"]["Compress"]["step"], 0.05);
    assert_eq!(pack["anneal"]["cycles"], 1);
}

/// `--pressure-search enthalpy|bracket` reaches the packing: both meet the pressure (as
/// different packings), an unknown method is refused by name, and a run file's
/// `pressure_search` is recorded with the cycle's parameters.
#[test]
fn the_pressure_search_method_is_chosen_by_flag_and_run_file() {
    let d = dir("pressure-search");
    let mut configs = Vec::new();
    for m in ["enthalpy", "bracket"] {
        let out = d.join(format!("{m}.cbor"));
        let o = amorph(&[
            "pack",
            "--n",
            "300",
            "--pressure",
            "30",
            "--seed",
            "2",
            "--pressure-search",
            m,
            "-o",
            out.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{err}");
        assert!(err.contains("force evaluations"), "{err}");
        let l = amorph_io::read_any(&out, None).unwrap();
        let obs = amorph_contact::observe(&l.config, Default::default())
            .unwrap()
            .0;
        assert!(
            (obs.pressure - 30.0).abs() <= 0.3,
            "{m}: P = {}",
            obs.pressure
        );
        assert!(obs.f_max < 1e-6);
        configs.push(l.config);
    }
    assert_ne!(configs[0], configs[1], "two methods, two histories");
    let o = amorph(&[
        "pack",
        "--n",
        "300",
        "--pressure",
        "30",
        "--seed",
        "2",
        "--pressure-search",
        "newton",
        "-o",
        d.join("x.cbor").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("newton"));

    let f = d.join("run.toml");
    std::fs::write(
        &f,
        "inflations = [0.05]\n[pack]\nn = 200\nseed = 4\npressure_search = \"Enthalpy\"\n[pack.target]\nPressure = { p = 30.0, rel_tol = 0.01 }\n",
    )
    .unwrap();
    let out = d.join("run");
    let res = cycle_results(&["--config", f.to_str().unwrap()], &out);
    assert_eq!(res["params"]["pack"]["pressure_search"], "Enthalpy");
}

/// `amorph pack --n 500 --pressure 0.41 --seed 2 -q EXTRA -o OUT`.
fn pack_500(out: &Path, extra: &[&str]) -> std::process::Output {
    let mut a = vec![
        "pack",
        "--n",
        "500",
        "--pressure",
        "0.41",
        "--seed",
        "2",
        "-q",
    ];
    a.extend_from_slice(extra);
    a.extend_from_slice(&["-o", out.to_str().unwrap()]);
    amorph(&a)
}

/// `--adaptive-dt-max` as a user gives it: bare (0.9) before the input file without taking
/// it for its value, `=F` with a fraction; it changes the FIRE trajectory (another
/// relaxed state, the same pressure within the tolerance); a fraction outside (0, 1) is
/// refused by name.
#[test]
fn the_adaptive_time_step_flag_reaches_fire() {
    let d = dir("adaptive");
    let (fixed, adapt) = (d.join("fixed.cbor"), d.join("adapt.cbor"));
    let pack = |out: &Path, extra: &[&str]| {
        let o = pack_500(out, extra);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        amorph_io::read_any(out, None).unwrap().config
    };
    let a = pack(&fixed, &[]);
    let b = pack(&adapt, &["--adaptive-dt-max"]);
    assert_ne!(a.pos, b.pos, "the adaptive step changes the trajectory");
    // a bare flag is the library's fraction for this bound
    let explicit = format!(
        "--adaptive-dt-max={}",
        amorph_contact::CURVATURE_BOUND_DT_FRACTION
    );
    let c = pack(&d.join("explicit.cbor"), &[explicit.as_str()]);
    assert_eq!(b.pos, c.pos, "bare = {explicit}");
    let p = |c: &amorph_contact::Config| {
        amorph_contact::observe(c, amorph_contact::ContactParams::default())
            .unwrap()
            .0
            .pressure
    };
    assert!((p(&b) - 0.41).abs() <= 0.01 * 0.41, "P = {}", p(&b));
    let relaxed = d.join("relaxed.cbor");
    let o = amorph(&[
        "relax",
        "--adaptive-dt-max",
        adapt.to_str().unwrap(),
        "-q",
        "-o",
        relaxed.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = amorph(&[
        "relax",
        adapt.to_str().unwrap(),
        "--adaptive-dt-max=1.5",
        "-o",
        relaxed.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("--adaptive-dt-max") && err.contains("between 0 and 1"),
        "{err}"
    );
}

/// `--n-delay` and `--restart-region` (pack) and `--prep-n-delay` and
/// `--prep-restart-region` (cycle) set FIRE's N_delay and regional restarts of the
/// preparation: another trajectory, the same pressure within the tolerance; in a cycle
/// the cycle's relaxations keep the default FIRE (recorded apart in the parameters); 0 is
/// refused by name.
#[test]
fn the_preparation_fire_flags_reach_its_fire_only() {
    let d = dir("prep-fire");
    let read = |out: &Path| amorph_io::read_any(out, None).unwrap().config;
    let plain = d.join("plain.cbor");
    assert!(pack_500(&plain, &[]).status.success());
    let default = serde_json::to_value(amorph_fire::FireParams::default()).unwrap();
    for (flag, key, value) in [
        ("n-delay", "n_delay", 5),
        ("restart-region", "restart_region", 64),
    ] {
        let (pack_flag, v) = (format!("--{flag}"), value.to_string());
        let set = d.join(format!("{key}.cbor"));
        let o = pack_500(&set, &[&pack_flag, &v]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let (a, b) = (read(&plain), read(&set));
        assert_ne!(a.pos, b.pos, "{pack_flag} changes the trajectory");
        let p = amorph_contact::observe(&b, amorph_contact::ContactParams::default())
            .unwrap()
            .0
            .pressure;
        assert!((p - 0.41).abs() <= 0.01 * 0.41, "{pack_flag}: P = {p}");
        let o = pack_500(&d.join("zero.cbor"), &[&pack_flag, "0"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(&pack_flag), "{err}");

        let out = d.join(format!("run-{key}"));
        let cycle_flag = format!("--prep-{flag}");
        let res = cycle_results(
            &[
                "--n",
                "200",
                "--pressure",
                "30",
                "--seed",
                "4",
                "--inflation",
                "0.05",
                &cycle_flag,
                &v,
            ],
            &out,
        );
        assert_eq!(
            res["params"]["pack"]["fire"][key], value,
            "{cycle_flag}: the preparation's"
        );
        assert_eq!(
            res["params"]["fire"], default,
            "{cycle_flag}: the cycle's relaxations keep theirs"
        );
    }
}

/// `amorph pack` killed (kill -9) in the middle of its preparation resumes with
/// `--resume` from its partial file to the packing of an uninterrupted run; without
/// `--resume`, or with other parameters, the partial file is refused by name and kept.
#[test]
fn a_killed_pack_resumes_to_the_same_packing() {
    let d = dir("killed-pack");
    // the bracket search: several relaxations, so the kill lands inside one of them
    let base = [
        "pack",
        "--n",
        "1500",
        "--pressure",
        "0.41",
        "--seed",
        "3",
        "--pressure-search",
        "bracket",
        "-q",
        "-o",
    ];
    let whole = d.join("whole.cbor");
    let o = amorph(&[&base[..], &[whole.to_str().unwrap()]].concat());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        !d.join("whole.cbor.partial.cbor").exists(),
        "a finished preparation leaves no partial file"
    );

    let out = d.join("killed.cbor");
    let partial = d.join("killed.cbor.partial.cbor");
    let args = [&base[..], &[out.to_str().unwrap()]].concat();
    let mut child = Command::new(env!("CARGO_BIN_EXE_amorph"))
        .args(&args)
        .env("AMORPH_SNAPSHOT_SECS", "0")
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // kill once the partial file has been rewritten a few times (past the initial
    // relaxation's first thousand steps)
    let t0 = std::time::Instant::now();
    let mut writes = 0;
    let mut last = None;
    while writes < 6 {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the preparation ended before it was killed"
        );
        assert!(t0.elapsed().as_secs() < 300, "no partial file after 300 s");
        let m = std::fs::metadata(&partial).and_then(|m| m.modified()).ok();
        if m.is_some() && m != last {
            writes += 1;
            last = m;
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(partial.exists() && !out.exists());

    // without --resume: refused, the partial file kept
    let o = amorph(&args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("--resume") && err.contains("killed.cbor.partial.cbor"),
        "{err}"
    );
    assert!(partial.exists());
    // with other parameters: refused, naming the difference
    let mut other = args.clone();
    other[4] = "0.42";
    other.push("--resume");
    let o = amorph(&other);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("target"), "{err}");
    assert!(partial.exists());

    // resumed: the same packing, and no partial file left
    let mut again = args.clone();
    again.retain(|a| *a != "-q");
    again.push("--resume");
    let o = Command::new(env!("CARGO_BIN_EXE_amorph"))
        .args(&again)
        .env("AMORPH_SNAPSHOT_SECS", "0")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("resuming the preparation inside its"), "{err}");
    assert!(!partial.exists());
    let bits = |p: &Path| {
        let c = amorph_io::read_any(p, None).unwrap().config;
        c.pos
            .iter()
            .flat_map(|q| [q.x.to_bits(), q.y.to_bits()])
            .chain([c.r_out.to_bits()])
            .collect::<Vec<_>>()
    };
    assert!(bits(&out) == bits(&whole), "the resumed packing differs");
}
