//! A Newton minimiser of the contact energy (prototype for the speed issue's "fewer force
//! evaluations"): the Hessian of [`ForceField::hessian`], factorised by faer's sparse
//! Cholesky with a level shift μ (Levenberg–Marquardt style: μ grows while the shifted
//! Hessian is not positive definite or a full step fails, and shrinks after full steps),
//! a backtracking (Armijo) line search on E, and the same stop as FIRE's
//! (largest force on a disk below f_tol). `AMORPH_NEWTON_TRACE=1` prints one line per
//! iteration (F_max, E, μ, the accepted step length). Measured against FIRE in
//! docs/performance.md (session 24) and not adopted.

use std::time::Instant;

use amorph_contact::{DVec2, ForceField};
use faer::Side;
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMat, Triplet};

/// What a Newton run did.
#[derive(Clone, Debug, Default)]
pub struct NewtonReport {
    pub converged: bool,
    pub iterations: u64,
    /// Force evaluations (energy and forces), the line search's included.
    pub evaluations: u64,
    /// Numeric Cholesky factorisations (failed ones included).
    pub factorisations: u64,
    /// Symbolic factorisations (one per neighbour-list pattern).
    pub symbolic: u64,
    pub energy: f64,
    pub f_max: f64,
    /// Seconds spent assembling and factorising.
    pub secs_linear: f64,
}

fn f_max(f: &[DVec2]) -> f64 {
    f.iter().map(|v| v.length()).fold(0.0, f64::max)
}

/// Minimise the energy of `ff` over `pos` until F_max < `f_tol` or `max_iter` iterations.
pub fn newton(ff: &mut ForceField, pos: &mut [DVec2], f_tol: f64, max_iter: u64) -> NewtonReport {
    let n = pos.len();
    let dim = 2 * n;
    let mut rep = NewtonReport::default();
    let mut f = vec![DVec2::ZERO; n];
    let mut ft = vec![DVec2::ZERO; n];
    let mut trial = pos.to_vec();
    let mut e = ff.compute(pos, &mut f).energy;
    rep.evaluations += 1;
    let mut symbolic: Option<(usize, SymbolicLlt<usize>)> = None;
    let mut mu = 0.0f64;
    // the largest displacement of a disk per iteration (a quarter of the skin)
    let cap = 0.25 * ff.neighbour_list().skin();
    loop {
        let fm = f_max(&f);
        rep.energy = e;
        rep.f_max = fm;
        if fm < f_tol {
            rep.converged = true;
            return rep;
        }
        if rep.iterations >= max_iter {
            return rep;
        }
        rep.iterations += 1;
        let t0 = Instant::now();
        let h = ff.hessian(pos);
        let dmax = h
            .diag
            .iter()
            .map(|b| b[0].max(b[3]))
            .fold(0.0f64, f64::max)
            .max(f64::MIN_POSITIVE);
        let mu_min = 1e-10 * dmax;
        mu = mu.max(mu_min);
        let mut trips = Vec::with_capacity(3 * n + 4 * h.off.len());
        for (i, b) in h.diag.iter().enumerate() {
            trips.push(Triplet::new(2 * i, 2 * i, b[0]));
            trips.push(Triplet::new(2 * i + 1, 2 * i, b[2]));
            trips.push(Triplet::new(2 * i + 1, 2 * i + 1, b[3]));
        }
        for &(i, j, b) in &h.off {
            let (i, j) = (i as usize, j as usize);
            trips.push(Triplet::new(2 * i, 2 * j, b[0]));
            trips.push(Triplet::new(2 * i, 2 * j + 1, b[1]));
            trips.push(Triplet::new(2 * i + 1, 2 * j, b[2]));
            trips.push(Triplet::new(2 * i + 1, 2 * j + 1, b[3]));
        }
        let mut mat = SparseColMat::<usize, f64>::try_new_from_triplets(dim, dim, &trips)
            .expect("a valid pattern");
        if symbolic.as_ref().is_none_or(|(b, _)| *b != h.list_builds) {
            let s = SymbolicLlt::try_new(mat.symbolic(), Side::Lower).expect("symbolic");
            symbolic = Some((h.list_builds, s));
            rep.symbolic += 1;
        }
        let sym = symbolic.as_ref().expect("set above").1.clone();
        // the diagonal entries' positions in the value array (first of each column: rows
        // are sorted and the diagonal is the smallest row of a lower column)
        let col_ptr: Vec<usize> = mat.symbolic().col_ptr()[..dim].to_vec();
        let base: Vec<f64> = col_ptr.iter().map(|&k| mat.val()[k]).collect();
        let llt = loop {
            for (&k, &b) in col_ptr.iter().zip(&base) {
                mat.val_mut()[k] = b + mu;
            }
            rep.factorisations += 1;
            match Llt::try_new_with_symbolic(sym.clone(), mat.as_ref(), Side::Lower) {
                Ok(l) => break l,
                Err(_) => mu = (4.0 * mu).max(1e-6 * dmax),
            }
        };
        let mut rhs = faer::Mat::<f64>::zeros(dim, 1);
        for i in 0..n {
            rhs[(2 * i, 0)] = f[i].x;
            rhs[(2 * i + 1, 0)] = f[i].y;
        }
        llt.solve_in_place(rhs.as_mut());
        rep.secs_linear += t0.elapsed().as_secs_f64();
        let mut p: Vec<DVec2> = (0..n)
            .map(|i| DVec2::new(rhs[(2 * i, 0)], rhs[(2 * i + 1, 0)]))
            .collect();
        // The annulus is round and frictionless: a rigid rotation about the centre is a
        // zero mode of H, along which the shifted solve returns round-off / μ. Take it
        // out (the forces have no torque, so the rotation is no part of the descent).
        let (mut tq, mut i2) = (0.0, 0.0);
        for (x, d) in pos.iter().zip(&p) {
            tq += x.perp_dot(*d);
            i2 += x.length_squared();
        }
        let omega = if i2 > 0.0 { tq / i2 } else { 0.0 };
        for (x, d) in pos.iter().zip(p.iter_mut()) {
            *d -= omega * x.perp();
        }
        let pm = f_max(&p);
        if pm > cap {
            let s = cap / pm;
            p.iter_mut().for_each(|v| *v *= s);
        }
        let slope: f64 = f.iter().zip(&p).map(|(a, b)| a.dot(*b)).sum();
        let mut alpha = 1.0;
        let mut accepted = false;
        for _ in 0..30 {
            for ((t, x), d) in trial.iter_mut().zip(pos.iter()).zip(&p) {
                *t = *x + alpha * *d;
            }
            let et = ff.compute(&trial, &mut ft).energy;
            rep.evaluations += 1;
            let roundoff = (et - e).abs() <= 1e-13 * e.abs().max(f64::MIN_POSITIVE);
            if et <= e - 1e-4 * alpha * slope || (roundoff && f_max(&ft) < fm) {
                accepted = true;
                pos.copy_from_slice(&trial);
                std::mem::swap(&mut f, &mut ft);
                e = et;
                break;
            }
            alpha *= 0.5;
        }
        if std::env::var_os("AMORPH_NEWTON_TRACE").is_some() {
            eprintln!(
                "newton: it {} F_max {fm:.3e} E {e:.9e} mu/dmax {:.1e} alpha {alpha} capped {}",
                rep.iterations,
                mu / dmax,
                pm > cap
            );
        }
        if !accepted {
            // no decrease along the shifted Newton direction: shift harder
            mu = (16.0 * mu).max(1e-6 * dmax);
        } else if alpha == 1.0 {
            mu = (0.25 * mu).max(mu_min);
        } else {
            mu *= 2.0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use amorph_contact::{ContactParams, observe};
    use amorph_packing::{PackParams, pack, relax};

    /// After a 0.2 % inflation the packing stays in its basin, so Newton and FIRE must
    /// find the same minimum (energy to 1e-8, every disk but the rattlers to 1e-6 once a
    /// rigid rotation is taken out), and
    /// Newton, whose Hessian is exact, must get there in a handful of iterations where
    /// FIRE takes thousands of steps (a wrong Hessian block would cost it the quadratic
    /// convergence, or the agreement).
    #[test]
    fn newton_and_fire_find_the_same_minimum_in_few_iterations() {
        let base = pack(
            &PackParams {
                n: 400,
                seed: 3,
                ..PackParams::default()
            },
            &mut |_| {},
        )
        .unwrap()
        .config;
        let mut by_fire = base.clone();
        by_fire.r_in *= 1.002;
        let mut by_newton = by_fire.clone();
        let fire = amorph_fire::FireParams {
            f_tol: 1e-6,
            ..amorph_fire::FireParams::default()
        };
        let fire_rep = relax(&mut by_fire, ContactParams::default(), &fire).unwrap();
        let mut ff = ForceField::new(&by_newton, ContactParams::default()).unwrap();
        let rep = newton(&mut ff, &mut by_newton.pos, 1e-6, 100);
        assert!(rep.converged && rep.f_max < 1e-6, "{rep:?}");
        assert!(
            rep.iterations <= 25 && fire_rep.steps() > 50 * rep.iterations,
            "Newton {} iterations, FIRE {} steps",
            rep.iterations,
            fire_rep.steps()
        );
        let (a, b) = (
            observe(&by_fire, ContactParams::default()).unwrap().0,
            observe(&by_newton, ContactParams::default()).unwrap().0,
        );
        assert!(
            ((a.energy - b.energy) / a.energy).abs() < 1e-8,
            "E {} (FIRE) vs {} (Newton)",
            a.energy,
            b.energy
        );
        // The annulus is round and frictionless, so a minimum rotated rigidly about the
        // centre is the same minimum; FIRE's per-disk displacement cap turns the packing
        // by ~10⁻⁶ rad (measured here: 8·10⁻⁷). Compare modulo the rotation, taken as the
        // median of the disks' angular differences (the rattlers are outliers).
        let mut angles: Vec<f64> = by_fire
            .pos
            .iter()
            .zip(&by_newton.pos)
            .map(|(p, q)| p.perp_dot(*q - *p) / p.length_squared())
            .collect();
        angles.sort_by(f64::total_cmp);
        let theta = angles[angles.len() / 2];
        assert!(theta.abs() < 1e-4, "rotated by {theta:e} rad");
        let (c, s) = (theta.cos(), theta.sin());
        let apart = by_fire
            .pos
            .iter()
            .zip(&by_newton.pos)
            .filter(|(p, q)| {
                // q turned back by θ
                let back = DVec2::new(c * q.x + s * q.y, -s * q.x + c * q.y);
                (**p - back).length() > 1e-6
            })
            .count();
        assert!(
            apart <= a.rattlers,
            "{apart} disks differ beyond a rotation of {theta:e} rad, {} rattlers",
            a.rattlers
        );
    }
}
