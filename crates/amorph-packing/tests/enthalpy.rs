//! Tests of the enthalpy route of the pressure search (issue 8; physics.md §3): the
//! derivative it minimises along, the pressure it lands on, agreement with the bracket,
//! thread-count determinism and the parameters it refuses.

use amorph_contact::{Config, ContactParams, WallReff, observe};
use amorph_fire::FireParams;
use amorph_packing::{
    DemRelax, Dynamics, PackParams, Packing, PackingError, PressureSearch, Target, enthalpy, pack,
};

fn bits(c: &Config) -> Vec<u64> {
    c.pos
        .iter()
        .flat_map(|p| [p.x.to_bits(), p.y.to_bits()])
        .chain([c.r_in.to_bits(), c.r_out.to_bits()])
        .collect()
}

fn params(n: usize, seed: u64, p: f64, method: PressureSearch) -> PackParams {
    PackParams {
        n,
        seed,
        target: Target::Pressure { p, rel_tol: 0.01 },
        pressure_search: method,
        ..PackParams::default()
    }
}

fn pack_ok(p: &PackParams) -> Packing {
    pack(p, &mut |_| {}).unwrap_or_else(|e| panic!("pack({p:?}) failed: {e}"))
}

/// `pack` on a pool of `threads` rayon threads.
fn pack_on(threads: usize, p: &PackParams) -> Packing {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(|| pack_ok(p))
}

fn evaluations(pk: &Packing) -> u64 {
    pk.relaxations
        .iter()
        .map(|r| r.fire.as_ref().map_or(0, |f| f.evaluations))
        .sum()
}

/// dH/dr_out at fixed reduced coordinates (every position scaled with the wall about the
/// centre) against a central finite difference of H = E + P π (r_out² − r_in²), on
/// compressed states with disk–disk, central-disk and wall contacts, for both wall
/// conventions and a stiffer wall. Leaving out the wall contacts' moment is an error of
/// about 1 % of the scale here; the test asks for 10⁻⁷ (the effective radius's own
/// dependence on r_out, far smaller in a relaxed packing, is checked in amorph-contact's
/// tests).
#[test]
fn the_force_on_the_wall_radius_is_the_derivative_of_the_enthalpy() {
    let base = pack_ok(&PackParams {
        n: 300,
        seed: 4,
        target: Target::Phi(0.88),
        ..PackParams::default()
    })
    .config;
    for (wall_reff, wall_kn_factor) in [
        (WallReff::Flat, 1.0),
        (WallReff::Lammps, 1.0),
        (WallReff::Lammps, 5.0),
    ] {
        let contact = ContactParams {
            wall_reff,
            wall_kn_factor,
            ..ContactParams::default()
        };
        for (squeeze, p) in [(1.0, 0.41), (0.995, 30.0), (1.003, 2.0)] {
            let mut c = base.clone();
            c.rescale_to(base.r_out * squeeze);
            let (obs, _) = observe(&c, contact).unwrap();
            assert!(obs.p_wall > 0.0 && obs.p_in > 0.0 && obs.pressure > 0.0);
            let (_, dh) = enthalpy(&c, contact, p).unwrap();
            let h = 1e-6 * c.r_out;
            let at = |r: f64| {
                let mut d = c.clone();
                d.rescale_to(r);
                enthalpy(&d, contact, p).unwrap().0
            };
            let fd = (at(c.r_out + h) - at(c.r_out - h)) / (2.0 * h);
            // the scale of the terms that cancel: the virial's 2A P/r_out
            let scale =
                2.0 * c.area() * obs.pressure / c.r_out + 2.0 * std::f64::consts::PI * p * c.r_out;
            assert!(
                (fd - dh).abs() <= 1e-7 * scale,
                "{wall_reff:?} ×{wall_kn_factor}, squeeze {squeeze}, P {p}: dH/dr_out = {dh}, finite difference {fd} (scale {scale})"
            );
        }
    }
}

fn check(pk: &Packing, p: f64, rel_tol: f64) {
    let o = &pk.observables;
    assert!(
        (o.pressure - p).abs() <= rel_tol * p,
        "P = {} vs {p} ± {}",
        o.pressure,
        rel_tol * p
    );
    assert!(o.f_max < 1e-6, "F_max = {:e}", o.f_max);
    assert_eq!(pk.search.last().unwrap().r_out, pk.config.r_out);
    let (again, _) = observe(&pk.config, ContactParams::default()).unwrap();
    assert_eq!(
        &again, o,
        "the observables are those of the returned packing"
    );
}

/// One round: the enthalpy minimisation and the relaxation at its r_out, recorded as two
/// relaxations after the initial one, with one search step after the start.
fn rounds(pk: &Packing) -> usize {
    assert_eq!(pk.relaxations.len(), 1 + 2 * (pk.search.len() - 1));
    pk.search.len() - 1
}

/// The enthalpy route lands within 1 % of P in one minimisation (and one relaxation at
/// the r_out it found), near jamming and well above it.
#[test]
fn the_enthalpy_route_lands_on_the_target_pressure() {
    for (n, seed, p) in [(1000, 3, 0.41), (600, 1, 30.0)] {
        let pk = pack_ok(&params(n, seed, p, PressureSearch::Enthalpy));
        check(&pk, p, 0.01);
        assert_eq!(rounds(&pk), 1, "N = {n}, P = {p}: {:?}", pk.search);
        assert!(pk.relaxations[1].fire.as_ref().unwrap().converged);
    }
}

/// From a start below jamming (almost no contact force: the wall's share of the
/// enthalpy's pressure is not known from it) the enthalpy route compresses to the target.
#[test]
fn the_enthalpy_route_compresses_an_unjammed_start() {
    let mut p = params(500, 2, 2.0, PressureSearch::Enthalpy);
    p.phi_start = 0.75;
    let pk = pack_ok(&p);
    assert!(
        pk.search[0].pressure < 1e-4,
        "the start is unjammed: {:?}",
        pk.search[0]
    );
    check(&pk, 2.0, 0.01);
    assert!(pk.config.phi() > 0.8, "Φ = {}", pk.config.phi());
    assert!(rounds(&pk) >= 1);
}

/// Both routes meet the target; the packings differ (another history) but not their
/// energy per disk beyond what packings at one pressure differ by; the enthalpy route
/// does fewer force evaluations at P = 30.
#[test]
fn the_enthalpy_and_bracket_routes_agree() {
    for (p, seed) in [(0.41, 3), (30.0, 3)] {
        let b = pack_ok(&params(1000, seed, p, PressureSearch::Bracket));
        let e = pack_ok(&params(1000, seed, p, PressureSearch::Enthalpy));
        check(&b, p, 0.01);
        check(&e, p, 0.01);
        let (eb, ee) = (b.observables.energy_per_disk, e.observables.energy_per_disk);
        assert!(
            (ee - eb).abs() <= 0.1 * eb,
            "P = {p}: E/N {ee} (enthalpy) vs {eb} (bracket)"
        );
        let phi = (b.config.phi(), e.config.phi());
        assert!((phi.0 - phi.1).abs() < 2e-3, "P = {p}: Φ {phi:?}");
        if p > 10.0 {
            assert!(
                evaluations(&e) < evaluations(&b),
                "{} vs {}",
                evaluations(&e),
                evaluations(&b)
            );
        }
    }
}

/// Bitwise the same packing, search and reports (all but wall times) for 1 and 2 rayon
/// threads, with both the contact engine and FIRE on their parallel paths (N = 7000: 7
/// contact chunks; 14002 coordinates, 4 FIRE chunks).
#[test]
fn the_enthalpy_route_is_bitwise_identical_for_1_and_2_threads() {
    let mut p = params(7000, 5, 30.0, PressureSearch::Enthalpy);
    p.fire = FireParams {
        f_tol: 1e-3,
        ..FireParams::default()
    };
    let (a, b) = (pack_on(1, &p), pack_on(2, &p));
    assert!(rounds(&a) >= 1);
    assert_eq!(bits(&a.config), bits(&b.config));
    assert_eq!(a.observables, b.observables);
    assert_eq!(a.search, b.search);
    let fire = |pk: &Packing| {
        pk.relaxations
            .iter()
            .map(|r| r.fire.clone())
            .collect::<Vec<_>>()
    };
    assert_eq!(fire(&a), fire(&b));
    assert!(a.relaxations[1].list_builds >= 1);
}

/// Annealing meets the target again by the same route.
#[test]
fn annealing_meets_the_pressure_again_by_the_enthalpy_route() {
    let mut p = params(400, 2, 30.0, PressureSearch::Enthalpy);
    p.anneal = Some(amorph_packing::Anneal {
        cycles: 1,
        inflation: 0.05,
    });
    let pk = pack_ok(&p);
    check(&pk, 30.0, 0.01);
    assert_eq!(pk.anneal.len(), 1);
    assert!(pk.relaxations.iter().any(|r| r.fire.is_some()));
    assert!(pk.search.len() >= 3, "two searches: {:?}", pk.search);
}

/// Parameters written before the enthalpy route existed read as the bracket (the method
/// that made them), the bracket writes no key (their bytes are unchanged), the enthalpy
/// route round-trips, an unknown method is refused; damped-dynamics preparation of a
/// pressure target from a random start is refused for this route as for the bracket.
#[test]
fn the_method_reads_back_and_bad_parameters_are_refused() {
    let old = r#"{"n":300,"seed":1,"target":{"Pressure":{"p":0.41,"rel_tol":0.01}}}"#;
    let q: PackParams = serde_json::from_str(old).unwrap();
    assert_eq!(q.pressure_search, PressureSearch::Bracket);
    let j = serde_json::to_string(&q).unwrap();
    assert!(!j.contains("pressure_search"), "{j}");
    let e = params(300, 1, 0.41, PressureSearch::Enthalpy);
    let j = serde_json::to_string(&e).unwrap();
    assert!(j.contains(r#""pressure_search":"Enthalpy""#), "{j}");
    assert_eq!(serde_json::from_str::<PackParams>(&j).unwrap(), e);
    let bad = j.replace(r#""Enthalpy""#, r#""Newton""#);
    assert!(serde_json::from_str::<PackParams>(&bad).is_err());

    let refused = |p: PackParams| match pack(&p, &mut |_| {}) {
        Err(PackingError::BadParameter(m)) => m,
        other => panic!("expected a bad parameter, got {other:?}"),
    };
    let mut d = params(300, 1, 0.41, PressureSearch::Enthalpy);
    d.dynamics = Dynamics::Dem(DemRelax::default());
    assert!(refused(d).contains("relaxes with FIRE"));
    for (p, rel_tol) in [(0.0, 0.01), (f64::NAN, 0.01), (0.41, 0.0), (0.41, 1.5)] {
        let mut b = params(300, 1, 0.41, PressureSearch::Enthalpy);
        b.target = Target::Pressure { p, rel_tol };
        let m = refused(b);
        assert!(m.contains("pressure"), "{m}");
    }
}

/// FIRE's dt_max from the contacts' stiffness (`FireParams::adaptive_dt_max`) in the
/// whole preparation: the enthalpy route still lands on the target at P = 0.41, in the
/// same ensemble (E/N and Φ within what packings at one pressure differ by), bitwise the
/// same for 1 and 2 threads, and with fewer force evaluations summed over seeds (at
/// N = 1000, seeds 1–5 took 14.5–23.6k evaluations against 21.0–37.4k without it; the
/// sum over three seeds is the test, single seeds can lose).
#[test]
fn the_adaptive_time_step_prepares_the_same_ensemble_with_fewer_evaluations() {
    let adaptive = |mut p: PackParams| {
        p.fire.adaptive_dt_max = Some(amorph_fire::AdaptiveDtMax::with_fraction(
            amorph_contact::CURVATURE_BOUND_DT_FRACTION,
        ));
        p
    };
    let (mut fixed_evals, mut adaptive_evals) = (0, 0);
    for seed in [1, 4, 5] {
        let f = pack_ok(&params(1000, seed, 0.41, PressureSearch::Enthalpy));
        let a = pack_ok(&adaptive(params(
            1000,
            seed,
            0.41,
            PressureSearch::Enthalpy,
        )));
        check(&a, 0.41, 0.01);
        let (ef, ea) = (f.observables.energy_per_disk, a.observables.energy_per_disk);
        assert!((ea - ef).abs() <= 0.1 * ef, "seed {seed}: E/N {ea} vs {ef}");
        assert!((a.config.phi() - f.config.phi()).abs() < 2e-3);
        fixed_evals += evaluations(&f);
        adaptive_evals += evaluations(&a);
    }
    assert!(
        adaptive_evals * 4 < fixed_evals * 3,
        "{adaptive_evals} evaluations with the adaptive step against {fixed_evals}"
    );
    let mut p = adaptive(params(7000, 5, 30.0, PressureSearch::Enthalpy));
    p.fire.f_tol = 1e-3;
    let (a, b) = (pack_on(1, &p), pack_on(2, &p));
    assert_eq!(bits(&a.config), bits(&b.config));
    assert_eq!(a.search, b.search);
}
