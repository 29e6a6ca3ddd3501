//! Many inflation–deflation cycles in one run (`CycleParams::cycles`, `amorph cycle
//! --cycles M`): each cycle starts where the last ended, the first is the one-cycle run,
//! the per-cycle energies chain and add up, and an interrupted run resumes (and a finished
//! run extends) to the same bytes.
//!
//! N = 600 at P = 0.41, where a 25 % inflation rearranges the packing, so later cycles
//! differ from the first.

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use amorph_contact::observe;
use amorph_cycle::{CycleEvent, CycleParams, CycleResults, run_cycle};
use amorph_io::read_config;
use amorph_packing::{PackParams, Target};

const EPS: f64 = 0.25;

fn params(cycles: usize) -> CycleParams {
    CycleParams {
        pack: PackParams {
            n: 600,
            seed: 3,
            target: Target::Pressure {
                p: 0.41,
                rel_tol: 0.02,
            },
            ..PackParams::default()
        },
        inflations: vec![EPS],
        cycles,
        ..CycleParams::default()
    }
}

fn fresh_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("amorph-many-cycles")
        .join(name);
    if dir.exists() {
        std::fs::remove_dir_all(&dir).unwrap();
    }
    dir
}

fn go(_: &CycleEvent) -> ControlFlow<()> {
    ControlFlow::Continue(())
}

fn run(name: &str, p: &CycleParams) -> (PathBuf, CycleResults) {
    let dir = fresh_dir(name);
    let r = run_cycle(p, &dir, false, &mut go).unwrap_or_else(|e| panic!("{name}: {e}"));
    (dir, r)
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn json<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_string(v).unwrap()
}

#[test]
fn cycles_chain_add_up_and_the_first_is_the_one_cycle_run() {
    const M: usize = 4;
    let (dir1, one) = run("one", &params(1));
    let (dir, many) = run("many", &params(M));

    // the one-cycle run is unchanged by the feature: no per-cycle record, no table
    assert!(one.per_cycle.is_empty());
    assert!(
        !String::from_utf8(read(&dir1.join("results.json")))
            .unwrap()
            .contains("per_cycle")
    );
    assert!(!dir1.join("per-cycle.csv").exists());
    // …and the many-cycle run's first cycle is it, to the byte
    assert_eq!(json(&one.rows), json(&many.rows));
    let tag = format!("eps-{EPS:.4}");
    for f in ["inflation", "deflation", "fit"] {
        let name = format!("profiles/{tag}-{f}.csv");
        assert_eq!(read(&dir1.join(&name)), read(&dir.join(&name)), "{name}");
    }

    assert_eq!(many.per_cycle.len(), M);
    assert_eq!(json(&many.per_cycle[0].row), json(&many.rows[0]));
    let e_b = many.rows[0].e_b;
    let mut sum = 0.0;
    for (k, c) in many.per_cycle.iter().enumerate() {
        assert_eq!(c.cycle, k + 1);
        assert_eq!(c.inflation, EPS);
        // each cycle's reference state is where the last one ended
        let e_prev = if k == 0 {
            e_b
        } else {
            many.per_cycle[k - 1].row.e_f
        };
        assert_eq!(c.e_start, e_prev, "cycle {}", c.cycle);
        assert_eq!(c.row.e_b, c.e_start);
        // the stored final configuration is the state the row describes
        let stage = if k == 0 {
            format!("{tag}-final")
        } else {
            format!("{tag}-cycle{}-final", k + 1)
        };
        let cfg = read_config(&dir.join("configs").join(format!("{stage}.cbor")))
            .unwrap()
            .config;
        let e = observe(&cfg, many.params.pack.contact).unwrap().0.energy;
        assert_eq!(e, c.row.e_f, "{stage}");
        sum += c.delta_e_percent_of_e_b;
        let cumulative = 100.0 * (e_b - c.row.e_f) / e_b;
        assert!((c.cumulative_delta_e_percent - cumulative).abs() < 1e-12);
        assert!(
            (sum - c.cumulative_delta_e_percent).abs() < 1e-9,
            "per-cycle losses {sum} do not add up to the cumulative {}",
            c.cumulative_delta_e_percent
        );
        assert!((0.0..=1.0).contains(&c.rearranged_fraction));
    }
    // a 25 % inflation near jamming rearranges the packing in its first cycle, and the
    // first cycle loses energy
    assert!(many.per_cycle[0].rearranged_fraction > 0.0);
    assert!(many.per_cycle[0].delta_e_percent_of_e_b > 0.0);

    let csv = String::from_utf8(read(&dir.join("per-cycle.csv"))).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), M + 1);
    assert!(lines[0].starts_with("inflation,cycle,e_start,e_1,e_f"));
    assert!(lines[M].starts_with(&format!("{EPS:?},{M},")));
}

#[test]
fn an_interrupted_run_resumes_and_a_finished_run_extends_to_the_same_bytes() {
    let (full_dir, _) = run("full", &params(3));

    // stop inside the second cycle, then resume
    let dir = fresh_dir("interrupted");
    let stop = format!("eps-{EPS:.4}-cycle2-inflated");
    let e = run_cycle(&params(3), &dir, false, &mut |ev| match ev {
        CycleEvent::Done(s, _) if *s == stop => ControlFlow::Break(()),
        _ => ControlFlow::Continue(()),
    })
    .expect_err("asked to stop");
    assert!(e.to_string().contains(&stop), "{e}");
    let mut resumed = Vec::new();
    run_cycle(&params(3), &dir, true, &mut |ev| {
        if let CycleEvent::Resumed(s) = ev {
            resumed.push(s.to_string());
        }
        ControlFlow::Continue(())
    })
    .unwrap();
    assert_eq!(resumed.len(), 4, "{resumed:?}");
    assert_eq!(
        read(&dir.join("results.json")),
        read(&full_dir.join("results.json"))
    );
    assert_eq!(
        read(&dir.join("per-cycle.csv")),
        read(&full_dir.join("per-cycle.csv"))
    );

    // a finished two-cycle run resumed with three cycles computes only the third
    let dir2 = fresh_dir("extended");
    run_cycle(&params(2), &dir2, false, &mut go).unwrap();
    let mut started = Vec::new();
    run_cycle(&params(3), &dir2, true, &mut |ev| {
        if let CycleEvent::Stage(s) = ev {
            started.push(s.to_string());
        }
        ControlFlow::Continue(())
    })
    .unwrap();
    assert_eq!(
        started,
        [
            format!("eps-{EPS:.4}-cycle3-inflated"),
            format!("eps-{EPS:.4}-cycle3-final")
        ]
    );
    assert_eq!(
        read(&dir2.join("results.json")),
        read(&full_dir.join("results.json"))
    );
}
