//! The ensemble on a real Slurm cluster: a tiny study (N = 300, one pressure, one
//! inflation, two seeds) is run locally (`ensemble run --jobs 2`, two threads per member)
//! and as a job array (`sbatch --wait`, one CPU and thread per task) on the one-node
//! cluster of `scripts/slurm-local.sh`, which the test brings up and always takes down.
//! Both must give the same bytes: every member's results.json, and summary.json.
//!
//! Without `sbatch` on PATH, or when the cluster cannot come up (not root, ports taken),
//! the test prints SKIPPED and passes, unless AMORPH_REQUIRE_SLURM=1 (set by .ci/run, which
//! installs slurm-wlm and munge) makes that a failure.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Instant;

const SPEC: &str = "name = \"slurm-test\"\nn = 300\npressures = [20.0]\ninflations = [0.1]\nseeds = { start = 1, count = 2 }\n";

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn amorph(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_amorph"))
        .args(args)
        .output()
        .unwrap()
}

fn ok(args: &[&str]) -> String {
    let o = amorph(args);
    assert!(o.status.success(), "amorph {args:?} failed:\n{}", text(&o));
    text(&o)
}

fn on_path(cmd: &str) -> bool {
    std::env::var_os("PATH")
        .is_some_and(|p| std::env::split_paths(&p).any(|d| d.join(cmd).is_file()))
}

fn skip(why: &str) {
    if std::env::var("AMORPH_REQUIRE_SLURM").is_ok_and(|v| v == "1") {
        panic!("AMORPH_REQUIRE_SLURM=1, but the Slurm test cannot run: {why}");
    }
    eprintln!("SKIPPED ensemble_on_slurm_equals_the_local_run: {why}");
}

/// The cluster of scripts/slurm-local.sh, taken down when dropped (also on a panic).
struct Cluster {
    script: PathBuf,
    state: PathBuf,
    conf: PathBuf,
}

impl Cluster {
    fn up(state: &Path) -> Result<Cluster, String> {
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts/slurm-local.sh");
        let c = Cluster {
            script,
            state: state.to_path_buf(),
            conf: state.join("slurm.conf"),
        };
        let o = c.script("up");
        if !o.status.success() {
            // a half-started cluster is stopped by Drop
            return Err(format!("scripts/slurm-local.sh up failed:\n{}", text(&o)));
        }
        Ok(c)
    }

    fn script(&self, what: &str) -> Output {
        Command::new("bash")
            .arg(&self.script)
            .arg(what)
            .env("AMORPH_SLURM_DIR", &self.state)
            .output()
            .unwrap()
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let o = self.script("down");
        eprintln!("scripts/slurm-local.sh down:\n{}", text(&o));
        // the state (config, key, daemons' logs) is kept only where something went wrong
        if o.status.success() && !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.state);
        } else {
            eprintln!(
                "the cluster's state and logs are in {}",
                self.state.display()
            );
        }
    }
}

#[test]
fn ensemble_on_slurm_equals_the_local_run() {
    if !on_path("sbatch") {
        return skip("`sbatch` is not on PATH (apt-get install slurm-wlm munge)");
    }
    // a short state path: munge's socket path must fit in a sockaddr_un
    let state = std::env::temp_dir().join(format!("amorph-slurm-test-{}", std::process::id()));
    let cluster = match Cluster::up(&state) {
        Ok(c) => c,
        Err(e) => return skip(&e),
    };
    let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join("amorph-cli-slurm");
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    let spec = root.join("study.toml");
    std::fs::write(&spec, SPEC).unwrap();
    let (local, slurm) = (root.join("local"), root.join("slurm"));
    for d in [&local, &slurm] {
        ok(&[
            "ensemble",
            "plan",
            spec.to_str().unwrap(),
            "--out",
            d.to_str().unwrap(),
        ]);
    }

    let t0 = Instant::now();
    let o = Command::new(env!("CARGO_BIN_EXE_amorph"))
        .args(["ensemble", "run", local.to_str().unwrap(), "--jobs", "2"])
        .env("RAYON_NUM_THREADS", "2")
        .output()
        .unwrap();
    assert!(o.status.success(), "local run failed:\n{}", text(&o));
    let t_local = t0.elapsed().as_secs_f64();

    let line = ok(&[
        "ensemble",
        "slurm",
        slurm.to_str().unwrap(),
        "--cpus-per-task",
        "1",
        "--time",
        "10:00",
    ]);
    let script = line
        .lines()
        .find_map(|l| l.strip_prefix("sbatch "))
        .expect("the slurm command prints the sbatch line")
        .to_string();
    let t0 = Instant::now();
    let o = Command::new("sbatch")
        .args(["--wait", &script])
        .env("SLURM_CONF", &cluster.conf)
        .output()
        .unwrap();
    let t_slurm = t0.elapsed().as_secs_f64();
    let logs: String = std::fs::read_dir(slurm.join("logs"))
        .map(|r| {
            r.flatten()
                .map(|e| {
                    format!(
                        "--- {}\n{}",
                        e.path().display(),
                        std::fs::read_to_string(e.path()).unwrap_or_default()
                    )
                })
                .collect()
        })
        .unwrap_or_default();
    assert!(
        o.status.success(),
        "sbatch --wait failed:\n{}\ntask logs:\n{logs}",
        text(&o)
    );
    let st = ok(&["ensemble", "status", slurm.to_str().unwrap()]);
    assert!(st.contains("2 done"), "{st}\n{logs}");

    // the same bytes, member by member
    let names: Vec<String> = std::fs::read_dir(local.join("runs"))
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names.len(), 2);
    for n in &names {
        let a = std::fs::read(local.join("runs").join(n).join("results.json")).unwrap();
        let b = std::fs::read(slurm.join("runs").join(n).join("results.json")).unwrap();
        assert!(
            a == b,
            "member {n}: results.json differs between the local and the Slurm run"
        );
    }
    for d in [&local, &slurm] {
        ok(&["ensemble", "gather", d.to_str().unwrap()]);
    }
    let a = std::fs::read(local.join("summary.json")).unwrap();
    let b = std::fs::read(slurm.join("summary.json")).unwrap();
    assert!(
        a == b,
        "summary.json differs between the local and the Slurm run"
    );
    eprintln!(
        "Slurm test: 2 members (N = 300, P = 20, ε = 0.1, seeds 1, 2): local run {t_local:.1} s (2 jobs × 2 threads), sbatch --wait {t_slurm:.1} s (2 tasks × 1 CPU); results.json of both members and summary.json identical"
    );
    drop(cluster);
}
