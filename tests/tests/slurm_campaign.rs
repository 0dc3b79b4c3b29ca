//! A sharded campaign on a real Slurm: a private one-node cluster
//! (`scripts/slurm/local_cluster.sh`: munged, slurmctld and slurmd as root)
//! runs the job array of `scripts/slurm/submit_campaign.sh` and its merge
//! job; the merged `campaign.json` must equal, byte for byte, the same
//! campaign run unsharded. A re-submitted array reuses the finished shards.
//! A tiny design study goes through `scripts/slurm/submit_design_study.sh`
//! on the same cluster, and its merged summary must equal the unsharded one.
//!
//! Needs root and Debian's slurm-wlm and munge (`scripts/setup_slurm.sh`,
//! which `scripts/test.sh` runs); without them the test fails, saying so.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use haltere_system_tests::{prebuilt, repo_root};

/// The campaign: 8 arenas, one mode (a few seconds of flying in all).
const CAMPAIGN: &[&str] = &["--arenas", "8", "--seed", "3", "--modes", "haltere"];
const SHARDS: usize = 4;
/// A three-point design study of two short flights per point.
const STUDY: &[&str] = &[
    "--arenas",
    "2",
    "--duration",
    "0.3",
    "--ratios",
    "2",
    "--dampings",
    "1",
    "--sensilla",
    "55,110,220",
    "--field-range-mrad",
    "12.5",
    "--beats",
    "150",
];

fn script(name: &str) -> PathBuf {
    repo_root().join("scripts").join("slurm").join(name)
}

fn text(o: &Output) -> String {
    format!(
        "status {}\nstdout:\n{}\nstderr:\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// The cluster, stopped (by the pids it wrote) when dropped.
struct Cluster {
    dir: PathBuf,
    conf: PathBuf,
}

impl Cluster {
    fn start(dir: &Path) -> Cluster {
        for c in ["slurmctld", "slurmd", "munged", "sbatch"] {
            let found = Command::new("sh")
                .args(["-c", &format!("command -v {c}")])
                .output()
                .is_ok_and(|o| o.status.success());
            assert!(
                found,
                "Slurm is not installed ({c} not found): this test needs a real one-node Slurm.\n\
                 Install Debian's slurm-wlm and munge with:  scripts/setup_slurm.sh   (as root)"
            );
        }
        let o = Command::new(script("local_cluster.sh"))
            .arg("start")
            .arg(dir)
            .output()
            .expect("running scripts/slurm/local_cluster.sh");
        assert!(
            o.status.success(),
            "could not start the one-node Slurm cluster in {}:\n{}",
            dir.display(),
            text(&o)
        );
        Cluster {
            dir: dir.to_path_buf(),
            conf: dir.join("etc").join("slurm.conf"),
        }
    }

    fn pids(&self) -> Vec<u32> {
        std::fs::read_to_string(self.dir.join("pids"))
            .unwrap_or_default()
            .lines()
            .filter_map(|l| l.split_whitespace().nth(1)?.parse().ok())
            .collect()
    }

    fn command(&self, program: impl AsRef<std::ffi::OsStr>) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", &self.conf);
        c
    }

    /// Submits the campaign with `submit_campaign.sh`; the two job ids.
    fn submit(&self, haltere: &Path, out: &Path) -> (String, String) {
        self.submit_with("submit_campaign.sh", SHARDS, haltere, out, CAMPAIGN)
    }

    /// Submits `args` in `shards` tasks with the submit script `name`.
    fn submit_with(
        &self,
        name: &str,
        shards: usize,
        haltere: &Path,
        out: &Path,
        args: &[&str],
    ) -> (String, String) {
        let o = self
            .command(script(name))
            .arg(shards.to_string())
            .arg(out)
            .args(args)
            .env("HALTERE", haltere)
            .env("RAYON_NUM_THREADS", "1")
            .output()
            .unwrap();
        assert!(o.status.success(), "{name}:\n{}", text(&o));
        let ids = String::from_utf8_lossy(&o.stdout).trim().to_owned();
        let (a, m) = ids
            .split_once(' ')
            .unwrap_or_else(|| panic!("expected two job ids, got {ids:?}"));
        (a.to_owned(), m.to_owned())
    }

    fn state(&self, job: &str) -> String {
        let o = self
            .command("scontrol")
            .args(["show", "job", job])
            .output()
            .unwrap();
        let s = String::from_utf8_lossy(&o.stdout).into_owned();
        s.split_whitespace()
            .find_map(|w| w.strip_prefix("JobState="))
            .unwrap_or("UNKNOWN")
            .to_owned()
    }

    /// Waits until `job` completed; panics with its logs otherwise.
    fn wait(&self, job: &str, out: &Path, timeout: Duration) {
        let t0 = Instant::now();
        loop {
            let s = self.state(job);
            match s.as_str() {
                "COMPLETED" => return,
                "PENDING" | "RUNNING" | "CONFIGURING" | "COMPLETING" if t0.elapsed() < timeout => {
                    std::thread::sleep(Duration::from_millis(250))
                }
                _ => panic!(
                    "job {job} is {s} after {:.0} s\nqueue:\n{}\nlogs:\n{}",
                    t0.elapsed().as_secs_f64(),
                    text(&self.command("squeue").arg("-a").output().unwrap()),
                    logs(out)
                ),
            }
        }
    }

    fn stop(&self) {
        let pids = self.pids();
        let o = Command::new(script("local_cluster.sh"))
            .arg("stop")
            .arg(&self.dir)
            .output()
            .expect("running local_cluster.sh stop");
        assert!(o.status.success(), "local_cluster.sh stop:\n{}", text(&o));
        for p in pids {
            assert!(
                !Path::new(&format!("/proc/{p}")).exists()
                    || std::fs::read_to_string(format!("/proc/{p}/stat"))
                        .is_ok_and(|s| s.contains(") Z ")),
                "daemon {p} still runs after stop"
            );
        }
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        if !self.pids().is_empty() {
            let _ = Command::new(script("local_cluster.sh"))
                .arg("stop")
                .arg(&self.dir)
                .output();
        }
    }
}

fn logs(out: &Path) -> String {
    let mut s = String::new();
    if let Ok(rd) = std::fs::read_dir(out.join("logs")) {
        let mut files: Vec<_> = rd.flatten().map(|e| e.path()).collect();
        files.sort();
        for f in files {
            s += &format!(
                "--- {}\n{}\n",
                f.display(),
                std::fs::read_to_string(&f).unwrap_or_default()
            );
        }
    }
    s
}

/// A fresh directory under the system's temporary directory, removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new() -> TempDir {
        let p = std::env::temp_dir().join(format!("haltere-slurm-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).unwrap();
        TempDir(p)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

#[test]
fn a_four_task_slurm_array_merges_to_the_unsharded_campaign() {
    let haltere = prebuilt("haltere", "-p haltere_cli --bin haltere");
    let tmp = TempDir::new();
    let cluster = Cluster::start(&tmp.0.join("slurm"));

    // The same campaign on this machine, unsharded.
    let full = tmp.0.join("full").join("campaign.json");
    let o = Command::new(&haltere)
        .arg("campaign")
        .args(CAMPAIGN)
        .arg("--json")
        .arg(&full)
        .env("RAYON_NUM_THREADS", "2")
        .output()
        .unwrap();
    assert!(o.status.success(), "unsharded campaign:\n{}", text(&o));
    let expected = std::fs::read(&full).unwrap();

    let out = tmp.0.join("sharded");
    let (array, merge) = cluster.submit(&haltere, &out);
    cluster.wait(&merge, &out, Duration::from_secs(150));
    assert_eq!(cluster.state(&array), "COMPLETED");
    let shards: Vec<_> = std::fs::read_dir(out.join("shards"))
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(shards.len(), SHARDS, "{shards:?}");
    let merged = std::fs::read(out.join("campaign.json")).unwrap();
    assert!(
        merged == expected,
        "the merged campaign.json differs from the unsharded one\nlogs:\n{}",
        logs(&out)
    );
    let v: serde_json::Value = serde_json::from_slice(&merged).unwrap();
    assert_eq!(v["runs"].as_array().unwrap().len(), 8);

    // Re-submitted: every task finds its shard finished, the merge is the same.
    let _ = std::fs::remove_file(out.join("campaign.json"));
    let (array2, merge2) = cluster.submit(&haltere, &out);
    cluster.wait(&merge2, &out, Duration::from_secs(60));
    let reused: Vec<String> = (0..SHARDS)
        .map(|i| {
            std::fs::read_to_string(out.join("logs").join(format!("shard-{array2}_{i}.out")))
                .unwrap_or_default()
        })
        .collect();
    assert_eq!(reused.len(), SHARDS);
    for (i, log) in reused.iter().enumerate() {
        assert!(
            log.contains("already finished, reusing"),
            "task {i} of the re-submitted array flew again:\n{log}"
        );
    }
    assert_eq!(std::fs::read(out.join("campaign.json")).unwrap(), expected);

    // A design study in two shards and its merge (`--summarize`) job.
    let whole = tmp.0.join("study-whole");
    let o = Command::new(&haltere)
        .arg("design-study")
        .args(STUDY)
        .arg("--out")
        .arg(&whole)
        .output()
        .unwrap();
    assert!(o.status.success(), "unsharded design study:\n{}", text(&o));
    let study = tmp.0.join("study-sharded");
    let (array3, merge3) =
        cluster.submit_with("submit_design_study.sh", 2, &haltere, &study, STUDY);
    cluster.wait(&merge3, &study, Duration::from_secs(120));
    assert_eq!(cluster.state(&array3), "COMPLETED");
    for i in 0..2 {
        let log =
            std::fs::read_to_string(study.join("logs").join(format!("shard-{array3}_{i}.out")))
                .unwrap_or_default();
        assert!(
            log.contains(&format!("shard {i}/2: points")),
            "task {i}:\n{log}"
        );
    }
    for f in ["design_study.json", "design_study.csv"] {
        let (a, b) = (
            std::fs::read(whole.join(f)).unwrap(),
            std::fs::read(study.join(f)).unwrap(),
        );
        assert!(
            a == b,
            "the merged {f} differs from the unsharded one\nlogs:\n{}",
            logs(&study)
        );
    }
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(study.join("design_study.json")).unwrap()).unwrap();
    assert_eq!(v["points"].as_u64(), Some(3));
    assert_eq!(v["flights"].as_u64(), Some(6));
    cluster.stop();
}
