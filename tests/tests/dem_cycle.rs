//! The cycle with the paper's dynamics (damped Newtonian relaxation): the energy books of
//! each leg close (work of the central disk = ΔE_elastic + dissipated + kinetic, to
//! O(dt²)), the per-disk dissipation output adds up, and an interrupted run resumes to
//! the same bytes.

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use amorph_cycle::{CycleEvent, CycleParams, run_cycle};
use amorph_packing::{DemParams, DemRelax, Dynamics, PackParams, Target};

fn params() -> CycleParams {
    CycleParams {
        pack: PackParams {
            n: 400,
            seed: 5,
            target: Target::Pressure {
                p: 30.0,
                rel_tol: 0.02,
            },
            ..PackParams::default()
        },
        inflations: vec![0.1],
        dynamics: Dynamics::Dem(DemRelax {
            params: DemParams {
                dt: 2e-4,
                gamma_n: 300.0,
                gamma_viscous: 2.0,
                limit_damping: false,
            },
            ..DemRelax::default()
        }),
        ..CycleParams::default()
    }
}

fn fresh_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("amorph-dem-cycle")
        .join(name);
    if dir.exists() {
        std::fs::remove_dir_all(&dir).unwrap();
    }
    dir
}

#[test]
fn damped_cycle_energy_books_close_and_resume_is_exact() {
    let p = params();
    let dir = fresh_dir("full");
    let res = run_cycle(&p, &dir, false, &mut |_| ControlFlow::Continue(())).unwrap();
    let r = &res.rows[0];
    assert_eq!(r.fire_steps, [0, 0], "no FIRE without a hand-off");
    assert!(r.dem_steps[0] > 0 && r.dem_steps[1] > 0);
    // per leg: the energy released by the relaxation (E_b⁺ − E_1, E_1⁺ − E_f) went into
    // the dampers, up to the kinetic energy left at the stop and the O(dt²) error
    let en = &r.energies;
    for (leg, released) in [(0, en.r_1()), (1, en.r_2())] {
        let d = r.dissipated_normal[leg] + r.dissipated_viscous[leg];
        assert!(released > 0.0 && d > 0.0);
        let gap = released - d - r.kinetic_at_stop[leg];
        assert!(
            gap.abs() < 1e-3 * released,
            "leg {leg}: released {released}, dissipated {d}, KE {}: off by {gap}",
            r.kinetic_at_stop[leg]
        );
        assert!(r.dissipated_normal[leg] > 0.0 && r.dissipated_viscous[leg] > 0.0);
    }
    // the per-disk file of the inflation leg: one line per disk, adding up to the total
    let csv = std::fs::read_to_string(dir.join("dissipation/eps-0.1000-inflated.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next().unwrap(),
        "id,x,y,radius,dissipated_normal,dissipated_viscous"
    );
    let (mut sn, mut sv, mut count) = (0.0, 0.0, 0);
    for l in lines {
        let v: Vec<f64> = l.split(',').map(|t| t.parse().unwrap()).collect();
        sn += v[4];
        sv += v[5];
        count += 1;
    }
    assert_eq!(count, 400);
    assert!((sn - r.dissipated_normal[0]).abs() < 1e-9 * sn.abs().max(1e-300));
    assert!((sv - r.dissipated_viscous[0]).abs() < 1e-9 * sv);
    // stop after the inflated stage, resume: the same results.json bytes
    let dir2 = fresh_dir("resumed");
    let stop = |ev: &CycleEvent| match ev {
        CycleEvent::Done(s, _) if s.ends_with("inflated") => ControlFlow::Break(()),
        _ => ControlFlow::Continue(()),
    };
    assert!(run_cycle(&p, &dir2, false, &mut { stop }).is_err());
    run_cycle(&p, &dir2, true, &mut |_| ControlFlow::Continue(())).unwrap();
    assert_eq!(
        std::fs::read(dir.join("results.json")).unwrap(),
        std::fs::read(dir2.join("results.json")).unwrap(),
        "resumed damped run differs"
    );
}
