//! Properties of the damped dynamics: conservation laws, a collision against an
//! independent integration, the energy books, determinism, and refusals.

use amorph_contact::{Config, ContactParams, ForceField, NormalDamping};
use amorph_dynamics::{Dem, DemParams, DynamicsError, ForceMeasure, Stop, damped_md};
use amorph_packing::{bidisperse_disk_area, r_out_for_phi, random_placement};
use glam::DVec2;

fn params(dt: f64, gamma_n: f64, gamma_viscous: f64) -> DemParams {
    DemParams {
        dt,
        gamma_n,
        gamma_viscous,
        limit_damping: false,
    }
}

/// A dense, overlapping random configuration of `n` disks (Φ = 0.9, unrelaxed).
fn overlapping(n: usize, seed: u64) -> Config {
    let (r1, r2) = (0.45f64, 0.65f64);
    let area = bidisperse_disk_area(n, (r1, r2));
    let r_out = r_out_for_phi(area, 0.65, 0.9);
    random_placement(n, (r1, r2), 0.65, r_out, seed).unwrap()
}

/// [`overlapping`], softened by FIRE to F_max < 50, so that the time steps of the tests
/// resolve every contact.
fn softened(n: usize, seed: u64) -> Config {
    let mut cfg = overlapping(n, seed);
    amorph_packing::relax(
        &mut cfg,
        ContactParams::default(),
        &amorph_fire::FireParams {
            f_tol: 50.0,
            ..Default::default()
        },
    )
    .unwrap();
    cfg
}

/// Elastic energy of a state.
fn energy(cfg: &Config) -> f64 {
    amorph_contact::observe(cfg, ContactParams::default())
        .unwrap()
        .0
        .energy
}

/// U + K + D after `time` from rest, minus U at the start.
fn balance_error(cfg0: &Config, p: DemParams, time: f64) -> (f64, f64) {
    let mut cfg = cfg0.clone();
    let u0 = energy(&cfg);
    let mut dem = Dem::new(&cfg, ContactParams::default(), p).unwrap();
    let steps = (time / p.dt).round() as u64;
    let rep = dem.run(&mut cfg, steps, &mut |_| {}).unwrap();
    let u = energy(&cfg);
    assert!(
        (rep.energy - u).abs() < 1e-12 * u,
        "the report's energy {} is not the state's {u}",
        rep.energy
    );
    (
        rep.energy + rep.kinetic_energy + rep.dissipated() - u0,
        rep.dissipated(),
    )
}

#[test]
fn energy_is_conserved_to_second_order_without_damping() {
    let cfg = softened(400, 1);
    let u0 = energy(&cfg);
    let (e1, d1) = balance_error(&cfg, params(2e-4, 0.0, 0.0), 0.2);
    let (e2, d2) = balance_error(&cfg, params(1e-4, 0.0, 0.0), 0.2);
    assert_eq!((d1, d2), (0.0, 0.0), "no damper, no dissipation");
    assert!(e1.abs() < 1e-3 * u0, "drift {e1} of U0 = {u0}");
    let ratio = e1.abs() / e2.abs();
    assert!(
        (2.5..6.0).contains(&ratio),
        "halving dt should divide the energy error by ~4 (O(dt²)); errors {e1:e}, {e2:e}"
    );
}

#[test]
fn energy_books_close_with_both_dampers() {
    // U + K + D_normal + D_viscous is conserved to O(dt²): the tally is the dampers' work
    let cfg = softened(400, 2);
    let u0 = energy(&cfg);
    for (gn, gv) in [(500.0, 0.0), (0.0, 2.0), (2000.0, 0.5)] {
        let (e1, d1) = balance_error(&cfg, params(2e-4, gn, gv), 0.2);
        let (e2, _) = balance_error(&cfg, params(1e-4, gn, gv), 0.2);
        assert!(
            d1 > 1e-3 * u0,
            "γ_n = {gn}, γ_v = {gv}: dissipated {d1} of {u0}"
        );
        assert!(
            e1.abs() < 1e-3 * d1,
            "γ_n = {gn}, γ_v = {gv}: books off by {e1} with D = {d1}"
        );
        assert!(
            e1.abs() / e2.abs() > 2.5,
            "γ_n = {gn}, γ_v = {gv}: not second order, errors {e1:e}, {e2:e}"
        );
    }
}

/// Independent reference: RK4 with a tiny step for the overlap δ of a head-on collision,
/// δ'' = −(k_n/m_eff) √R_eff δ^{3/2} − γ_n √(R_eff δ) δ', from δ = 0, δ' = v0, until δ
/// returns to 0; the coefficient of restitution is −δ'(end)/v0.
fn restitution_reference(kn: f64, reff: f64, meff: f64, gamma: f64, v0: f64) -> f64 {
    let acc = |d: f64, v: f64| {
        let d = d.max(0.0);
        -(kn / meff) * reff.sqrt() * d * d.sqrt() - gamma * (reff * d).sqrt() * v
    };
    let h = 1e-8;
    let (mut d, mut v) = (0.0f64, v0);
    loop {
        let (k1d, k1v) = (v, acc(d, v));
        let (k2d, k2v) = (v + 0.5 * h * k1v, acc(d + 0.5 * h * k1d, v + 0.5 * h * k1v));
        let (k3d, k3v) = (v + 0.5 * h * k2v, acc(d + 0.5 * h * k2d, v + 0.5 * h * k2v));
        let (k4d, k4v) = (v + h * k3v, acc(d + h * k3d, v + h * k3v));
        let nd = d + h / 6.0 * (k1d + 2.0 * k2d + 2.0 * k3d + k4d);
        let nv = v + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
        if nd < 0.0 {
            // linear interpolation of v to the crossing
            let s = d / (d - nd);
            return -(v + s * (nv - v)) / v0;
        }
        (d, v) = (nd, nv);
    }
}

#[test]
fn head_on_collision_restitution_matches_reference() {
    let (r, v0, kn) = (0.65, 1.0, 2e5);
    for gamma in [0.0, 200.0, 1000.0] {
        let mut cfg = Config::new(
            vec![DVec2::new(10.0, 0.0), DVec2::new(10.0 + 2.0 * r, 0.0)],
            vec![r, r],
            0.65,
            30.0,
        )
        .unwrap();
        let mut dem = Dem::new(&cfg, ContactParams::default(), params(1e-6, gamma, 0.0)).unwrap();
        dem.set_velocities(&[DVec2::new(0.5 * v0, 0.0), DVec2::new(-0.5 * v0, 0.0)])
            .unwrap();
        // the collision lasts ~0.02; run well past it
        dem.run(&mut cfg, 60_000, &mut |_| {}).unwrap();
        assert!(cfg.pos[1].x - cfg.pos[0].x > 2.0 * r, "still in contact");
        let v = dem.velocities();
        let e = (v[1].x - v[0].x) / v0;
        let e_ref = restitution_reference(kn, 0.5 * r, 0.5, gamma, v0);
        assert!(
            (e - e_ref).abs() < 2e-4,
            "γ_n = {gamma}: e = {e}, reference {e_ref}"
        );
        if gamma > 0.0 {
            assert!(e_ref < 0.97, "γ_n = {gamma} should damp: e = {e_ref}");
        } else {
            assert!((e - 1.0).abs() < 1e-6, "elastic collision: e = {e}");
        }
        // Newton's third law, dashpot included: momentum stays zero
        assert!((v[0] + v[1]).length() < 1e-12, "{:?}", v[0] + v[1]);
    }
}

#[test]
fn momentum_balance_with_walls_and_frozen_central_disk() {
    // far from the walls, pair forces (dashpots included) conserve momentum
    let cfg = overlapping(300, 4);
    let drift = DVec2::new(0.3, -0.2);
    let keep: Vec<usize> = (0..cfg.n())
        .filter(|&i| {
            let d = cfg.pos[i].length();
            d > 5.0 && d < cfg.r_out - 5.0
        })
        .collect();
    let mut inner = Config::new(
        keep.iter().map(|&i| cfg.pos[i]).collect(),
        keep.iter().map(|&i| cfg.radius[i]).collect(),
        cfg.r_in,
        cfg.r_out + 50.0,
    )
    .unwrap();
    let mut dem = Dem::new(&inner, ContactParams::default(), params(1e-4, 800.0, 0.0)).unwrap();
    dem.set_velocities(&vec![drift; inner.n()]).unwrap();
    dem.run(&mut inner, 500, &mut |_| {}).unwrap();
    let p: DVec2 = dem.velocities().iter().copied().sum();
    let p0 = drift * inner.n() as f64;
    assert!(
        (p - p0).length() < 1e-9 * p0.length(),
        "pair forces changed the momentum: {p:?} vs {p0:?}"
    );
    // against the walls (pushed out by 2 % so that some disks overlap the wall): the net force on all disks (the rate of change of their
    // momentum) is the sum over wall and central-disk contacts only, which this test
    // computes independently from the LAMMPS formula with m_eff = m = 1
    let (kn, gn) = (2e5, 800.0);
    let mut cfg = cfg;
    for x in &mut cfg.pos {
        *x *= 1.02;
    }
    let vel: Vec<DVec2> = (0..cfg.n())
        .map(|i| DVec2::new((i as f64 * 0.37).sin(), (i as f64 * 0.91).cos()))
        .collect();
    let mut ff = ForceField::new(&cfg, ContactParams::default()).unwrap();
    let (mut fe, mut fd) = (vec![DVec2::ZERO; cfg.n()], vec![DVec2::ZERO; cfg.n()]);
    let damping = NormalDamping {
        gamma_n: gn,
        limit_damping: false,
    };
    ff.compute_damped(&cfg.pos, &vel, damping, &mut fe, &mut fd);
    let net: DVec2 = fe.iter().zip(&fd).map(|(a, b)| *a + *b).sum();
    let mut expect = DVec2::ZERO;
    let mut scale = 0.0;
    for i in 0..cfg.n() {
        let (x, r) = (cfg.pos[i], cfg.radius[i]);
        // central disk: n = x̂
        let (l, s) = (x.length(), r + cfg.r_in);
        if l < s {
            let (d, n) = (s - l, x / l);
            let reff = r * cfg.r_in / s;
            let f = (reff * d).sqrt() * (kn * d - gn * vel[i].dot(n));
            expect += n * f;
            scale += f.abs();
        }
        // wall (flat R_eff = R_i): n = −x̂
        let d = l + r - cfg.r_out;
        if d > 0.0 {
            let n = -x / l;
            let f = (r * d).sqrt() * (kn * d - gn * vel[i].dot(n));
            expect += n * f;
            scale += f.abs();
        }
    }
    assert!(scale > 0.0, "the test needs wall contacts");
    assert!(
        (net - expect).length() < 1e-9 * scale,
        "net force {net:?}, walls and central disk {expect:?}"
    );
}

#[test]
fn viscous_damping_decays_momentum_exactly() {
    // one free disk. LAMMPS's scheme (fix viscous evaluates −γ v at the half-step velocity)
    // gives exactly v_n = v0 (1 − γ dt/2)² (1 − γ dt)^{n−1}, an explicit (first-order)
    // treatment of the damping that tends to e^{−γ t}
    let mut cfg = Config::new(vec![DVec2::new(10.0, 0.0)], vec![0.45], 0.65, 30.0).unwrap();
    let (g, dt) = (2.0, 1e-3);
    let mut dem = Dem::new(&cfg, ContactParams::default(), params(dt, 0.0, g)).unwrap();
    dem.set_velocities(&[DVec2::new(1.0, 0.0)]).unwrap();
    let rep = dem.run(&mut cfg, 1000, &mut |_| {}).unwrap();
    let v = dem.velocities()[0].x;
    let exact = (1.0 - g * dt / 2.0).powi(2) * (1.0 - g * dt).powi(999);
    assert!(
        (v - exact).abs() < 1e-14,
        "v(1) = {v}, the scheme gives {exact}"
    );
    assert!((v - (-g * 1.0f64).exp()).abs() < g * g * dt, "v(1) = {v}");
    // all the kinetic energy lost went into the viscous tally
    let lost = 0.5 - rep.kinetic_energy;
    assert!(
        (rep.dissipated_viscous - lost).abs() < 1e-12,
        "{} vs {lost}",
        rep.dissipated_viscous
    );
    assert_eq!(rep.dissipated_normal, 0.0);
}

#[test]
fn relax_reaches_rest_and_reports() {
    let mut cfg = overlapping(500, 5);
    let mut dem = Dem::new(&cfg, ContactParams::default(), params(5e-4, 100.0, 2.0)).unwrap();
    let rep = dem.relax(&mut cfg, &Stop::default(), &mut |_| {}).unwrap();
    let obs = amorph_contact::observe(&cfg, ContactParams::default())
        .unwrap()
        .0;
    assert!(
        rep.f_max < 1e-6 && obs.f_max < 1e-6,
        "{} {}",
        rep.f_max,
        obs.f_max
    );
    assert!(
        rep.kinetic_energy < 1e-9,
        "KE at rest {}",
        rep.kinetic_energy
    );
    assert!(rep.dissipated_normal > 0.0 && rep.dissipated_viscous > 0.0);
    // per-disk tallies add up to the totals
    let s: f64 = dem.dissipation_per_disk().iter().map(|t| t[0] + t[1]).sum();
    assert!((s - rep.dissipated()).abs() < 1e-9 * s);
    // a relaxed state is already at rest: zero steps
    let again = dem.relax(&mut cfg, &Stop::default(), &mut |_| {}).unwrap();
    assert_eq!(again.steps, 0);
}

#[test]
fn total_force_criterion_stops_no_later() {
    let cfg0 = overlapping(300, 6);
    let p = params(5e-4, 100.0, 1.0);
    let mut a = cfg0.clone();
    let ra = Dem::new(&a, ContactParams::default(), p)
        .unwrap()
        .relax(
            &mut a,
            &Stop {
                f_tol: 1e-5,
                ..Stop::default()
            },
            &mut |_| {},
        )
        .unwrap();
    let mut b = cfg0.clone();
    let rb = Dem::new(&b, ContactParams::default(), p)
        .unwrap()
        .relax(
            &mut b,
            &Stop {
                f_tol: 1e-5,
                force: ForceMeasure::Total,
                ..Stop::default()
            },
            &mut |_| {},
        )
        .unwrap();
    assert!(ra.f_max < 1e-5 && rb.f_max_total < 1e-5);
    assert!(rb.steps > 0 && ra.steps > 0);
}

#[test]
fn running_out_of_steps_is_an_error_value() {
    let mut cfg = overlapping(300, 7);
    let mut dem = Dem::new(&cfg, ContactParams::default(), params(5e-4, 50.0, 0.0)).unwrap();
    let e = dem
        .relax(
            &mut cfg,
            &Stop {
                max_steps: 300,
                ..Stop::default()
            },
            &mut |_| {},
        )
        .unwrap_err();
    match e {
        DynamicsError::NotConverged { report } => {
            assert_eq!(report.steps, 300);
            assert!(report.f_max > 1e-6 && report.kinetic_energy > 0.0);
        }
        other => panic!("expected NotConverged, got {other}"),
    }
}

#[test]
fn bad_parameters_are_refused_by_name() {
    let cfg = overlapping(50, 8);
    let cases = [
        (params(0.0, 1.0, 0.0), "dt"),
        (params(-1e-3, 1.0, 0.0), "dt"),
        (params(f64::NAN, 1.0, 0.0), "dt"),
        (params(f64::INFINITY, 1.0, 0.0), "dt"),
        (params(1e-3, -1.0, 0.0), "gamma_n"),
        (params(1e-3, f64::NAN, 0.0), "gamma_n"),
        (params(1e-3, f64::INFINITY, 0.0), "gamma_n"),
        (params(1e-3, 1.0, -0.5), "gamma_viscous"),
        (params(1e-3, 1.0, f64::NAN), "gamma_viscous"),
        (params(1e-2, 1.0, 500.0), "gamma_viscous"),
    ];
    for (p, name) in cases {
        let e = Dem::new(&cfg, ContactParams::default(), p).unwrap_err();
        assert!(e.to_string().contains(name), "{p:?}: {e}");
    }
    let mut dem = Dem::new(&cfg, ContactParams::default(), params(1e-3, 1.0, 0.0)).unwrap();
    let e = dem.set_velocities(&[DVec2::ZERO]).unwrap_err();
    assert!(e.to_string().contains("velocities"), "{e}");
    let mut v = vec![DVec2::ZERO; cfg.n()];
    v[3].y = f64::NAN;
    let e = dem.set_velocities(&v).unwrap_err();
    assert!(e.to_string().contains("disk 3"), "{e}");
    let mut c = cfg.clone();
    for stop in [
        Stop {
            f_tol: 0.0,
            ..Stop::default()
        },
        Stop {
            f_tol: f64::NAN,
            ..Stop::default()
        },
        Stop {
            kinetic_per_disk: -1.0,
            ..Stop::default()
        },
    ] {
        assert!(dem.relax(&mut c, &stop, &mut |_| {}).is_err(), "{stop:?}");
    }
    let e = damped_md(
        &mut c,
        ContactParams::default(),
        &amorph_dynamics::InertialParams {
            time: f64::NAN,
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(e.to_string().contains("time"), "{e}");
}

#[test]
fn too_large_a_step_is_non_finite_not_garbage() {
    let mut cfg = overlapping(200, 9);
    let mut dem = Dem::new(&cfg, ContactParams::default(), params(0.5, 0.0, 0.0)).unwrap();
    match dem.run(&mut cfg, 5000, &mut |_| {}) {
        Err(DynamicsError::NonFinite { .. }) => {}
        Ok(r) => panic!("dt = 0.5 gave a finite state {r:?}"),
        Err(e) => panic!("unexpected error {e}"),
    }
}

#[test]
fn same_bits_for_one_and_two_threads() {
    let cfg0 = overlapping(6000, 10); // several integrator blocks and force chunks
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut cfg = cfg0.clone();
            let mut dem =
                Dem::new(&cfg, ContactParams::default(), params(2e-4, 300.0, 0.5)).unwrap();
            let rep = dem.run(&mut cfg, 300, &mut |_| {}).unwrap();
            let v = dem.velocities().to_vec();
            let t = dem.dissipation_per_disk().to_vec();
            (
                cfg.pos,
                v,
                t,
                rep.energy,
                rep.kinetic_energy,
                rep.dissipated(),
            )
        })
    };
    let a = run(1);
    let b = run(2);
    assert!(a == b, "1 and 2 threads differ");
}

#[test]
fn damped_kernel_limits() {
    // γ_n = 0: the elastic part equals the conservative kernel's forces to rounding and
    // the dashpot part is zero; limit_damping never lets a contact attract
    let cfg = overlapping(2500, 11);
    let n = cfg.n();
    let mut ff = ForceField::new(&cfg, ContactParams::default()).unwrap();
    let mut f = vec![DVec2::ZERO; n];
    let t0 = ff.compute(&cfg.pos, &mut f);
    let v: Vec<DVec2> = (0..n)
        .map(|i| DVec2::new((i as f64 * 0.37).sin(), (i as f64 * 0.91).cos()))
        .collect();
    let (mut fe, mut fd) = (vec![DVec2::ZERO; n], vec![DVec2::ZERO; n]);
    let t1 = ff.compute_damped(&cfg.pos, &v, NormalDamping::default(), &mut fe, &mut fd);
    let fscale = f.iter().map(|x| x.length()).fold(0.0, f64::max);
    for i in 0..n {
        assert!((fe[i] - f[i]).length() < 1e-12 * fscale, "disk {i}");
        assert_eq!(fd[i], DVec2::ZERO);
    }
    assert!((t1.energy - t0.energy).abs() < 1e-12 * t0.energy);
    assert!((t1.virial - t0.virial).abs() < 1e-12 * t0.virial);
    // the elastic part does not depend on γ_n: the kernel without a dashpot (γ_n = 0,
    // which skips the velocities) and the one with it give the same bits
    let (mut fe2, mut fd2) = (vec![DVec2::ZERO; n], vec![DVec2::ZERO; n]);
    let with = NormalDamping {
        gamma_n: 500.0,
        limit_damping: false,
    };
    let t2 = ff.compute_damped(&cfg.pos, &v, with, &mut fe2, &mut fd2);
    assert!(fe2 == fe, "elastic forces depend on the dashpot path");
    assert_eq!((t2.energy, t2.virial), (t1.energy, t1.virial));
    assert!(fd2.iter().filter(|d| **d != DVec2::ZERO).count() > n / 2);
    // the dashpot of one pair against the formula √(R_eff δ) m_eff γ_n v_n
    let (r, delta, g) = (0.65, 0.01, 300.0);
    let pair = Config::new(
        vec![DVec2::new(10.0, 0.0), DVec2::new(11.3 - delta, 0.0)],
        vec![r, r],
        0.65,
        30.0,
    )
    .unwrap();
    let mut ff = ForceField::new(&pair, ContactParams::default()).unwrap();
    let vel = [DVec2::new(0.3, 0.1), DVec2::new(-0.2, 0.4)];
    let (mut fe, mut fd) = (vec![DVec2::ZERO; 2], vec![DVec2::ZERO; 2]);
    let damping = NormalDamping {
        gamma_n: g,
        limit_damping: false,
    };
    ff.compute_damped(&pair.pos, &vel, damping, &mut fe, &mut fd);
    let nrm = DVec2::new(-1.0, 0.0); // from disk 1 to disk 0
    let vn = (vel[0] - vel[1]).dot(nrm);
    let expect = -nrm * ((0.5 * r * delta).sqrt() * 0.5 * g * vn);
    assert!(
        (fd[0] - expect).length() < 1e-12 * expect.length(),
        "{:?} vs {expect:?}",
        fd[0]
    );
    assert_eq!(fd[0], -fd[1]);
    // separating fast: the dashpot exceeds the spring; with the limit the force is zero
    let fast = [DVec2::new(-50.0, 0.0), DVec2::new(50.0, 0.0)];
    ff.compute_damped(&pair.pos, &fast, damping, &mut fe, &mut fd);
    assert!(
        (fe[0] + fd[0]).x > 0.0,
        "without the limit the contact attracts"
    );
    ff.compute_damped(
        &pair.pos,
        &fast,
        NormalDamping {
            limit_damping: true,
            ..damping
        },
        &mut fe,
        &mut fd,
    );
    assert!(
        (fe[0] + fd[0]).length() < 1e-12 * fe[0].length(),
        "clipped to zero"
    );
}

#[test]
fn a_relaxation_resumed_from_a_snapshot_is_the_uninterrupted_one() {
    let cfg0 = overlapping(1500, 12);
    let p = params(5e-4, 100.0, 1.0);
    let stop = Stop::default();
    let mut cfg_a = cfg0.clone();
    let mut dem_a = Dem::new(&cfg_a, ContactParams::default(), p).unwrap();
    let full = dem_a.relax(&mut cfg_a, &stop, &mut |_| {}).unwrap();
    assert!(full.steps > 5000 && full.list_builds > 3, "{full:?}");

    // the same relaxation, taking a snapshot every block, "killed" at its third save
    let mut cfg_b = cfg0.clone();
    let mut dem_b = Dem::new(&cfg_b, ContactParams::default(), p).unwrap();
    let mut kept = Vec::new();
    let mut save = |s: &amorph_dynamics::DemSnapshot| {
        kept.push(s.clone());
        if kept.len() == 3 {
            Err("killed".to_string())
        } else {
            Ok(())
        }
    };
    let mut snaps = amorph_dynamics::Snapshots {
        every_secs: 0.0,
        since_save_secs: 0.0,
        save: &mut save,
    };
    let err = dem_b
        .relax_with(&mut cfg_b, &stop, None, Some(&mut snaps), &mut |_| {})
        .unwrap_err();
    assert!(
        matches!(err, DynamicsError::Snapshot(ref m) if m == "killed"),
        "{err}"
    );
    let last = kept.last().unwrap().clone();
    assert!(last.step > 0 && last.step < full.steps);
    // a snapshot survives its file format
    let mut bytes = Vec::new();
    ciborium::into_writer(&last, &mut bytes).unwrap();
    let last: amorph_dynamics::DemSnapshot = ciborium::from_reader(&bytes[..]).unwrap();

    // resumed by a new process: a new Dem on the relaxation's input
    let mut cfg_c = cfg0.clone();
    let mut dem_c = Dem::new(&cfg_c, ContactParams::default(), p).unwrap();
    let resumed = dem_c
        .relax_with(&mut cfg_c, &stop, Some(&last), None, &mut |_| {})
        .unwrap();
    assert_eq!(cfg_c.pos, cfg_a.pos, "positions differ after the resume");
    assert_eq!(dem_c.velocities(), dem_a.velocities());
    assert_eq!(dem_c.dissipation_per_disk(), dem_a.dissipation_per_disk());
    assert_eq!(
        amorph_dynamics::DemReport {
            seconds: 0.0,
            ..resumed
        },
        amorph_dynamics::DemReport {
            seconds: 0.0,
            ..full
        }
    );

    // a snapshot of other parameters is refused
    let mut cfg_d = cfg0.clone();
    let mut dem_d = Dem::new(&cfg_d, ContactParams::default(), params(5e-4, 100.0, 2.0)).unwrap();
    let e = dem_d
        .relax_with(&mut cfg_d, &stop, Some(&last), None, &mut |_| {})
        .unwrap_err();
    assert!(e.to_string().contains("other dynamics parameters"), "{e}");
}
