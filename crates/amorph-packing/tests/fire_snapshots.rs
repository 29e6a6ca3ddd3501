//! FIRE relaxations keep snapshots as they go (`relax_dynamics_resumable` with a
//! `SnapshotStore`) and resume from one: taking snapshots changes no bit of the
//! relaxation, and a relaxation resumed from any of them ends in the bits of the
//! uninterrupted one, its report included (but the informational wall time).

use amorph_packing::{
    Config, DemSnapshot, Dynamics, FireParams, FireSnapshot, PackParams, RelaxReport,
    SnapshotStore, Target, pack, relax_dynamics, relax_dynamics_resumable,
};

/// Keeps every FIRE snapshot it is given; resumes from `resume`.
struct Recorder {
    resume: Option<FireSnapshot>,
    kept: Vec<FireSnapshot>,
    fail: bool,
}

impl SnapshotStore for Recorder {
    fn take(&mut self) -> Option<DemSnapshot> {
        None
    }
    fn save(&mut self, _: &DemSnapshot) -> Result<(), String> {
        unreachable!("FIRE takes no damped snapshot")
    }
    fn take_fire(&mut self) -> Option<FireSnapshot> {
        self.resume.take()
    }
    fn save_fire(&mut self, s: FireSnapshot) -> Result<(), String> {
        if self.fail {
            return Err("disk full".into());
        }
        self.kept.push(s);
        Ok(())
    }
    fn every_secs(&self) -> f64 {
        0.0 // a snapshot at every 1000th step
    }
}

/// The snapshots without their (informational) wall time.
fn timeless(v: &[FireSnapshot]) -> Vec<FireSnapshot> {
    v.iter()
        .map(|s| FireSnapshot {
            seconds: 0.0,
            ..s.clone()
        })
        .collect()
}

fn start() -> (Config, amorph_packing::ContactParams) {
    let p = PackParams {
        n: 800,
        seed: 4,
        target: Target::Pressure {
            p: 0.41,
            rel_tol: 0.02,
        },
        ..PackParams::default()
    };
    let packing = pack(&p, &mut |_| {}).unwrap();
    let mut cfg = packing.config;
    cfg.r_in *= 1.15; // an inflation: a relaxation of some thousand steps
    (cfg, p.contact)
}

fn same(a: &(Config, RelaxReport), b: &(Config, RelaxReport)) {
    let bits = |c: &Config| {
        c.pos
            .iter()
            .flat_map(|p| [p.x.to_bits(), p.y.to_bits()])
            .collect::<Vec<_>>()
    };
    assert!(bits(&a.0) == bits(&b.0), "positions differ");
    let strip = |r: &RelaxReport| RelaxReport {
        seconds: 0.0,
        ..r.clone()
    };
    assert_eq!(strip(&a.1), strip(&b.1));
}

fn run(
    cfg: &Config,
    contact: amorph_packing::ContactParams,
    store: Option<&mut Recorder>,
) -> (Config, RelaxReport) {
    try_run(cfg, contact, store).unwrap()
}

/// The relaxation of `cfg` (stage `inflated`), with `store` if given.
fn try_run(
    cfg: &Config,
    contact: amorph_packing::ContactParams,
    store: Option<&mut Recorder>,
) -> Result<(Config, RelaxReport), amorph_packing::PackingError> {
    let mut c = cfg.clone();
    let fire = FireParams::default();
    let (rep, tally) = match store {
        None => relax_dynamics(
            &mut c,
            contact,
            &fire,
            &Dynamics::Fire,
            "inflated",
            &mut |_| {},
        ),
        Some(s) => relax_dynamics_resumable(
            &mut c,
            contact,
            &fire,
            &Dynamics::Fire,
            "inflated",
            Some(s),
            &mut |_| {},
        ),
    }?;
    assert!(tally.is_none());
    Ok((c, rep))
}

#[test]
fn a_fire_relaxation_resumed_from_any_snapshot_is_the_uninterrupted_one() {
    let (cfg, contact) = start();
    let whole = run(&cfg, contact, None);
    let steps = whole.1.fire.as_ref().unwrap().steps;
    assert!(
        steps > 3000,
        "a relaxation of {steps} steps takes too few snapshots"
    );

    let mut rec = Recorder {
        resume: None,
        kept: Vec::new(),
        fail: false,
    };
    let snapped = run(&cfg, contact, Some(&mut rec));
    same(&whole, &snapped);
    // one at every 1000th step but the first and the converged one
    assert_eq!(
        rec.kept.len() as u64,
        (steps - 1) / 1000,
        "one snapshot per 1000 steps"
    );
    assert_eq!(rec.kept[0].fire.steps, 1000);
    assert!(
        rec.kept
            .windows(2)
            .all(|w| w[1].fire.steps == w[0].fire.steps + 1000)
    );

    for k in [0, rec.kept.len() / 2, rec.kept.len() - 1] {
        let mut again = Recorder {
            resume: Some(rec.kept[k].clone()),
            kept: Vec::new(),
            fail: false,
        };
        let resumed = run(&cfg, contact, Some(&mut again));
        same(&whole, &resumed);
        // it goes on snapshotting from there, the same snapshots (but the wall time)
        assert!(
            timeless(&again.kept) == timeless(&rec.kept[k + 1..]),
            "the snapshots after a resume from snapshot {k} differ"
        );
    }

    // a snapshot of another relaxation is refused by name
    let mut other = rec.kept[0].clone();
    other.r_in *= 1.01;
    let mut bad = Recorder {
        resume: Some(other),
        kept: Vec::new(),
        fail: false,
    };
    let e = try_run(&cfg, contact, Some(&mut bad))
        .unwrap_err()
        .to_string();
    assert!(e.contains("FIRE snapshot") && e.contains("inflated"), "{e}");

    // a snapshot that cannot be kept stops the relaxation with the reason
    let mut full = Recorder {
        resume: None,
        kept: Vec::new(),
        fail: true,
    };
    let e = try_run(&cfg, contact, Some(&mut full))
        .unwrap_err()
        .to_string();
    assert!(e.contains("disk full") && e.contains("snapshot"), "{e}");
}

/// Keeps every snapshot of a preparation; resumes from `resume`.
#[derive(Default)]
struct PrepRecorder {
    resume: Option<amorph_packing::PackSnapshot>,
    kept: Vec<amorph_packing::PackSnapshot>,
}

impl amorph_packing::PackStore for PrepRecorder {
    fn take(&mut self) -> Option<amorph_packing::PackSnapshot> {
        self.resume.take()
    }
    fn save(&mut self, s: &amorph_packing::PackSnapshot) -> Result<(), String> {
        self.kept.push(s.clone());
        Ok(())
    }
    fn every_secs(&self) -> f64 {
        0.0
    }
}

/// The error of a preparation resumed from `snapshot`, which it must refuse.
fn refused(p: &PackParams, snapshot: amorph_packing::PackSnapshot) -> String {
    let mut again = PrepRecorder {
        resume: Some(snapshot),
        kept: Vec::new(),
    };
    amorph_packing::pack_resumable(p, Some(&mut again), &mut |_| {})
        .unwrap_err()
        .to_string()
}

/// The packing's positions and wall radius as bits.
fn bits(c: &Config) -> Vec<u64> {
    c.pos
        .iter()
        .flat_map(|q| [q.x.to_bits(), q.y.to_bits()])
        .chain([c.r_out.to_bits()])
        .collect()
}

/// Prepares `p` whole, then snapshotted, then resumed from the first snapshot of every
/// stage it kept (`stages` among them), from `extra` (made from the kept snapshots),
/// from one in the middle and from the last: the same packing, search, compression and
/// step counts every time. Returns the snapshots.
fn resumes_anywhere(
    p: &PackParams,
    stages: &[&str],
    extra: &dyn Fn(&[amorph_packing::PackSnapshot]) -> Vec<amorph_packing::PackSnapshot>,
) -> Vec<amorph_packing::PackSnapshot> {
    assert!(p.snapshotted());
    let whole = pack(p, &mut |_| {}).unwrap();
    let mut rec = PrepRecorder::default();
    let snapped = amorph_packing::pack_resumable(p, Some(&mut rec), &mut |_| {}).unwrap();
    assert!(
        bits(&snapped.config) == bits(&whole.config),
        "snapshots changed the packing"
    );
    assert_eq!(snapped.search, whole.search);
    assert_eq!(snapped.compression, whole.compression);
    let kept: Vec<&str> = rec.kept.iter().map(|s| s.stage.as_str()).collect();
    for st in stages {
        assert!(kept.contains(st), "no snapshot in {st}: {kept:?}");
    }
    let mut picks: Vec<amorph_packing::PackSnapshot> = Vec::new();
    for (k, st) in kept.iter().enumerate() {
        if kept[..k].iter().all(|s| s != st) {
            picks.push(rec.kept[k].clone());
        }
    }
    picks.extend(extra(&rec.kept));
    picks.push(rec.kept[rec.kept.len() / 2].clone());
    picks.push(rec.kept[rec.kept.len() - 1].clone());
    let steps = |pk: &amorph_packing::Packing| {
        pk.relaxations
            .iter()
            .map(RelaxReport::steps)
            .collect::<Vec<_>>()
    };
    for snap in picks {
        let what = format!(
            "{} (FIRE {}, damped {})",
            snap.stage,
            snap.fire.is_some(),
            snap.dem.is_some()
        );
        let mut again = PrepRecorder {
            resume: Some(snap),
            kept: Vec::new(),
        };
        let resumed = amorph_packing::pack_resumable(p, Some(&mut again), &mut |_| {}).unwrap();
        assert!(
            bits(&resumed.config) == bits(&whole.config),
            "resumed from {what}: another packing"
        );
        assert_eq!(resumed.search, whole.search, "from {what}");
        assert_eq!(resumed.compression, whole.compression, "from {what}");
        assert_eq!(steps(&resumed), steps(&whole), "from {what}");
    }
    rec.kept
}

/// The preparation by the enthalpy route, snapshotted in each of its minimisations (the
/// initial relaxation, the enthalpy minimisation, the relaxation at fixed r_out): it is
/// the packing of an unsnapshotted `pack`, and so is one resumed from a snapshot taken
/// in any of them.
#[test]
fn a_preparation_resumed_inside_any_minimisation_is_the_uninterrupted_one() {
    let p = PackParams {
        n: 800,
        seed: 2,
        target: Target::Pressure {
            p: 0.41,
            rel_tol: 0.01,
        },
        pressure_search: amorph_packing::PressureSearch::Enthalpy,
        ..PackParams::default()
    };
    // (the relaxation at fixed r_out after the minimisation takes under 1000 steps here,
    // as it does at N = 80,000, so it has no snapshot of its own)
    resumes_anywhere(&p, &["initial", "enthalpy 1"], &|_| Vec::new());
    // a preparation the snapshots do not cover ignores the store
    let annealed = PackParams {
        anneal: Some(amorph_packing::Anneal {
            cycles: 1,
            inflation: 0.05,
        }),
        ..p.clone()
    };
    assert!(!annealed.snapshotted());
}

/// The bracket search (the protocol study's preparation, 10–57 min at N = 80,000) is
/// snapshotted inside each of its relaxations: resumed from any of them it is the
/// uninterrupted packing, its decisions up to the snapshot replayed; a snapshot whose
/// search points this search would not have made is refused by name.
#[test]
fn a_bracket_search_resumed_inside_any_relaxation_is_the_uninterrupted_one() {
    let p = PackParams {
        n: 800,
        seed: 3,
        target: Target::Pressure {
            p: 0.41,
            rel_tol: 0.01,
        },
        pressure_search: amorph_packing::PressureSearch::Bracket,
        ..PackParams::default()
    };
    let kept = resumes_anywhere(
        &p,
        &["initial", "P search 1", "P search 2", "P search 3"],
        &|_| Vec::new(),
    );
    // a later iteration's snapshot, with one of the points before it altered
    let late = kept
        .iter()
        .rev()
        .find(|s| s.stage.starts_with("P search ") && s.search.len() >= 3)
        .expect("a snapshot from the third iteration on")
        .clone();
    let mut bad = late.clone();
    bad.search[1].pressure *= 1.5;
    let e = refused(&p, bad);
    assert!(
        e.contains("does not belong to this pressure search") && e.contains(&late.stage),
        "{e}"
    );
    // an enthalpy snapshot is not the bracket's
    let mut other = late;
    other.stage = "enthalpy 1".into();
    let e = refused(&p, other);
    assert!(e.contains("no such minimisation"), "{e}");
}

/// The research line's stepwise compression (an hour per seed at N = 10,000 with its
/// damped steps at dt = 10⁻⁴) is snapshotted inside each step, and the pressure search after it
/// carries the compression's steps: resumed from any of them it is the uninterrupted
/// packing. FIRE steps, then the bracket search.
#[test]
fn a_compression_resumed_inside_any_step_is_the_uninterrupted_one() {
    let p = PackParams {
        n: 400,
        seed: 2,
        target: Target::Pressure {
            p: 2.0,
            rel_tol: 0.01,
        },
        route: amorph_packing::Route::Compress {
            step: 0.05,
            phi_dilute: 0.80,
        },
        pressure_search: amorph_packing::PressureSearch::Bracket,
        ..PackParams::default()
    };
    let kept = resumes_anywhere(&p, &["initial", "compress 1", "P search 1"], &|_| {
        Vec::new()
    });
    let search = kept.iter().find(|s| s.stage == "P search 1").unwrap();
    assert!(
        !search.compression.is_empty(),
        "the search's snapshots carry the compression"
    );
    // a step's snapshot with a step of the compression before it dropped is refused
    let mut bad = kept
        .iter()
        .rev()
        .find(|s| s.stage.starts_with("compress ") && s.compression.len() >= 2)
        .expect("a snapshot from the third step on")
        .clone();
    bad.compression.pop();
    let e = refused(&p, bad);
    assert!(e.contains("does not belong to this compression"), "{e}");
}

/// The research line's preparation, small: 200 disks compressed stepwise to P = 5, each
/// step relaxed by its damping (γ_n = 500 + γ_v = 0.4, dt = 5·10⁻⁴).
fn damped_compression() -> PackParams {
    PackParams {
        n: 200,
        seed: 2,
        target: Target::Pressure {
            p: 5.0,
            rel_tol: 0.02,
        },
        route: amorph_packing::Route::Compress {
            step: 0.05,
            phi_dilute: 0.78,
        },
        dynamics: Dynamics::Dem(amorph_packing::DemRelax {
            params: amorph_packing::DemParams {
                dt: 5e-4,
                gamma_n: 500.0,
                gamma_viscous: 0.4,
                limit_damping: false,
            },
            ..amorph_packing::DemRelax::default()
        }),
        ..PackParams::default()
    }
}

/// A compression whose steps are relaxed by damped dynamics handing off to FIRE (the
/// research line's preparation): resumed in the damped part, in the FIRE tail with the
/// damped end state, and in the tail without it (the dynamics rerun), it is the
/// uninterrupted packing.
#[test]
fn a_damped_compression_resumed_in_either_part_is_the_uninterrupted_one() {
    let mut p = damped_compression();
    // an early hand-off (after 3000 steps or at rest), so that FIRE's tails are long
    // enough to be snapshotted
    if let Dynamics::Dem(d) = &mut p.dynamics {
        d.handoff = Some(amorph_packing::Handoff {
            after_steps: 3000,
            ..amorph_packing::Handoff::default()
        });
    }
    // and a short FIRE step, for the same reason
    p.fire = FireParams {
        dt_start: 0.002,
        dt_max: 0.005,
        ..FireParams::default()
    };
    let pick = |kept: &[amorph_packing::PackSnapshot]| {
        let step = |s: &amorph_packing::PackSnapshot| s.stage.starts_with("compress ");
        let dem_only = kept
            .iter()
            .rfind(|s| step(s) && s.dem.is_some() && s.fire.is_none())
            .expect("a snapshot in a step's damped part")
            .clone();
        let tail = kept
            .iter()
            .rfind(|s| step(s) && s.dem.is_some() && s.fire.is_some())
            .expect("a snapshot in a step's FIRE tail")
            .clone();
        let mut tail_alone = tail.clone();
        tail_alone.dem = None;
        vec![dem_only, tail, tail_alone]
    };
    resumes_anywhere(&p, &["initial", "compress 1"], &pick);
}

/// Keeps the damped part's snapshots and the FIRE tail's, each FIRE one with the damped
/// snapshot last kept before it (as the cycle's stage store does); resumes from `resume`.
#[derive(Default)]
struct HandoffRecorder {
    resume: (Option<DemSnapshot>, Option<FireSnapshot>),
    last_dem: Option<DemSnapshot>,
    dem: Vec<DemSnapshot>,
    fire: Vec<(Option<DemSnapshot>, FireSnapshot)>,
}

impl SnapshotStore for HandoffRecorder {
    fn take(&mut self) -> Option<DemSnapshot> {
        self.last_dem.clone_from(&self.resume.0);
        self.resume.0.take()
    }
    fn save(&mut self, s: &DemSnapshot) -> Result<(), String> {
        self.last_dem = Some(s.clone());
        self.dem.push(s.clone());
        Ok(())
    }
    fn take_fire(&mut self) -> Option<FireSnapshot> {
        self.resume.1.take()
    }
    fn save_fire(&mut self, s: FireSnapshot) -> Result<(), String> {
        self.fire.push((self.last_dem.clone(), s));
        Ok(())
    }
    fn every_secs(&self) -> f64 {
        0.0
    }
}

/// A damped relaxation that hands off to FIRE (viscous damping, then FIRE from
/// F_max < 10⁻³): its FIRE tail is snapshotted too, and a relaxation resumed inside the
/// tail, with or without the damped part's last snapshot, ends in the bits of the
/// uninterrupted one: positions, report and the per-disk dissipation.
#[test]
fn a_damped_relaxation_resumed_inside_its_fire_tail_is_the_uninterrupted_one() {
    let (cfg, contact) = start();
    let dynamics = Dynamics::Dem(amorph_packing::DemRelax {
        params: amorph_packing::DemParams {
            dt: 5e-4,
            gamma_n: 0.0,
            gamma_viscous: 1.0,
            limit_damping: false,
        },
        handoff: Some(amorph_packing::Handoff::default()),
        ..amorph_packing::DemRelax::default()
    });
    let fire = FireParams::default();
    type Run = (Config, RelaxReport, Vec<[f64; 2]>);
    let go = |store: Option<&mut HandoffRecorder>| -> Run {
        let mut c = cfg.clone();
        let (rep, tally) = relax_dynamics_resumable(
            &mut c,
            contact,
            &fire,
            &dynamics,
            "inflated",
            store.map(|s| s as &mut dyn SnapshotStore),
            &mut |_| {},
        )
        .unwrap();
        (c, rep, tally.unwrap())
    };
    let check = |a: &Run, b: &Run, what: &str| {
        let timeless = |r: &RelaxReport| {
            let mut r = r.clone();
            r.seconds = 0.0;
            if let Some(d) = r.dem.as_mut() {
                d.seconds = 0.0;
            }
            r
        };
        same(
            &(a.0.clone(), timeless(&a.1)),
            &(b.0.clone(), timeless(&b.1)),
        );
        let bits = |t: &[[f64; 2]]| t.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert!(bits(&a.2) == bits(&b.2), "{what}: per-disk dissipation");
    };
    let whole = go(None);
    let tail = whole.1.fire.as_ref().unwrap().steps;
    assert!(
        tail > 3000,
        "a FIRE tail of {tail} steps takes too few snapshots"
    );
    let mut rec = HandoffRecorder::default();
    let snapped = go(Some(&mut rec));
    check(&whole, &snapped, "snapshotted");
    assert!(!rec.dem.is_empty(), "the damped part took no snapshot");
    assert_eq!(
        rec.fire.len() as u64,
        (tail - 1) / 1000,
        "one FIRE snapshot per 1000 steps of the tail"
    );
    // every FIRE snapshot of the tail goes with the damped part's end state
    let end = rec.dem.last().unwrap();
    assert_eq!(end.step, whole.1.dem.unwrap().steps);
    assert!(
        rec.fire
            .iter()
            .all(|(d, _)| d.as_ref().map(|d| d.step) == Some(end.step))
    );

    for k in [0, rec.fire.len() / 2, rec.fire.len() - 1] {
        // with the damped end state: the dynamics are not redone
        let (d, f) = rec.fire[k].clone();
        let mut again = HandoffRecorder {
            resume: (d, Some(f.clone())),
            ..HandoffRecorder::default()
        };
        let resumed = go(Some(&mut again));
        check(&whole, &resumed, &format!("resumed from FIRE snapshot {k}"));
        let after: Vec<FireSnapshot> = rec.fire[k + 1..].iter().map(|p| p.1.clone()).collect();
        let again_fire: Vec<FireSnapshot> = again.fire.iter().map(|p| p.1.clone()).collect();
        assert!(
            timeless(&again_fire) == timeless(&after),
            "the tail's snapshots after a resume from {k} differ"
        );
        // without it (a damped part too short to be snapshotted): the dynamics rerun
        let mut bare = HandoffRecorder {
            resume: (None, Some(f)),
            ..HandoffRecorder::default()
        };
        let rerun = go(Some(&mut bare));
        check(&whole, &rerun, &format!("rerun, then FIRE snapshot {k}"));
    }
}

/// A preparation store whose interval (10⁶ s) no single relaxation reaches, but whose
/// last snapshot was longer ago than that: the clock is the store's, not the
/// relaxation's.
#[derive(Default)]
struct OverdueRecorder {
    kept: Vec<amorph_packing::PackSnapshot>,
}

impl amorph_packing::PackStore for OverdueRecorder {
    fn take(&mut self) -> Option<amorph_packing::PackSnapshot> {
        None
    }
    fn save(&mut self, s: &amorph_packing::PackSnapshot) -> Result<(), String> {
        self.kept.push(s.clone());
        Ok(())
    }
    fn every_secs(&self) -> f64 {
        1e6
    }
    fn since_save_secs(&self) -> f64 {
        2e6
    }
}

/// A stepwise compression is many relaxations, each shorter than the snapshot interval
/// (at N = 80,000 about 95 damped steps of 1–3 minutes against 5 minutes): the interval
/// runs from the preparation's last snapshot, so one that is due is taken in whichever
/// relaxation is under way. (When each relaxation started its own interval, a damped
/// compression of hours kept no snapshot at all, and a kill lost all of it.) The
/// snapshots change no bit of the packing.
#[test]
fn a_snapshot_that_is_due_is_taken_in_the_relaxation_under_way_however_short() {
    let p = damped_compression();
    let whole = pack(&p, &mut |_| {}).unwrap();
    let mut rec = OverdueRecorder::default();
    let snapped = amorph_packing::pack_resumable(&p, Some(&mut rec), &mut |_| {}).unwrap();
    assert!(bits(&snapped.config) == bits(&whole.config));
    let steps: std::collections::BTreeSet<&str> = rec
        .kept
        .iter()
        .map(|s| s.stage.as_str())
        .filter(|s| s.starts_with("compress "))
        .collect();
    assert!(
        steps.len() >= 3,
        "a snapshot due in every relaxation, but only these compression steps kept one: {steps:?}"
    );
}
