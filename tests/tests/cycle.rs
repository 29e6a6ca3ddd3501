//! End-to-end tests of the inflation–deflation cycle (physics.md §4, §7) through
//! `amorph_cycle::run_cycle`: outputs and the stable results.json interface, energy
//! bookkeeping checked against the stored configurations, the pressure dependence,
//! thread-count determinism, interrupt/resume, and the displacement fields.
//!
//! Small systems (N = 600–1100) so that the file runs in well under a minute. The
//! reference run (N = 600, P = 30, seed 2) is shared between tests through a `OnceLock`.

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use amorph_contact::{Config, is_rattler, observe};
use amorph_continuum::Solution;
use amorph_cycle::{
    CycleError, CycleEvent, CycleParams, CycleResults, Fields, Row, STABLE_ROW_KEYS, rattler_mask,
    run_cycle,
};
use amorph_io::read_config;
use amorph_packing::{PackParams, Target};

const N: usize = 600;
const P_HIGH: f64 = 30.0;
/// The paper's anomalous pressure; the search reaches it robustly at N = 600.
const P_LOW: f64 = 0.41;
const INFLATIONS: [f64; 2] = [0.1, 0.25];
const REF_SEED: u64 = 2;

fn params(n: usize, seed: u64, p: f64, inflations: &[f64]) -> CycleParams {
    CycleParams {
        pack: PackParams {
            n,
            seed,
            target: Target::Pressure { p, rel_tol: 0.02 },
            ..PackParams::default()
        },
        inflations: inflations.to_vec(),
        ..CycleParams::default()
    }
}

/// A fresh (removed, not yet created) directory under the target's temp dir.
fn fresh_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("amorph-cycle-e2e")
        .join(name);
    if dir.exists() {
        std::fs::remove_dir_all(&dir).unwrap();
    }
    dir
}

fn go(_: &CycleEvent) -> ControlFlow<()> {
    ControlFlow::Continue(())
}

struct Run {
    dir: PathBuf,
    results: CycleResults,
}

fn run(name: &str, p: &CycleParams) -> Run {
    let dir = fresh_dir(name);
    let results = run_cycle(p, &dir, false, &mut go)
        .unwrap_or_else(|e| panic!("run_cycle {name} ({p:?}) failed: {e}"));
    Run { dir, results }
}

fn reference_params() -> CycleParams {
    params(N, REF_SEED, P_HIGH, &INFLATIONS)
}

/// The shared reference run: N = 600, P = 30, ε = 10 %, 25 %.
fn reference() -> &'static Run {
    static REF: OnceLock<Run> = OnceLock::new();
    REF.get_or_init(|| run("reference", &reference_params()))
}

fn tag(eps: f64) -> String {
    format!("eps-{eps:.4}")
}

fn config(dir: &Path, stage: &str) -> Config {
    let path = dir.join("configs").join(format!("{stage}.cbor"));
    read_config(&path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .config
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs()).max(f64::MIN_POSITIVE)
}

// ------------------------------------------------------------------ 1, 2, 6: one run

/// μ as physics.md §8 defines it, recomputed from the row's stored fit: the inflated
/// central-disk force per unit length of the original r_in, ΔP_in = −μ σ̂_rr(r_in).
/// NaN when that is not a positive finite number (the documented NaN case besides a
/// failed fit).
fn mu_from_row(row: &Row, r_in: f64) -> f64 {
    let f = row.inflation_fit.fit.as_ref().expect("inflation fit");
    let sol = Solution::new(&f.params(), &row.inflation_fit.geometry, f.bc()).unwrap();
    let srr = sol.eval(r_in).sigma_rr;
    let p_in_1 = row.p_in_1 * (r_in * (1.0 + row.inflation)) / r_in;
    let mu = (p_in_1 - row.p_in_b) / -srr;
    if mu.is_finite() && mu > 0.0 {
        mu
    } else {
        f64::NAN
    }
}

#[test]
fn reference_cycle_outputs_energies_and_fields() {
    let Run { dir, results } = reference();
    let p = reference_params();
    assert_eq!(results.params, p);
    assert_eq!(results.rows.len(), INFLATIONS.len());
    let prep = &results.prepared;
    assert!(
        (prep.pressure - P_HIGH).abs() <= 0.02 * P_HIGH,
        "P_b = {}",
        prep.pressure
    );
    let r_in = p.pack.r_in;

    // ---- 1. files and the stable interface of results.json
    for stage in ["prepared"].into_iter().map(String::from).chain(
        INFLATIONS
            .iter()
            .flat_map(|&e| [format!("{}-inflated", tag(e)), format!("{}-final", tag(e))]),
    ) {
        for sub in ["configs", "checkpoints"] {
            let f = dir.join(sub).join(format!("{stage}.cbor"));
            assert!(f.is_file(), "missing {}", f.display());
        }
    }
    for &eps in &INFLATIONS {
        for leg in ["inflation", "deflation", "fit"] {
            let f = dir.join("profiles").join(format!("{}-{leg}.csv", tag(eps)));
            let text = String::from_utf8(read(&f)).unwrap();
            let mut lines = text.lines();
            let header = lines.next().unwrap_or("");
            let expect = if leg == "fit" {
                "r,d1_r_fit,d1_theta_fit,d2_r_fit,d2_theta_fit,d_r_elastic"
            } else {
                "r,d_r,d_theta,err_r,err_theta,count"
            };
            assert_eq!(header, expect, "{}", f.display());
            assert!(lines.count() > 2, "{} has almost no rows", f.display());
        }
    }
    let json: serde_json::Value =
        serde_json::from_slice(&read(&dir.join("results.json"))).expect("results.json is JSON");
    let rows = json["rows"].as_array().expect("rows[]");
    assert_eq!(rows.len(), INFLATIONS.len());
    // NaN is written as null; these are NaN exactly when μ could not be obtained
    const NAN_WITH_MU: [&str; 5] = [
        "mu",
        "dissipation_integral",
        "dissipation_integral_fit",
        "kappa_o2_i",
        "ratio",
    ];
    for (jrow, row) in rows.iter().zip(&results.rows) {
        let obj = jrow.as_object().expect("row object");
        for key in STABLE_ROW_KEYS {
            let v = obj
                .get(key)
                .unwrap_or_else(|| panic!("results.json rows[] lacks `{key}`"));
            if row.mu.is_nan() && NAN_WITH_MU.contains(&key) {
                assert!(v.is_null(), "{key} = {v}, expected null (NaN)");
            } else {
                assert!(v.is_number(), "{key} = {v} is not a number");
            }
        }
        assert_eq!(obj["inflation"].as_f64(), Some(row.inflation));
        assert_eq!(obj["e_b"].as_f64(), Some(row.e_b));
        assert_eq!(obj["delta_e"].as_f64(), Some(row.delta_e));
        assert_eq!(
            obj["chirality"].as_i64(),
            Some(i64::from(i8::from(row.chirality)))
        );
        // every top-level number is finite (JSON null = NaN/inf) except the μ family
        for (key, v) in obj {
            if v.is_null() {
                assert!(
                    row.mu.is_nan() && NAN_WITH_MU.contains(&key.as_str()),
                    "rows[].{key} is null (non-finite) in {row:?}"
                );
            }
        }
    }

    // results.json reads back into CycleResults and writes the same bytes, also with
    // the documented NaN (null) fields
    let bytes = read(&dir.join("results.json"));
    let back: CycleResults = serde_json::from_slice(&bytes).expect("results.json → CycleResults");
    assert_eq!(serde_json::to_vec_pretty(&back).unwrap(), bytes);
    let mut nan = results.clone();
    nan.rows[0].mu = f64::NAN;
    nan.rows[0].kappa_o2_i = f64::NAN;
    nan.rows[0].delta_e_percent = f64::INFINITY;
    let text = serde_json::to_vec_pretty(&nan).unwrap();
    let back: CycleResults = serde_json::from_slice(&text)
        .unwrap_or_else(|e| panic!("a results.json with null (NaN) fields must read back: {e}"));
    assert!(back.rows[0].mu.is_nan() && back.rows[0].kappa_o2_i.is_nan());
    assert_eq!(serde_json::to_vec_pretty(&back).unwrap(), text);

    for row in &results.rows {
        let eps = row.inflation;
        let ctx = format!("ε = {eps}");
        // both fits succeeded
        assert!(
            row.inflation_fit.fit.is_some() && row.inflation_fit.error.is_none(),
            "{ctx}: inflation fit failed: {:?}",
            row.inflation_fit.error
        );
        assert!(
            row.deflation_fit.fit.is_some() && row.deflation_fit.error.is_none(),
            "{ctx}: deflation fit failed: {:?}",
            row.deflation_fit.error
        );
        let finite = [
            ("e_b", row.e_b),
            ("p_b", row.p_b),
            ("e_1", row.e_1),
            ("p_1", row.p_1),
            ("e_f", row.e_f),
            ("p_f", row.p_f),
            ("delta_e", row.delta_e),
            ("delta_e_percent", row.delta_e_percent),
            ("kappa_e", row.kappa_e),
            ("kappa_o", row.kappa_o),
            ("lambda", row.lambda),
            ("chi2_dof", row.chi2_dof),
            (
                "dissipation_integral_per_mu",
                row.dissipation_integral_per_mu,
            ),
            ("delta_e_per_area", row.delta_e_per_area),
            ("elastic_chi2_dof", row.elastic_chi2_dof),
            ("p_in_b", row.p_in_b),
            ("p_in_1", row.p_in_1),
            ("p_wall_b", row.p_wall_b),
            ("p_wall_1", row.p_wall_1),
            ("p_wall_f", row.p_wall_f),
            ("residual_rms", row.residual_rms),
        ];
        for (name, v) in finite {
            assert!(v.is_finite(), "{ctx}: {name} = {v}");
        }
        assert!(row.kappa_e >= 0.0 && row.kappa_o >= 0.0 && row.chi2_dof > 0.0);
        // μ: NaN only in the documented case, otherwise the §6 formula
        let mu = mu_from_row(row, r_in);
        if mu.is_nan() {
            for (name, v) in [
                ("mu", row.mu),
                ("dissipation_integral", row.dissipation_integral),
                ("kappa_o2_i", row.kappa_o2_i),
            ] {
                assert!(v.is_nan(), "{ctx}: {name} = {v} but μ is not obtainable");
            }
        } else {
            assert!(close(row.mu, mu, 1e-12), "{ctx}: μ = {} vs {mu}", row.mu);
            assert!(close(
                row.dissipation_integral,
                row.dissipation_integral_per_mu * mu,
                1e-12
            ));
            for (name, v) in [
                ("dissipation_integral", row.dissipation_integral),
                ("dissipation_integral_fit", row.dissipation_integral_fit),
                ("kappa_o2_i", row.kappa_o2_i),
            ] {
                assert!(v.is_finite(), "{ctx}: {name} = {v}");
            }
        }

        // ---- 2. energy bookkeeping
        let en = &row.energies;
        let scale = [en.e_b(), en.e_b_plus(), en.e_1(), en.e_1_plus(), en.e_f()]
            .into_iter()
            .fold(0.0f64, |m, e| m.max(e.abs()));
        let tol = 1e-12 * scale;
        en.check_identity(tol)
            .unwrap_or_else(|e| panic!("{ctx}: {e}"));
        en.check_relaxations(tol)
            .unwrap_or_else(|e| panic!("{ctx}: {e}"));
        assert_eq!(row.delta_e, row.e_b - row.e_f, "{ctx}: ΔE ≠ E_b − E_f");
        assert_eq!(row.delta_e, en.delta_e());
        assert_eq!(
            (en.e_b(), en.e_1(), en.e_f()),
            (row.e_b, row.e_1, row.e_f),
            "{ctx}"
        );
        assert!(close(
            row.delta_e_percent,
            100.0 * row.delta_e / row.e_b,
            1e-14
        ));
        assert!(close(
            row.delta_e_per_area,
            row.delta_e / results.area,
            1e-14
        ));

        // independently, from the stored configurations
        let contact = p.pack.contact;
        let x_b = config(dir, "prepared");
        let x_1 = config(dir, &format!("{}-inflated", tag(eps)));
        let x_f = config(dir, &format!("{}-final", tag(eps)));
        assert_eq!(x_b.n(), N);
        assert_eq!(x_b.r_in, r_in);
        assert_eq!(x_f.r_in, r_in, "{ctx}: deflation restores r_in exactly");
        assert!(close(x_1.r_in, r_in * (1.0 + eps), 1e-15), "{ctx}");
        assert!(x_b.r_out == x_1.r_out && x_b.r_out == x_f.r_out);
        let (ob, cb) = observe(&x_b, contact).unwrap();
        let (o1, c1) = observe(&x_1, contact).unwrap();
        let (of, cf) = observe(&x_f, contact).unwrap();
        assert_eq!(ob, *prep, "prepared.cbor reproduces results.prepared");
        for (name, got, want) in [
            ("E_b", ob.energy, row.e_b),
            ("E_1", o1.energy, row.e_1),
            ("E_f", of.energy, row.e_f),
            ("P_b", ob.pressure, row.p_b),
            ("P_1", o1.pressure, row.p_1),
            ("P_f", of.pressure, row.p_f),
        ] {
            assert!(close(got, want, 1e-13), "{ctx}: {name} {got} vs row {want}");
        }
        for (name, o) in [("b", &ob), ("1", &o1), ("f", &of)] {
            assert!(
                o.f_max < p.pack.fire.f_tol,
                "{ctx}: state {name} not relaxed, F_max = {}",
                o.f_max
            );
        }
        // the instantaneous jumps: E_b⁺ (X_b with the inflated disk), E_1⁺ (X_1 deflated)
        let mut jump = x_b.clone();
        jump.r_in = x_1.r_in;
        let e_b_plus = observe(&jump, contact).unwrap().0.energy;
        let mut jump = x_1.clone();
        jump.r_in = r_in;
        let e_1_plus = observe(&jump, contact).unwrap().0.energy;
        assert!(close(en.e_b_plus(), e_b_plus, 1e-13), "{ctx}: E_b⁺");
        assert!(close(en.e_1_plus(), e_1_plus, 1e-13), "{ctx}: E_1⁺");
        assert!(en.w_in() > 0.0, "{ctx}: inflating into contacts costs work");

        // ---- 6. fields: rattler mask and residual
        let mask = rattler_mask(&[&cb, &c1, &cf]);
        let kept = mask.iter().filter(|&&m| m).count();
        assert_eq!(row.disks_used, kept, "{ctx}: disks_used");
        assert_eq!(cb.iter().filter(|&&c| is_rattler(c)).count(), prep.rattlers);
        assert!(prep.rattlers > 0, "a jammed N = 600 packing has rattlers");
        assert!(
            row.disks_used <= N - prep.rattlers,
            "{ctx}: {} disks used, but {} of {N} are rattlers in the prepared state",
            row.disks_used,
            prep.rattlers
        );
        for i in 0..N {
            if mask[i] {
                assert!(
                    !is_rattler(cb[i]) && !is_rattler(c1[i]) && !is_rattler(cf[i]),
                    "{ctx}: disk {i}"
                );
            }
        }
        for (leg, file) in [("inflation", 0), ("deflation", 1)] {
            let f = dir.join("profiles").join(format!("{}-{leg}.csv", tag(eps)));
            let text = String::from_utf8(read(&f)).unwrap();
            let binned: u64 = text
                .lines()
                .skip(1)
                .map(|l| l.rsplit(',').next().unwrap().parse::<u64>().unwrap())
                .sum();
            assert_eq!(
                binned, kept as u64,
                "{ctx}: {leg} profile ({file}) bins every kept disk exactly once"
            );
        }
        let fields = Fields::new(&x_b.pos, &x_1.pos, &x_f.pos);
        let res = fields.residual();
        let mut sum2 = 0.0;
        for i in 0..N {
            assert_eq!(fields.d1[i], x_1.pos[i] - x_b.pos[i]);
            assert_eq!(fields.d2[i], x_f.pos[i] - x_1.pos[i]);
            assert_eq!(res[i], fields.d1[i] + fields.d2[i]);
            let direct = x_f.pos[i] - x_b.pos[i];
            assert!(
                (res[i] - direct).length() <= 1e-12 * x_b.r_out,
                "{ctx}: disk {i}: d1 + d2 = {} but X_f − X_b = {direct}",
                res[i]
            );
            if mask[i] {
                sum2 += res[i].length_squared();
            }
        }
        let rms = (sum2 / kept as f64).sqrt();
        assert!(
            close(row.residual_rms, rms, 1e-12),
            "{ctx}: residual_rms {} vs {rms}",
            row.residual_rms
        );
    }
}

// ------------------------------------------------------------------ 3. pressure dependence

#[test]
fn pressure_dependence_of_the_cycle() {
    // P = 30 (quasi-elastic in the paper) and P = 0.41 (anomalous), seeds 1..=3.
    let mut table = Vec::new();
    for seed in 1..=3u64 {
        let high = if seed == REF_SEED {
            reference().results.clone()
        } else {
            run(
                &format!("pressure-high-{seed}"),
                &params(N, seed, P_HIGH, &INFLATIONS),
            )
            .results
        };
        let low = run(
            &format!("pressure-low-{seed}"),
            &params(N, seed, P_LOW, &INFLATIONS),
        )
        .results;
        table.push((seed, high, low));
    }
    eprintln!("seed    ε     P_b      E_b       W_in/E_b     ΔE/E_b    P_f");
    for (seed, high, low) in &table {
        for res in [high, low] {
            for row in &res.rows {
                eprintln!(
                    "{seed:4} {:5.2} {:7.3} {:10.4e} {:10.3e} {:+11.3e} {:7.3}",
                    row.inflation,
                    row.p_b,
                    row.e_b,
                    row.energies.w_in() / row.e_b,
                    row.delta_e / row.e_b,
                    row.p_f
                );
            }
        }
    }

    for (seed, high, low) in &table {
        let (ph, pl) = (high.prepared.pressure, low.prepared.pressure);
        assert!(
            (ph - P_HIGH).abs() <= 0.02 * P_HIGH,
            "seed {seed}: P = {ph}"
        );
        assert!((pl - P_LOW).abs() <= 0.02 * P_LOW, "seed {seed}: P = {pl}");
        // Hertz: E ∝ δ^{5/2}, P ∝ δ^{3/2}, so E_b ∝ P^{5/3} at nearly the same Φ
        // (measured 0.96 × the prediction)
        let scaling = (high.prepared.energy / low.prepared.energy) / (ph / pl).powf(5.0 / 3.0);
        assert!(
            (0.7..1.3).contains(&scaling),
            "seed {seed}: E_b(30)/E_b(0.41) = {} × (P ratio)^(5/3)",
            scaling
        );
        for (rh, rl) in high.rows.iter().zip(&low.rows) {
            // The kick d0 = ε r_in is 15–40× the typical overlap even at P = 30, so the
            // work W_in hardly depends on P while E_b falls as P^{5/3}: the relative
            // strength of the perturbation W_in/E_b is ~10³ times larger at P = 0.41
            // (measured 880–1120×; this is the robust part of the pressure dependence).
            let (sh, sl) = (rh.energies.w_in() / rh.e_b, rl.energies.w_in() / rl.e_b);
            assert!(
                sl > 100.0 * sh,
                "seed {seed}, ε = {}: W_in/E_b = {sl} at P = {P_LOW} vs {sh} at P = {P_HIGH}",
                rh.inflation
            );
            for r in [rh, rl] {
                // E_f ≥ 0 bounds the loss: ΔE/E_b ≤ 1 (1 means the cycle unjammed it)
                assert!(r.e_f >= 0.0 && r.delta_e <= r.e_b);
            }
        }
    }
    // Not asserted: the paper's ordering ΔE/E_b(P = 0.41) ≫ ΔE/E_b(P = 30) (N = 80,000).
    // At N = 600 ΔE/E_b has either sign at both pressures and |ΔE|/E_b at P = 30 exceeds
    // the one at low P for some seeds: with ε = 25 %, 14 of 16 seeds had the paper's
    // ordering of |ΔE|/E_b (medians 0.04 at P = 30, 0.3 at P = 0.5), with ε = 10 %, 7 of 8.
    // At N = 600 even P = 30 is far from linear response (W_in/E_b = 2–35); at
    // N = 80,000, E_b is ~130× larger and W_in/E_b ≪ 1 at P = 30.
}

// ------------------------------------------------------------------ 4. thread determinism

/// More than one contact chunk (CHUNK = 1024 disks), so the contact engine runs its
/// chunked parallel path with 2 threads. (FIRE's vector passes go parallel only from
/// 4 chunks of 4096 coordinates, N > 6144: too slow for this file.)
const N_PARALLEL: usize = 1100;
const _: () = assert!(N_PARALLEL > amorph_contact::CHUNK);

#[test]
fn results_are_identical_for_1_and_2_threads() {
    let p = params(N_PARALLEL, 4, P_HIGH, &[0.25]);
    let run_in = |threads: usize| {
        let dir = fresh_dir(&format!("threads-{threads}"));
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| run_cycle(&p, &dir, false, &mut go))
            .unwrap_or_else(|e| panic!("{threads} threads: {e}"));
        dir
    };
    let (a, b) = (run_in(1), run_in(2));
    assert_eq!(
        read(&a.join("results.json")),
        read(&b.join("results.json")),
        "results.json differs between 1 and 2 threads"
    );
    for stage in ["prepared", "eps-0.2500-inflated", "eps-0.2500-final"] {
        let f = format!("configs/{stage}.cbor");
        assert_eq!(read(&a.join(&f)), read(&b.join(&f)), "{f} differs");
    }
}

// ------------------------------------------------------------------ 5. interrupt and resume

#[test]
fn interrupted_and_resumed_run_equals_uninterrupted() {
    let p = reference_params();
    let dir = fresh_dir("resume");
    let mut stopped_at = None;
    let err = run_cycle(&p, &dir, false, &mut |ev| match ev {
        CycleEvent::Done(stage, _) if stage.contains("inflated") => {
            stopped_at = Some(stage.to_string());
            ControlFlow::Break(())
        }
        _ => ControlFlow::Continue(()),
    })
    .expect_err("the callback asked to stop");
    let stopped_at = stopped_at.expect("a Done(…inflated…) event");
    assert_eq!(stopped_at, "eps-0.1000-inflated");
    match &err {
        CycleError::Interrupted(stage) => assert_eq!(*stage, stopped_at),
        other => panic!("expected Interrupted, got {other:?}"),
    }
    assert!(dir.join("checkpoints/prepared.cbor").is_file());
    assert!(dir.join("checkpoints/eps-0.1000-inflated.cbor").is_file());
    assert!(!dir.join("checkpoints/eps-0.1000-final.cbor").exists());
    assert!(!dir.join("results.json").exists());
    let timed = || -> Vec<String> {
        let t: std::collections::BTreeMap<String, f64> =
            serde_json::from_slice(&read(&dir.join("timing.json"))).unwrap();
        assert!(t.values().all(|s| s.is_finite() && *s >= 0.0), "{t:?}");
        t.into_keys().collect()
    };
    // the finished stages' wall times are kept as they finish
    assert_eq!(timed(), ["eps-0.1000-inflated", "prepared"]);

    // without resume, a directory holding checkpoints is refused
    match run_cycle(&p, &dir, false, &mut go) {
        Err(CycleError::Directory(msg)) => assert!(msg.contains("already holds a run"), "{msg}"),
        other => panic!("expected a Directory error, got {other:?}"),
    }
    // resuming with other parameters is refused
    for other_params in [
        params(N, REF_SEED + 1, P_HIGH, &INFLATIONS),
        CycleParams {
            substeps: 2,
            ..p.clone()
        },
    ] {
        match run_cycle(&other_params, &dir, true, &mut go) {
            Err(e @ CycleError::ParamsMismatch { .. }) => {
                let m = e.to_string();
                assert!(m.contains("different parameters"), "{m}");
                // and says which
                assert!(m.contains("pack.seed:") || m.contains("substeps:"), "{m}");
            }
            other => panic!("expected a ParamsMismatch error, got {other:?}"),
        }
    }
    assert!(!dir.join("results.json").exists());

    // resume: finished stages are skipped, the rest is computed
    let mut resumed = Vec::new();
    let mut started = Vec::new();
    let res = run_cycle(&p, &dir, true, &mut |ev| {
        match ev {
            CycleEvent::Resumed(s) => resumed.push(s.to_string()),
            CycleEvent::Stage(s) => started.push(s.to_string()),
            _ => {}
        }
        ControlFlow::Continue(())
    })
    .unwrap_or_else(|e| panic!("resume failed: {e}"));
    assert_eq!(resumed, ["prepared", "eps-0.1000-inflated"]);
    // and the stages loaded from their checkpoints keep their times
    assert_eq!(
        timed(),
        [
            "eps-0.1000-final",
            "eps-0.1000-inflated",
            "eps-0.2500-final",
            "eps-0.2500-inflated",
            "prepared"
        ]
    );
    assert!(
        !started
            .iter()
            .any(|s| s == "prepare" || s.contains("0.1000-inflated"))
    );

    let reference = reference();
    assert_eq!(res.rows.len(), reference.results.rows.len());
    assert_eq!(
        read(&dir.join("results.json")),
        read(&reference.dir.join("results.json")),
        "resumed results.json differs from the uninterrupted run"
    );
    // the finished run resumed without one of its inflations: refused, results.json kept
    // (its results would be replaced by a table without that row)
    let before = read(&dir.join("results.json"));
    match run_cycle(
        &params(N, REF_SEED, P_HIGH, &[0.1, 0.2]),
        &dir,
        true,
        &mut go,
    ) {
        Err(e @ CycleError::ParamsMismatch { .. }) => {
            let m = e.to_string();
            assert!(
                m.contains("inflations:") && m.contains("without 0.25"),
                "{m}"
            )
        }
        other => panic!("expected a ParamsMismatch error, got {other:?}"),
    }
    assert_eq!(read(&dir.join("results.json")), before);

    // resumed with one more inflation, it computes that inflation's cycle only, and the
    // rows it had are unchanged (every inflation's cycle starts from the prepared packing)
    let mut started = Vec::new();
    let extended = run_cycle(
        &params(N, REF_SEED, P_HIGH, &[0.1, 0.25, 0.15]),
        &dir,
        true,
        &mut |ev| {
            if let CycleEvent::Stage(s) = ev {
                started.push(s.to_string());
            }
            ControlFlow::Continue(())
        },
    )
    .unwrap_or_else(|e| panic!("extending the run failed: {e}"));
    assert_eq!(started, ["eps-0.1500-inflated", "eps-0.1500-final"]);
    assert_eq!(timed().len(), 7, "{:?}", timed());
    assert_eq!(extended.rows.len(), 3);
    let json = |r: &Row| serde_json::to_string(r).unwrap();
    for (a, b) in extended.rows[..2].iter().zip(&reference.results.rows) {
        assert_eq!(json(a), json(b), "a row changed when the run was extended");
    }
    assert_eq!(extended.rows[2].inflation, 0.15);
}

/// The cycle's own FIRE parameters (`CycleParams::fire`, here the adaptive dt_max): a run
/// that differs from the reference only in them resumes from the reference's prepared
/// packing (the preparation is the same), relaxes its cycle with them, and leaves no
/// trace of the field in a run without it.
#[test]
fn the_cycle_fire_parameters_share_the_prepared_packing() {
    let r = reference();
    let mut p = reference_params();
    p.inflations = vec![0.25];
    p.fire = Some(amorph_fire::FireParams {
        adaptive_dt_max: Some(amorph_fire::AdaptiveDtMax::with_fraction(
            amorph_contact::CURVATURE_BOUND_DT_FRACTION,
        )),
        ..p.pack.fire.clone()
    });
    let dir = fresh_dir("cycle-fire");
    std::fs::create_dir_all(dir.join("checkpoints")).unwrap();
    std::fs::copy(
        r.dir.join("checkpoints/prepared.cbor"),
        dir.join("checkpoints/prepared.cbor"),
    )
    .unwrap();
    let res = run_cycle(&p, &dir, true, &mut go).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        res.prepared, r.results.prepared,
        "the same prepared packing"
    );
    assert_eq!(res.params.fire, p.fire);
    let row = &res.rows[0];
    let reference_row = r.results.rows.iter().find(|x| x.inflation == 0.25).unwrap();
    assert!(row.e_1.is_finite());
    assert_ne!(
        row.e_1.to_bits(),
        reference_row.e_1.to_bits(),
        "the cycle ran with the other minimiser parameters"
    );
    let json: serde_json::Value =
        serde_json::from_slice(&read(&r.dir.join("results.json"))).unwrap();
    assert!(json["params"]["pack"].get("fire").is_some());
    assert!(
        json["params"].get("fire").is_none(),
        "no cycle FIRE block in a run without one"
    );
}
