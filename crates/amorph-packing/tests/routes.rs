//! Tests of the preparation routes (physics.md §3): the research line's stepwise
//! compression of the container, and annealing by small inflation cycles.

use amorph_contact::{ContactParams, observe};
use amorph_packing::{
    Anneal, DemParams, DemRelax, Dynamics, Handoff, PackParams, PackingError, Route, Target, pack,
};

fn base(n: usize) -> PackParams {
    PackParams {
        n,
        seed: 2,
        ..PackParams::default()
    }
}

/// The research line's relaxation of each compression step: γ_n = 500 + γ_v = 0.4 to
/// rest, then FIRE.
fn research_compression() -> Dynamics {
    Dynamics::Dem(DemRelax {
        params: DemParams {
            dt: 5e-4,
            gamma_n: 500.0,
            gamma_viscous: 0.4,
            limit_damping: false,
        },
        handoff: Some(Handoff::default()),
        ..DemRelax::default()
    })
}

/// To a fixed wall radius: the wall moves by exactly `step` each time (the disks are
/// pushed, not remapped) and the last step lands on the target; every step is relaxed.
#[test]
fn compression_to_a_radius_moves_the_wall_in_equal_steps() {
    let mut p = base(300);
    p.route = Route::Compress {
        step: 0.05,
        phi_dilute: 0.78,
    };
    let r0 = p.start_r_out();
    let end = r0 - 0.37;
    p.target = Target::ROut(end);
    let pk = pack(&p, &mut |_| {}).unwrap();
    let c = &pk.compression;
    assert_eq!(c.len(), 8, "0.37 in steps of 0.05 is 8 steps: {c:?}");
    for (k, s) in c.iter().enumerate().take(7) {
        let want = r0 - 0.05 * (k + 1) as f64;
        assert!(
            (s.r_out - want).abs() < 1e-12,
            "step {k}: r_out {} vs {want}",
            s.r_out
        );
    }
    assert_eq!(c[7].r_out, end);
    assert_eq!(pk.config.r_out, end);
    // the initial relaxation and one per step
    assert_eq!(pk.relaxations.len(), 1 + c.len());
    assert!(pk.observables.f_max < 1e-6);
    // denser means higher pressure, once jammed
    assert!(c.windows(2).all(|w| w[1].phi > w[0].phi));
}

/// To a pressure: compression stops at the first step above the target, the pressure
/// search then meets it within its tolerance; the steps before stay below it.
#[test]
fn compression_to_a_pressure_stops_at_the_first_step_above_it() {
    let mut p = base(400);
    p.target = Target::Pressure {
        p: 2.0,
        rel_tol: 0.01,
    };
    p.route = Route::Compress {
        step: 0.05,
        phi_dilute: 0.80,
    };
    let pk = pack(&p, &mut |_| {}).unwrap();
    let c = &pk.compression;
    assert!(c.len() >= 2, "{c:?}");
    let (last, before) = c.split_last().unwrap();
    assert!(last.pressure > 2.0, "{last:?}");
    assert!(before.iter().all(|s| s.pressure <= 2.0), "{before:?}");
    assert!((pk.observables.pressure - 2.0).abs() <= 0.02);
    assert!(pk.observables.f_max < 1e-6);
    // the search starts from the compressed state
    assert_eq!(pk.search[0].r_out, last.r_out);
    // deterministic (all but the wall times)
    let again = pack(&p, &mut |_| {}).unwrap();
    assert_eq!(pk.config, again.config);
    assert_eq!(pk.compression, again.compression);
    assert_eq!(pk.search, again.search);
}

/// The research line's compression runs with damped dynamics too (viscous damping).
#[test]
fn compression_with_damped_dynamics_reaches_the_pressure() {
    let mut p = base(200);
    p.target = Target::Pressure {
        p: 5.0,
        rel_tol: 0.02,
    };
    p.route = Route::Compress {
        step: 0.05,
        phi_dilute: 0.82,
    };
    p.dynamics = research_compression();
    let pk = pack(&p, &mut |_| {}).unwrap();
    assert!(!pk.compression.is_empty());
    assert!(
        pk.relaxations[1].dem.is_some(),
        "compression steps ran damped dynamics"
    );
    assert!((pk.observables.pressure - 5.0).abs() <= 0.1);
}

/// Annealing records each cycle (chained: one cycle starts where the last ended) and
/// ends back at the target pressure. (The inflated state need not hold more energy: at
/// P = 30 a freshly prepared packing falls into a deeper minimum when perturbed.)
#[test]
fn annealing_cycles_are_recorded_and_the_target_is_met_again() {
    let mut p = base(400);
    p.target = Target::Pressure {
        p: 30.0,
        rel_tol: 0.01,
    };
    p.anneal = Some(Anneal {
        cycles: 2,
        inflation: 0.05,
    });
    let pk = pack(&p, &mut |_| {}).unwrap();
    assert_eq!(pk.anneal.len(), 2);
    for a in &pk.anneal {
        assert!(
            a.e_before > 0.0 && a.e_inflated > 0.0 && a.e_after > 0.0,
            "{a:?}"
        );
    }
    assert_eq!(pk.anneal[1].e_before, pk.anneal[0].e_after);
    assert!((pk.observables.pressure - 30.0).abs() <= 0.3);
    assert!(pk.observables.f_max < 1e-6);
    assert_eq!(
        pk.config.r_in, 0.65,
        "the central disk is back at its radius"
    );
    // the observables are those of the returned configuration
    let (obs, _) = observe(&pk.config, ContactParams::default()).unwrap();
    assert_eq!(obs.energy, pk.observables.energy);
}

/// Parameters written before routes existed read back, and the default writes no new
/// key (so checkpoints keyed by parameters keep their bytes).
#[test]
fn default_route_and_no_annealing_keep_the_old_bytes() {
    let p = PackParams::default();
    let j = serde_json::to_string(&p).unwrap();
    assert!(!j.contains("route") && !j.contains("anneal"), "{j}");
    let back: PackParams = serde_json::from_str(&j).unwrap();
    assert_eq!(back, p);
    let mut q = p.clone();
    q.route = Route::Compress {
        step: 0.05,
        phi_dilute: 0.8,
    };
    q.anneal = Some(Anneal {
        cycles: 3,
        inflation: 0.05,
    });
    let j = serde_json::to_string(&q).unwrap();
    assert_eq!(serde_json::from_str::<PackParams>(&j).unwrap(), q);
}

#[test]
fn bad_routes_and_annealing_are_refused_with_reasons() {
    let msg = |p: PackParams| match pack(&p, &mut |_| {}) {
        Err(PackingError::BadParameter(m)) => m,
        other => panic!("expected a bad parameter, got {other:?}"),
    };
    let mut p = base(300);
    p.route = Route::Compress {
        step: 0.0,
        phi_dilute: 0.8,
    };
    assert!(msg(p.clone()).contains("compression step"));
    p.route = Route::Compress {
        step: f64::NAN,
        phi_dilute: 0.8,
    };
    assert!(msg(p.clone()).contains("compression step"));
    p.route = Route::Compress {
        step: 0.05,
        phi_dilute: 1.2,
    };
    assert!(msg(p.clone()).contains("phi_dilute"));
    p.route = Route::Compress {
        step: 0.05,
        phi_dilute: 0.9,
    };
    p.target = Target::Phi(0.85);
    assert!(msg(p.clone()).contains("already denser"));
    let mut p = base(300);
    p.anneal = Some(Anneal {
        cycles: 0,
        inflation: 0.05,
    });
    assert!(msg(p.clone()).contains("at least one cycle"));
    p.anneal = Some(Anneal {
        cycles: 1,
        inflation: 1.5,
    });
    assert!(msg(p).contains("annealing inflation"));
}

/// A compression step that uses up FIRE's budget (as at the onset of jamming) is kept
/// unconverged and the compression goes on; the pressure search then relaxes the end
/// state to f_tol. The budget is chosen from a run without one: below the slowest
/// compression step, above every relaxation of the search.
#[test]
fn an_unconverged_compression_step_does_not_stop_the_preparation() {
    unconverged_step_kept(300, Dynamics::Fire);
}

/// The same for the research line's damped compression: a step whose FIRE tail (after
/// the damped part came to rest) uses up FIRE's budget is kept, as with FIRE alone (at
/// N = 20,000 such a step stopped a whole preparation, docs/results.md).
#[test]
fn an_unconverged_fire_tail_of_a_damped_compression_step_is_kept_too() {
    unconverged_step_kept(200, research_compression());
}

fn unconverged_step_kept(n: usize, dynamics: Dynamics) {
    let mut p = base(n);
    p.target = Target::Pressure {
        p: 0.41,
        rel_tol: 0.01,
    };
    p.route = Route::Compress {
        step: 0.05,
        phi_dilute: 0.80,
    };
    p.dynamics = dynamics;
    let mut found = false;
    for seed in 1..=8 {
        p.seed = seed;
        let full = pack(&p, &mut |_| {}).unwrap();
        let k = full.compression.len();
        let steps = |r: &amorph_packing::RelaxReport| r.fire.as_ref().unwrap().steps;
        // relaxations: the initial one, one per compression step, then the search's
        let compress_max = full.relaxations[1..=k].iter().map(steps).max().unwrap();
        let rest_max = full.relaxations[k + 1..]
            .iter()
            .map(steps)
            .chain([steps(&full.relaxations[0])])
            .max()
            .unwrap();
        // budgets between the two (the unconverged step changes what follows, so the
        // search's relaxations change too: try a few)
        for factor in [1.5, 2.0, 3.0, 5.0] {
            let budget = (rest_max as f64 * factor) as u64;
            if budget >= compress_max {
                break;
            }
            let mut q = p.clone();
            q.fire.max_steps = budget;
            let Ok(pk) = pack(&q, &mut |_| {}) else {
                continue;
            };
            let unconverged = pk.relaxations[1..=pk.compression.len()]
                .iter()
                .filter(|r| !r.fire.as_ref().unwrap().converged)
                .count();
            assert!(unconverged >= 1, "seed {seed}: every step converged");
            assert!(
                pk.relaxations
                    .last()
                    .unwrap()
                    .fire
                    .as_ref()
                    .unwrap()
                    .converged
            );
            assert!(pk.observables.f_max < 1e-6);
            assert!((pk.observables.pressure - 0.41).abs() <= 0.01 * 0.41);
            found = true;
            break;
        }
        if found {
            break;
        }
    }
    assert!(
        found,
        "no seed of 1–8 prepared with a budget below its slowest compression step"
    );
}
