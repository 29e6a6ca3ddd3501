//! Preparation at a target pressure by one minimisation of the enthalpy (issue 8): the
//! wall radius is one more degree of freedom and the disks follow it affinely, as in
//! LAMMPS's `fix box/relax`.
//!
//! # The objective
//!
//! H(s, L) = E(x = (L/L₀) s; r_out = L) + P_H · π (L² − r_in²), over the reduced
//! positions s_i and the wall radius L (positions scaled about the centre, where the
//! central disk sits with its radius r_in fixed; L₀ is the wall radius the minimisation
//! starts from, so s = x there). Its forces:
//!
//! - on s_i: −∂H/∂s_i = (L/L₀) F_i;
//! - on L: −∂H/∂L = −[(Σ_wall |x_i| F − Σ ℓ_c F_c)/L + ∂E/∂r_out|_x] − 2π P_H L, with
//!   Σ ℓ_c F_c the virial sum over disk–disk and disk–central-disk contacts and
//!   ∂E/∂r_out|_x = −Σ_wall F (flat wall; [`Totals::de_dr_out_affine`]).
//!
//! At its minimum 2π L² P_H = Σ ℓ_c F_c + Σ_wall F (L − |x_i|), which with the disks in
//! equilibrium (Σ ℓ_c F_c = Σ_wall |x_i| F) is P_H = Σ_wall F/(2π L): the enthalpy's
//! pressure is the wall pressure. The virial pressure P = Σ ℓ_c F_c/(2A) of the target
//! is not, and A = π(L² − r_in²) ≠ π L². The two differ by about ⟨R⟩/r_out (3 % at
//! N = 1000, 1 % at N = 10⁴), so P_H is not the target itself: it is chosen from the
//! state so that the minimum has the target's virial pressure,
//! P_H = (2A P_target + Σ_wall F (L − |x_i|)) / (2π L²), from the starting state scaled
//! to the target, and after each minimisation from its result.
//!
//! # The coordinate of L and its mass
//!
//! FIRE has unit masses, so the coordinate of the wall is u = L − L₀ itself (a length):
//! a step of u moves the wall, and the disks next to it, by as much as a step moves a
//! disk, and the same `max_displacement` cap (its own block of two, the second
//! component always zero) keeps it from jumping. Its stiffness, about the affine bulk
//! modulus times 4π, is of the order of a disk's contact stiffness times its contact
//! number, so the stable time step is the disks' one. FIRE then drives every block,
//! u's included, below f_tol: |∂H/∂L| < f_tol is a pressure error of f_tol/(2π L),
//! far inside any tolerance.
//!
//! # The rounds
//!
//! One round: the enthalpy minimisation, then a relaxation at the fixed wall radius it
//! found (disk forces (L/L₀)F_i < f_tol are not quite F_i < f_tol) and the virial
//! pressure measured. Within `rel_tol` it is done; otherwise P_H is updated from the
//! relaxed state (above) and another round starts from it. One round is the rule at
//! P = 0.41 and 30 (tests/enthalpy.rs); a packing that rearranges between rounds gets
//! up to [`MAX_ROUNDS`].

use std::f64::consts::PI;
use std::time::Instant;

use amorph_contact::{Config, ContactParams, DVec2, ForceField, Totals};
use amorph_fire::{Fire, FireParams, FireReport, FireState, Objective};
use rayon::prelude::*;

use crate::PackingError;
use crate::relax::{FireSnapshot, Progress, RelaxReport, fire_on_pool};
use crate::search::{PackParams, PackSnapshot, PackStore, PressureStep};

/// Most enthalpy rounds (minimisation + relaxation at fixed r_out) of one search.
pub const MAX_ROUNDS: usize = 8;

/// Disks per parallel task of the affine map (elementwise: the result does not depend
/// on the thread count).
const PAR_MIN: usize = 4096;

/// The enthalpy over (s, u) as a FIRE objective: `y = [s_0x, s_0y, …, u, 0]`.
struct EnthalpyObjective<'a> {
    ff: &'a mut ForceField,
    r_in: f64,
    r_out0: f64,
    p_h: f64,
    x: Vec<DVec2>,
    f: Vec<DVec2>,
}

impl EnthalpyObjective<'_> {
    fn n(&self) -> usize {
        self.x.len()
    }

    /// The disks at `y`'s reduced positions scaled to its wall radius, the wall moved
    /// there: returns (L, L/L₀).
    fn place(&mut self, y: &[f64]) -> (f64, f64) {
        let (l, lam, s) = self.wall(y);
        amorph_contact::place(s, lam, &mut self.x);
        (l, lam)
    }

    /// `y`'s wall radius L, L/L₀ and reduced positions, the wall moved there.
    fn wall<'y>(&mut self, y: &'y [f64]) -> (f64, f64, &'y [DVec2]) {
        let n = self.n();
        let l = self.r_out0 + y[2 * n];
        self.ff.move_wall(l);
        (l, l / self.r_out0, bytemuck::cast_slice(&y[..2 * n]))
    }

    /// The wall's block of the forces (`fl`: −∂H/∂L and 0) from the totals at wall radius
    /// `l`; returns the enthalpy H.
    fn wall_block(&self, t: &Totals, l: f64, fl: &mut [f64]) -> f64 {
        fl[0] = -(t.de_dr_out_affine(l) + 2.0 * PI * self.p_h * l);
        fl[1] = 0.0;
        t.energy + self.p_h * PI * (l * l - self.r_in * self.r_in)
    }
}

impl Objective for EnthalpyObjective<'_> {
    fn block(&self) -> usize {
        2
    }
    fn evaluate(&mut self, y: &[f64], forces: &mut [f64]) -> f64 {
        let n = self.n();
        let (l, lam) = self.place(y);
        let t = self.ff.compute(&self.x, &mut self.f);
        let (fs, fl) = forces.split_at_mut(2 * n);
        let fs: &mut [DVec2] = bytemuck::cast_slice_mut(fs);
        fs.par_iter_mut()
            .with_min_len(PAR_MIN)
            .zip(self.f.par_iter())
            .for_each(|(a, f)| *a = *f * lam);
        self.wall_block(&t, l, fl)
    }
    /// [`evaluate`](Self::evaluate) with FIRE's sums in the force pass, bitwise the same:
    /// the kernel reads the reduced positions and scales them by L/L₀ as it reads them
    /// (the multiplication of [`place`](Self::place), which is not run: `x` is only
    /// filled for a rebuild of the neighbour list), writes the disks' forces straight
    /// into FIRE's vector, and each group's hook scales them by L/L₀ (the same
    /// multiplication) and takes its chunk's sums. The chunk that holds the wall's block
    /// (after the last disk) is summed once that block, which needs the totals, is
    /// written.
    fn evaluate_fused(
        &mut self,
        y: &[f64],
        forces: &mut [f64],
        sums: amorph_fire::FusedSums<'_>,
        out: &mut [amorph_fire::ChunkSums],
    ) -> Option<f64> {
        let n = self.n();
        let chunk = sums.chunk_len();
        let group = chunk / 2;
        if chunk % 2 != 0 || group % ForceField::GROUP_QUANTUM != 0 {
            return None;
        }
        let groups = n.div_ceil(group);
        // the chunk of coordinate 2n (the wall's u), and whether disks share it
        let wall_chunk = 2 * n / chunk;
        let shared = wall_chunk < groups;
        let (l, lam, s) = self.wall(y);
        let (fs, fl) = forces.split_at_mut(2 * n);
        let t = self.ff.compute_grouped_scaled(
            s,
            lam,
            &mut self.x,
            bytemuck::cast_slice_mut(fs),
            group,
            &mut out[..groups],
            &|g, f| {
                f.iter_mut().for_each(|a| *a *= lam);
                if shared && g == wall_chunk {
                    amorph_fire::ChunkSums::default()
                } else {
                    sums.sums(g, bytemuck::cast_slice(f))
                }
            },
        )?;
        let h = self.wall_block(&t, l, fl);
        let lo = wall_chunk * chunk;
        out[wall_chunk] = sums.sums(wall_chunk, &forces[lo..]);
        Some(h)
    }
    /// The disks' bound in the reduced coordinates (their Hessian is (L/L₀)² that of
    /// the positions). The wall's coordinate u is not in it: its stiffness is of the
    /// order of a disk's (module docs), and an uphill step of FIRE catches the rest.
    fn curvature_bound(&mut self, y: &[f64]) -> Option<f64> {
        // the fused evaluation does not place the disks
        let (_, lam) = self.place(y);
        Some(lam * lam * self.ff.curvature_bound(&self.x))
    }
}

/// The enthalpy H = E + p π (r_out² − r_in²) of `cfg` and its derivative dH/dr_out with
/// every disk position scaled with the wall about the centre (reduced coordinates and
/// r_in fixed): what the enthalpy minimisation uses as the force on the wall radius
/// (with the opposite sign). For tests and diagnostics.
pub fn enthalpy(cfg: &Config, contact: ContactParams, p: f64) -> Result<(f64, f64), PackingError> {
    let mut ff = ForceField::new(cfg, contact)?;
    let mut f = vec![DVec2::ZERO; cfg.n()];
    let t = ff.compute(&cfg.pos, &mut f);
    amorph_contact::check_finite_forces(cfg, &f)?;
    let l = cfg.r_out;
    Ok((
        t.energy + p * cfg.area(),
        t.de_dr_out_affine(l) + 2.0 * PI * p * l,
    ))
}

/// The wall contacts' share of the enthalpy's pressure (times 2π L²): −L dE/dL − virial
/// = −Σ_wall |x_i| F − L ∂E/∂r_out|_x, which is Σ_wall F (L − |x_i|) for a flat wall.
fn wall_share(t: &Totals, l: f64) -> f64 {
    -l * t.de_dr_out_affine(l) - t.virial
}

fn totals(ff: &mut ForceField, cfg: &Config) -> Totals {
    let mut f = vec![DVec2::ZERO; cfg.n()];
    ff.compute(&cfg.pos, &mut f)
}

/// The enthalpy route of the pressure search (module docs): rounds of one enthalpy
/// minimisation and one relaxation at fixed r_out, until |P − target| ≤ rel_tol·target;
/// snapshotting its minimisations into `store` and resuming inside the one `resume`
/// names (`cfg`, `relaxations` and `search` are then the snapshot's).
#[allow(clippy::too_many_arguments)]
pub(crate) fn enthalpy_search(
    cfg: &mut Config,
    ff: &mut ForceField,
    params: &PackParams,
    (target, rel_tol): (f64, f64),
    relaxations: &mut Vec<RelaxReport>,
    search: &mut Vec<PressureStep>,
    (mut store, resume): (Option<&mut dyn PackStore>, Option<PackSnapshot>),
    progress: &mut dyn FnMut(&Progress),
) -> Result<(), PackingError> {
    let n = cfg.n();
    // where a resumed search starts: its round, and whether inside the fixed-r_out part
    let (first_round, mut p_h, mut resume) = match resume {
        Some(snap) => {
            let (round, fixed) = parse_stage(&snap.stage).ok_or_else(|| {
                PackingError::BadParameter(format!(
                    "the preparation's snapshot names the minimisation {:?}, which the enthalpy route does not have; delete the partial checkpoint to prepare again",
                    snap.stage
                ))
            })?;
            // both parts of a round are FIRE's
            snap.fire_only()?;
            (round, snap.p_h, Some((fixed, snap)))
        }
        None => {
            let t = totals(ff, cfg);
            let area = cfg.area();
            let p = t.virial / (2.0 * area);
            search.push(PressureStep {
                r_out: cfg.r_out,
                phi: cfg.phi(),
                pressure: p,
                fire_steps: relaxations.last().map_or(0, RelaxReport::steps),
            });
            if (p - target).abs() <= rel_tol * target {
                return Ok(());
            }
            // the wall's share relative to the virial at the start, scaled to the target
            // (both are proportional to the contact forces); none for an unjammed start (a
            // second round corrects it)
            let share = if t.virial > 0.0 {
                wall_share(&t, cfg.r_out) / t.virial
            } else {
                0.0
            };
            let l = cfg.r_out;
            (
                1,
                2.0 * area * target * (1.0 + share) / (2.0 * PI * l * l),
                None,
            )
        }
    };
    let mut p = f64::NAN;
    for round in first_round..=MAX_ROUNDS {
        let stage = format!("enthalpy {round}");
        let fixed_stage = format!("{stage} fixed r_out");
        let here = resume.take();
        if !here.as_ref().is_some_and(|(fixed, _)| *fixed) {
            // the minimisation of this round
            let t0 = Instant::now();
            let r_out0 = cfg.r_out;
            let mut y: Vec<f64> = Vec::with_capacity(2 * n + 2);
            y.extend_from_slice(bytemuck::cast_slice(&cfg.pos));
            y.extend_from_slice(&[0.0, 0.0]);
            let (mut run, builds_before, seconds_before) = match &here {
                None => (Fire::new(&params.fire, 2 * n + 2), 0, 0.0),
                Some((_, snap)) => {
                    let f = snap.fire_only()?;
                    if f.pos.len() != n + 1 || f.r_out != r_out0 || f.r_in != cfg.r_in {
                        return Err(PackingError::BadParameter(format!(
                            "{stage}: the preparation's snapshot does not belong to this minimisation ({} coordinates at r_out = {}, expected {} at {r_out0}); delete the partial checkpoint to prepare again",
                            f.pos.len(),
                            f.r_out,
                            n + 1
                        )));
                    }
                    f.restore(ff, &mut y, &params.fire, &stage)?
                }
            };
            let builds0 = ff.neighbour_list().builds();
            let mut obj = EnthalpyObjective {
                ff: &mut *ff,
                r_in: cfg.r_in,
                r_out0,
                p_h,
                x: vec![DVec2::ZERO; n],
                f: vec![DVec2::ZERO; n],
            };
            let rep = match store.as_mut() {
                None => fire_on_pool(&mut obj, &mut y, &mut run, &stage, None, progress)?,
                Some(st) => {
                    let (r_in, done, found) = (cfg.r_in, relaxations.clone(), search.clone());
                    let make = |o: &EnthalpyObjective<'_>, y: &[f64], fs: &FireState| {
                        FireSnapshot::take(
                            o.ff,
                            (r_in, r_out0),
                            y,
                            fs,
                            builds_before + o.ff.neighbour_list().builds() - builds0,
                            seconds_before + t0.elapsed().as_secs_f64(),
                        )
                    };
                    let every = (st.every_secs(), st.since_save_secs());
                    // the round's context, made once; each snapshot is moved in for its
                    // write and dropped after it
                    let mut snapshot = PackSnapshot {
                        stage: stage.clone(),
                        config: cfg.clone(),
                        relaxations: done,
                        search: found,
                        p_h,
                        compression: Vec::new(),
                        fire: None,
                        dem: None,
                    };
                    let mut save = |f: FireSnapshot| snapshot.save_with(&mut **st, Some(f), None).0;
                    fire_on_pool(
                        &mut obj,
                        &mut y,
                        &mut run,
                        &stage,
                        Some((every, &make, &mut save)),
                        progress,
                    )?
                }
            };
            let l = r_out0 + y[2 * n];
            let lam = l / r_out0;
            let s: &[DVec2] = bytemuck::cast_slice(&y[..2 * n]);
            for (x, s) in cfg.pos.iter_mut().zip(s) {
                *x = *s * lam;
            }
            cfg.r_out = l;
            cfg.validate()?;
            ff.move_wall(l);
            relaxations.push(RelaxReport {
                fire: Some(rep),
                dem: None,
                lbfgs: None,
                list_builds: builds_before + ff.neighbour_list().builds() - builds0,
                seconds: seconds_before + t0.elapsed().as_secs_f64(),
            });
        }
        // the relaxation at the wall radius the minimisation found
        let l = cfg.r_out;
        let resume_fixed = here.and_then(|(fixed, snap)| if fixed { snap.fire } else { None });
        let fixed = crate::search::relax_stored(
            ff,
            cfg,
            &params.fire,
            &fixed_stage,
            (store.as_deref_mut(), resume_fixed),
            (relaxations, search, p_h),
            progress,
        )?;
        let steps = relaxations.last().map_or(0, RelaxReport::steps) + fixed.steps();
        relaxations.push(fixed);
        let t = totals(ff, cfg);
        let area = cfg.area();
        p = t.virial / (2.0 * area);
        search.push(PressureStep {
            r_out: l,
            phi: cfg.phi(),
            pressure: p,
            fire_steps: steps,
        });
        if (p - target).abs() <= rel_tol * target {
            return Ok(());
        }
        // the enthalpy's pressure that has the target's virial pressure at this state
        p_h = (2.0 * area * target + wall_share(&t, l)) / (2.0 * PI * l * l);
    }
    Err(PackingError::PressureSearch {
        iterations: relaxations.len(),
        reason: format!(
            "{MAX_ROUNDS} enthalpy minimisations did not land within the tolerance (the packing rearranges between them)"
        ),
        last_p: p,
        last_r_out: cfg.r_out,
        target,
    })
}

/// The objective without its fused evaluation: FIRE reduces by itself.
struct Plain<'a, 'b>(&'a mut EnthalpyObjective<'b>);

impl Objective for Plain<'_, '_> {
    fn block(&self) -> usize {
        self.0.block()
    }
    fn evaluate(&mut self, y: &[f64], forces: &mut [f64]) -> f64 {
        self.0.evaluate(y, forces)
    }
    fn curvature_bound(&mut self, y: &[f64]) -> Option<f64> {
        self.0.curvature_bound(y)
    }
}

/// For the benchmark harness (`cargo xtask bench --enthalpy`) and the tests: FIRE's
/// enthalpy minimisation of the preparation from `cfg` at the enthalpy pressure `p_h`,
/// for at most `fire.max_steps` steps, with FIRE's sums taken inside the force pass (`fused`,
/// the preparation's own path) or by FIRE's separate pass. Returns FIRE's report (converged
/// or not) and the final coordinates `[s_0x, s_0y, …, u, 0]` (reduced positions, then the
/// wall's displacement u = r_out − cfg.r_out).
pub fn enthalpy_steps(
    cfg: &Config,
    contact: ContactParams,
    fire: &FireParams,
    p_h: f64,
    fused: bool,
) -> Result<(FireReport, Vec<f64>), PackingError> {
    let n = cfg.n();
    let mut ff = ForceField::new(cfg, contact)?;
    let mut obj = EnthalpyObjective {
        ff: &mut ff,
        r_in: cfg.r_in,
        r_out0: cfg.r_out,
        p_h,
        x: vec![DVec2::ZERO; n],
        f: vec![DVec2::ZERO; n],
    };
    let mut y: Vec<f64> = Vec::with_capacity(2 * n + 2);
    y.extend_from_slice(bytemuck::cast_slice(&cfg.pos));
    y.extend_from_slice(&[0.0, 0.0]);
    let mut run = Fire::new(fire, 2 * n + 2);
    let go = |_: &amorph_fire::StepInfo| std::ops::ControlFlow::Continue(());
    let rep = if fused {
        run.run(&mut obj, &mut y, go)
    } else {
        run.run(&mut Plain(&mut obj), &mut y, go)
    };
    match rep {
        Ok(r) => Ok((r, y)),
        Err(amorph_fire::FireError::NotConverged { report, .. }) => Ok((*report, y)),
        Err(error) => Err(PackingError::Relax {
            stage: "enthalpy".into(),
            error,
        }),
    }
}

/// The round of a snapshot's stage name, and whether it is the fixed-r_out relaxation.
fn parse_stage(stage: &str) -> Option<(usize, bool)> {
    let rest = stage.strip_prefix("enthalpy ")?;
    let (k, fixed) = match rest.strip_suffix(" fixed r_out") {
        Some(k) => (k, true),
        None => (rest, false),
    };
    let k: usize = k.parse().ok()?;
    (1..=MAX_ROUNDS).contains(&k).then_some((k, fixed))
}

#[cfg(test)]
mod tests {
    use super::{enthalpy_steps, parse_stage};
    use amorph_contact::{Config, ContactParams, DVec2};
    use amorph_fire::{AdaptiveDtMax, FireParams};
    use rand::{Rng, SeedableRng};

    /// `n` bidisperse disks placed at random (overlaps allowed) in an annulus at Φ ≈ 0.9.
    fn start(n: usize, seed: u64) -> Config {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        let radius: Vec<f64> = (0..n).map(|i| if i % 2 == 0 { 0.5 } else { 0.7 }).collect();
        let area: f64 = radius.iter().map(|r| std::f64::consts::PI * r * r).sum();
        let r_in = 2.0;
        let r_out = (area / (0.9 * std::f64::consts::PI) + r_in * r_in).sqrt();
        let pos = radius
            .iter()
            .map(|r| {
                let rho = rng
                    .random_range((r_in + r).powi(2)..(r_out - r).powi(2))
                    .sqrt();
                let th: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                DVec2::new(rho * th.cos(), rho * th.sin())
            })
            .collect();
        Config::new(pos, radius, r_in, r_out).unwrap()
    }

    /// `enthalpy_steps` on `threads` threads: the report and the bits of the final
    /// coordinates.
    fn run(cfg: &Config, fire: &FireParams, fused: bool, threads: usize) -> (String, Vec<u64>) {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let (rep, y) = pool
            .install(|| enthalpy_steps(cfg, ContactParams::default(), fire, 0.3, fused))
            .unwrap();
        assert!(rep.steps > 0 && y[2 * cfg.n()] != 0.0, "the wall moved");
        (format!("{rep:?}"), y.iter().map(|v| v.to_bits()).collect())
    }

    /// The fused evaluation (forces scaled and FIRE's sums taken inside the force pass)
    /// runs bitwise the unfused one, for 1 and 2 threads, with and without the adaptive
    /// step, whether the wall's block shares a chunk with disks (n = 3000), ends a full
    /// chunk (2047) or is alone in its chunk (4096). It fails if the wall's chunk is
    /// summed before its block is written, or a chunk's forces are summed unscaled.
    #[test]
    fn fused_enthalpy_evaluation_is_the_plain_one_to_the_bit() {
        for n in [3000, 2047, 4096] {
            let cfg = start(n, n as u64);
            for adaptive in [false, true] {
                let fire = FireParams {
                    max_steps: 300,
                    f_tol: 1e-12,
                    adaptive_dt_max: adaptive.then(|| AdaptiveDtMax {
                        every: 7,
                        ..AdaptiveDtMax::with_fraction(0.9)
                    }),
                    ..FireParams::default()
                };
                let plain = run(&cfg, &fire, false, 1);
                for threads in [1, 2] {
                    let fused = run(&cfg, &fire, true, threads);
                    assert_eq!(
                        fused.0, plain.0,
                        "n = {n}, {threads} threads, adaptive {adaptive}"
                    );
                    assert!(
                        fused.1 == plain.1,
                        "n = {n}, {threads} threads, adaptive {adaptive}: coordinates differ"
                    );
                }
            }
        }
    }

    #[test]
    fn snapshot_stages_name_their_round_and_part() {
        assert_eq!(parse_stage("enthalpy 1"), Some((1, false)));
        assert_eq!(parse_stage("enthalpy 3 fixed r_out"), Some((3, true)));
        for bad in [
            "initial",
            "enthalpy",
            "enthalpy 0",
            "enthalpy 99",
            "enthalpy x fixed r_out",
        ] {
            assert_eq!(parse_stage(bad), None, "{bad}");
        }
    }
}
