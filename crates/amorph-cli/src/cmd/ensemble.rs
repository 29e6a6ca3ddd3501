//! `amorph ensemble`: studies of many cycle runs (plan, run, status, slurm, gather).

use std::ops::ControlFlow;
use std::path::PathBuf;

use amorph_cycle::CycleEvent;
use amorph_ensemble::{
    Ensemble, LocalEvent, LocalOptions, MemberRun, MemberState, Planned, SlurmOptions,
};
use anyhow::Context;

use super::common::ProgressSink;

/// Arguments of `amorph ensemble`.
#[derive(clap::Args, Debug)]
pub struct EnsembleArgs {
    #[command(subcommand)]
    command: EnsembleCommand,
}

#[derive(clap::Subcommand, Debug)]
enum EnsembleCommand {
    /// Plan a study: write its member list (members.json) and spec into DIR.
    Plan(PlanArgs),
    /// Run the members that are not done, J at a time (or one member in this process).
    Run(RunArgs),
    /// Show which members are done, running, failed (with the error) or missing.
    Status(StatusArgs),
    /// Write DIR/slurm.sbatch, a job array with one member per task, and print the sbatch line.
    Slurm(SlurmArgs),
    /// Pool the members over seeds into DIR/summary.json, summary.csv and summary.md, and
    /// draw them in DIR/summary.svg and summary.png (each quantity against the swept one).
    Gather(GatherArgs),
}

#[derive(clap::Args, Debug)]
struct PlanArgs {
    /// The study spec (TOML; see README, "Ensembles").
    #[arg(value_name = "SPEC.toml")]
    spec: PathBuf,
    /// The ensemble directory (new or empty, or one planned with the same spec).
    #[arg(long, short, value_name = "DIR")]
    out: PathBuf,
}

#[derive(clap::Args, Debug)]
struct RunArgs {
    /// The ensemble directory.
    #[arg(value_name = "DIR")]
    dir: PathBuf,
    /// Members at a time, each in its own process [default: 1].
    #[arg(long, short, value_name = "J", value_parser = super::common::at_least_one, allow_negative_numbers = true)]
    jobs: Option<usize>,
    /// Run only member K, in this process (what each Slurm array task does).
    #[arg(long, value_name = "K", conflicts_with = "jobs")]
    member: Option<usize>,
    /// No progress output.
    #[arg(long, short)]
    quiet: bool,
}

#[derive(clap::Args, Debug)]
struct StatusArgs {
    /// The ensemble directory.
    #[arg(value_name = "DIR")]
    dir: PathBuf,
    /// List every member, done ones too.
    #[arg(long)]
    all: bool,
}

#[derive(clap::Args, Debug)]
struct SlurmArgs {
    /// The ensemble directory.
    #[arg(value_name = "DIR")]
    dir: PathBuf,
    /// Partition (default: the cluster's default).
    #[arg(long, value_name = "P")]
    partition: Option<String>,
    /// Time limit of each task (Slurm's format: MM, HH:MM:SS, D-HH:MM:SS, …).
    #[arg(long, value_name = "T")]
    time: Option<String>,
    /// CPUs (and threads) of each task [default: 1].
    #[arg(long, value_name = "C", value_parser = super::common::at_least_one, allow_negative_numbers = true)]
    cpus_per_task: Option<usize>,
    /// Memory of each task (e.g. 4G).
    #[arg(long, value_name = "M")]
    mem: Option<String>,
    /// The amorph executable the tasks run [default: this one]; it must be visible on the
    /// compute nodes.
    #[arg(long, value_name = "PATH")]
    exe: Option<PathBuf>,
}

#[derive(clap::Args, Debug)]
struct GatherArgs {
    /// The ensemble directory.
    #[arg(value_name = "DIR")]
    dir: PathBuf,
    /// Summarise the done members even if others are missing or failed (they are listed).
    #[arg(long)]
    partial: bool,
}

/// Run `amorph ensemble`.
pub fn run(args: &EnsembleArgs) -> anyhow::Result<()> {
    match &args.command {
        EnsembleCommand::Plan(a) => plan(a),
        EnsembleCommand::Run(a) => run_members(a),
        EnsembleCommand::Status(a) => status(a),
        EnsembleCommand::Slurm(a) => slurm(a),
        EnsembleCommand::Gather(a) => gather(a),
    }
}

fn plan(a: &PlanArgs) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(&a.spec)
        .with_context(|| format!("reading the study spec {}", a.spec.display()))?;
    let (e, how) = amorph_ensemble::plan(&text, &a.out)
        .with_context(|| format!("planning {} into {}", a.spec.display(), a.out.display()))?;
    let n = e.plan.members.len();
    match how {
        Planned::New => println!(
            "planned {:?}: {n} members in {} (members.json, spec.toml)",
            e.plan.name,
            a.out.display()
        ),
        Planned::Unchanged => println!(
            "{} holds this study already ({n} members); nothing written",
            a.out.display()
        ),
    }
    println!(
        "next: amorph ensemble run {0} --jobs J   (or: amorph ensemble slurm {0})",
        a.out.display()
    );
    Ok(())
}

fn run_members(a: &RunArgs) -> anyhow::Result<()> {
    let e = Ensemble::open(&a.dir)?;
    if let Some(k) = a.member {
        return run_one(&e, k, a.quiet);
    }
    let jobs = a.jobs.unwrap_or(1);
    // each child takes its share of the cores unless the user chose (results do not depend on it)
    let threads = if std::env::var_os("RAYON_NUM_THREADS").is_some() {
        None
    } else {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        Some((cores / jobs).max(1))
    };
    let opts = LocalOptions {
        jobs,
        exe: std::env::current_exe().context("finding the amorph executable")?,
        only: None,
        threads,
    };
    let quiet = a.quiet;
    let total = e.plan.members.len();
    let mut finished = 0;
    let report = amorph_ensemble::run_local(&e, &opts, &mut |ev| {
        if quiet {
            return;
        }
        match ev {
            LocalEvent::Plan {
                to_run,
                done,
                total,
            } => {
                finished = *done;
                if *to_run == 0 {
                    eprintln!("all {total} members are done; nothing to run");
                } else {
                    eprintln!(
                        "{to_run} of {total} members to run ({done} done already), {jobs} at a time; output in {}/logs/",
                        e.dir.display()
                    );
                }
            }
            LocalEvent::RunningElsewhere(m, pid, host) => eprintln!(
                "member {} {}: running in process {pid} on {host}; left to it",
                m.index, m.name
            ),
            LocalEvent::Started(m, resumed) => eprintln!(
                "member {} {}: {}",
                m.index,
                m.name,
                if *resumed {
                    "resuming from its checkpoints"
                } else {
                    "started"
                }
            ),
            LocalEvent::Finished(m, secs) => {
                finished += 1;
                eprintln!(
                    "[{finished}/{total} done] member {} {} in {secs:.1} s",
                    m.index, m.name
                );
            }
            LocalEvent::Failed(m, why) => {
                eprintln!("member {} {} FAILED: {why}", m.index, m.name)
            }
        }
    })?;
    if !report.failed.is_empty() {
        anyhow::bail!(
            "{} of {total} members failed (see `amorph ensemble status {}` and {}/logs/); rerunning runs them again",
            report.failed.len(),
            e.dir.display(),
            e.dir.display()
        );
    }
    if !quiet && report.ran > 0 {
        eprintln!(
            "{} members ran; next: amorph ensemble gather {}",
            report.ran,
            e.dir.display()
        );
    }
    Ok(())
}

fn run_one(e: &Ensemble, k: usize, quiet: bool) -> anyhow::Result<()> {
    let m = e.member(k)?;
    if !quiet {
        eprintln!("member {k} {}: {}", m.name, m.label());
    }
    let mut sink = ProgressSink::new(quiet);
    let outcome = amorph_ensemble::run_member(e, k, &mut |ev| {
        match ev {
            CycleEvent::Relax(p) => sink.update(p),
            CycleEvent::Stage(s) if !quiet => eprintln!("stage {s} ..."),
            CycleEvent::Resumed(s) if !quiet => eprintln!("stage {s}: taken from its checkpoint"),
            CycleEvent::Done(s, secs) if !quiet => eprintln!("stage {s} done in {secs:.1} s"),
            CycleEvent::Note(msg) => eprintln!("note: {msg}"),
            _ => {}
        }
        ControlFlow::Continue(())
    })?;
    sink.finish();
    if !quiet {
        match outcome {
            MemberRun::AlreadyDone => eprintln!("member {k} is done already; nothing to run"),
            MemberRun::Ran => eprintln!("member {k} done: {}/results.json", e.run_dir(m).display()),
        }
    }
    Ok(())
}

fn status(a: &StatusArgs) -> anyhow::Result<()> {
    let e = Ensemble::open(&a.dir)?;
    let states = amorph_ensemble::status(&e);
    let count = |w: &str| states.iter().filter(|(_, s)| s.word() == w).count();
    println!(
        "{}: {} members: {} done, {} running, {} failed, {} interrupted, {} missing",
        e.plan.name,
        states.len(),
        count("done"),
        count("running"),
        count("failed"),
        count("interrupted"),
        count("missing")
    );
    for (m, s) in &states {
        let detail = match s {
            MemberState::Done if !a.all => continue,
            MemberState::Done => String::new(),
            MemberState::Running { pid, host } => format!(" (process {pid} on {host})"),
            MemberState::Failed(err) => format!(": {err}"),
            MemberState::Interrupted { checkpoints } => {
                format!(" ({checkpoints} stage(s) checkpointed; a run resumes it)")
            }
            MemberState::Missing => String::new(),
        };
        println!("  {:>5} {:<11} {}{detail}", m.index, s.word(), m.name);
    }
    Ok(())
}

fn slurm(a: &SlurmArgs) -> anyhow::Result<()> {
    let e = Ensemble::open(&a.dir)?;
    let exe = match &a.exe {
        Some(p) => p.clone(),
        None => std::env::current_exe().context("finding the amorph executable")?,
    };
    let opts = SlurmOptions {
        partition: a.partition.clone(),
        time: a.time.clone(),
        cpus_per_task: a.cpus_per_task,
        mem: a.mem.clone(),
        exe,
    };
    let (path, warnings) = amorph_ensemble::write_sbatch(&e, &opts)?;
    for w in warnings {
        eprintln!("warning: {w}");
    }
    eprintln!(
        "wrote {} ({} array tasks, one member each); submit it with:",
        path.display(),
        e.plan.members.len()
    );
    println!("sbatch {}", path.display());
    Ok(())
}

fn gather(a: &GatherArgs) -> anyhow::Result<()> {
    let e = Ensemble::open(&a.dir)?;
    let s = amorph_ensemble::gather(&e, a.partial)?;
    amorph_ensemble::write_summary(&e, &s)?;
    print!("{}", amorph_ensemble::summary_md(&s));
    eprintln!(
        "wrote {0}/summary.json, {0}/summary.csv, {0}/summary.md and the figure {0}/summary.{{svg,png}}",
        e.dir.display()
    );
    Ok(())
}
