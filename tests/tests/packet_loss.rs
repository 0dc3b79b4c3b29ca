//! Issue 12 §3, packet loss. Every node process drops 10 % of the UDP
//! datagrams it receives, through the vendored RustDDS's test-only receive
//! hook (`HALTERE_TEST_RX_LOSS=0.1`, seeded by `HALTERE_TEST_RX_LOSS_SEED`;
//! `vendor/rustdds/HALTERE.md`). So each hop between two nodes, and each
//! ACKNACK and Heartbeat back, is lost with probability 0.1, discovery
//! included.
//!
//! * Lockstep (reliable on every loop topic): a 0.5 s flight gives the
//!   loss-free run's `trajectory.csv` and `summary.json` byte for byte.
//! * Free-run (sensor-data QoS, best-effort readers): the fly still reaches
//!   the target of a short scenario, for two loss seeds.
//! * The gyro at 1 kHz rclpy input, free-run with `reliable_afferents` and
//!   `include_deflection` (about 11 fragments per message): rate_decoding
//!   decodes at least 98 % of the stroke cycles haltere_sensing publishes
//!   (domain 153).
//! * The gyro: stroke cycles lost with best-effort afferents, with and
//!   without `include_deflection`, and with reliable ones (`#[ignore]`: a
//!   measurement, `cargo test -p haltere_system_tests --test packet_loss --
//!   --ignored --nocapture`).
//!
//! The 10 s lockstep benchmark is `scripts/bench_packet_loss.sh`.
//! Domains 145-149 and 153 belong to this file.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use haltere_system_tests::{haltere_with_fly_nodes, python, repo_root, Graph};
use serde_json::Value;

const LOSS: &str = "0.1";

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("haltere_packet_loss_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn text(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned() + &String::from_utf8_lossy(&o.stdout)
}

fn read_json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// `haltere fly --graph --seed 1 --duration 0.5` on `domain`, `loss` (None:
/// the hook off); returns the output folder and the flight's wall time, s.
fn lockstep(domain: u16, loss: Option<&str>, name: &str) -> (PathBuf, f64) {
    let out = tmp(name);
    let mut cmd = Command::new(haltere_with_fly_nodes());
    cmd.args(["fly", "--graph", "--seed", "1", "--duration", "0.5"])
        .args(["--domain-id", &domain.to_string(), "--out"])
        .arg(&out)
        .env_remove("HALTERE_TEST_RX_LOSS")
        .stdin(Stdio::null());
    if let Some(p) = loss {
        cmd.env("HALTERE_TEST_RX_LOSS", p)
            .env("HALTERE_TEST_RX_LOSS_SEED", "7");
    }
    let o = cmd.output().unwrap();
    assert!(o.status.success(), "{name} failed:\n{}", text(&o));
    let t = read_json(&out.join("graph/timing.json"));
    (out, t["wall_flight_s"].as_f64().unwrap())
}

#[test]
fn lockstep_at_10_percent_loss_flies_the_loss_free_trajectory() {
    let (clean, wall_clean) = lockstep(145, None, "lockstep_clean");
    let (lossy, wall_lossy) = lockstep(146, Some(LOSS), "lockstep_lossy");
    // The hook was on in every node (each says so once on stderr).
    let log = std::fs::read_to_string(lossy.join("graph/nodes.log")).unwrap();
    for node in [
        "fly_plant",
        "haltere_sensing",
        "rate_decoding",
        "behaviour",
        "flight_control",
    ] {
        assert!(
            log.lines()
                .any(|l| l.starts_with(&format!("[{node}]"))
                    && l.contains("TEST-ONLY receive loss 0.1")),
            "{node} did not run with the receive loss"
        );
    }
    for f in ["trajectory.csv", "summary.json"] {
        let (a, b) = (
            std::fs::read(clean.join(f)).unwrap(),
            std::fs::read(lossy.join(f)).unwrap(),
        );
        assert!(a == b, "{f} at 10 % loss differs from the loss-free run's");
    }
    eprintln!(
        "lockstep 0.5 s: loss-free {wall_clean:.2} s, 10 % loss {wall_lossy:.2} s wall \
         ({:.1}x), trajectory and summary bit-identical",
        wall_lossy / wall_clean
    );
}

/// `haltere launch launch_configs/fly.yaml` (free-run) on a scenario whose
/// target lies on the path (reached at about 1 s loss-free), at 10 % loss,
/// with 5 s to reach it instead of the file's 2 s: the plant's clock starts
/// before the lossy discovery has joined every node (a take-off at 0.96 s
/// was seen on a busy machine), which is start-up, not the loop.
struct Launch {
    child: Option<Child>,
    log: PathBuf,
}

impl Launch {
    fn start(domain: u16, seed: &str) -> Launch {
        let log = tmp(&format!("free_run_{seed}.log"));
        let out = std::fs::File::create(&log).unwrap();
        let file = repo_root().join("tests/data/arena2_target_on_path.yaml");
        let text = std::fs::read_to_string(&file).unwrap();
        assert!(text.contains("duration_s: 2.0"), "{}", file.display());
        let scenario = tmp(&format!("arena2_target_on_path_5s_{seed}.yaml"));
        std::fs::write(
            &scenario,
            text.replace("duration_s: 2.0", "duration_s: 5.0"),
        )
        .unwrap();
        let child = Command::new(haltere_with_fly_nodes())
            .arg("launch")
            .arg(repo_root().join("launch_configs/fly.yaml"))
            .args(["--domain-id", &domain.to_string(), "--scenario"])
            .arg(&scenario)
            .env("HALTERE_TEST_RX_LOSS", LOSS)
            .env("HALTERE_TEST_RX_LOSS_SEED", seed)
            .stdin(Stdio::null())
            .stdout(out.try_clone().unwrap())
            .stderr(out)
            .spawn()
            .expect("start haltere launch");
        Launch {
            child: Some(child),
            log,
        }
    }

    fn text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// The plant's "flight ended …" line, polled until `deadline`.
    fn wait_for_end(&mut self, within: Duration) -> Option<String> {
        let deadline = Instant::now() + within;
        while Instant::now() < deadline {
            if let Some(l) = self.text().lines().find(|l| l.contains("flight ended at")) {
                return Some(l.to_owned());
            }
            if self.child.as_mut().unwrap().try_wait().unwrap().is_some() {
                return None;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        None
    }
}

impl Drop for Launch {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            unsafe {
                libc::kill(c.id() as i32, libc::SIGINT);
            }
            let deadline = Instant::now() + Duration::from_secs(10);
            while c.try_wait().unwrap().is_none() {
                if Instant::now() > deadline {
                    let _ = c.kill();
                    break;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            let _ = c.wait();
        }
    }
}

#[test]
fn free_run_at_10_percent_loss_still_reaches_the_target() {
    for (domain, seed) in [(147, "1"), (148, "2")] {
        let mut launch = Launch::start(domain, seed);
        let end = launch.wait_for_end(Duration::from_secs(30));
        let log = launch.text();
        drop(launch);
        let end = end.unwrap_or_else(|| panic!("seed {seed}: the flight did not end:\n{log}"));
        assert!(
            log.contains("TEST-ONLY receive loss 0.1"),
            "the receive loss was not on:\n{log}"
        );
        assert!(
            end.contains("reached_target"),
            "seed {seed}: at 10 % loss the fly did not reach the target: {end}\n{log}"
        );
        eprintln!("free-run, 10 % loss, seed {seed}: {end}");
    }
}

/// How the gyro's afferents travel in [`gyro_cycles`].
#[derive(Clone, Copy, PartialEq)]
enum Afferents {
    /// Free-run, the default: a best-effort reader.
    BestEffort,
    /// Free-run with `reliable_afferents:=true` on rate_decoding.
    Reliable,
    /// Both nodes with `lockstep:=true` (the lockstep QoS) and the rclpy
    /// peer with matching QoS (`tests/py/reliable_feed.py`).
    Lockstep,
}

/// Stroke cycles of one gyro run: published by haltere_sensing, decoded
/// (one `/haltere/imu` each) by rate_decoding, received by rclpy.
#[derive(Debug, Clone, Copy)]
struct Cycles {
    published: usize,
    decoded: usize,
    received: usize,
}

/// The number after `before` in the line of `log` that has `before`, and
/// ends where `after` starts.
fn count_in(log: &str, before: &str, after: &str) -> usize {
    log.lines()
        .find_map(|l| {
            let rest = &l[l.find(before)? + before.len()..];
            rest[..rest.find(after)?].trim().parse().ok()
        })
        .unwrap_or_else(|| panic!("no \"{before} N{after}\" in:\n{log}"))
}

/// The gyro graph fed 2.3 s of 1 kHz rclpy Imu, with `sensing` extra
/// arguments and the receive loss `loss` in both nodes; the counts come from
/// the nodes' shutdown lines and the rclpy peer.
fn gyro_cycles(domain: u16, sensing: &[&str], loss: Option<&str>, mode: Afferents) -> Cycles {
    let env: Vec<(&str, &str)> = match loss {
        Some(p) => vec![("HALTERE_TEST_RX_LOSS", p)],
        None => vec![],
    };
    let (sensing_mode, decoding): (&[&str], &[&str]) = match mode {
        Afferents::BestEffort => (&[], &[]),
        Afferents::Reliable => (&[], &["-p", "reliable_afferents:=true"]),
        Afferents::Lockstep => (&["-p", "lockstep:=true"], &["-p", "lockstep:=true"]),
    };
    let sensing = [sensing, sensing_mode].concat();
    let name = format!(
        "gyro_{domain}_{}_{}_{}",
        loss.unwrap_or("0"),
        mode as u8,
        sensing.len()
    );
    let logs = tmp(&name);
    let mut graph = Graph::start_logged_in_env(domain, &sensing, decoding, &logs, &env);
    let out = tmp(&format!("{name}.json"));
    let status = python(
        90,
        if mode == Afferents::Lockstep {
            "reliable_feed.py"
        } else {
            "gyro_peer.py"
        },
        &["feed", out.to_str().unwrap(), "1000", "0.3", "2.0"],
        domain,
    )
    .env_remove("HALTERE_TEST_RX_LOSS")
    .status()
    .unwrap();
    graph.stop();
    assert!(status.success(), "the rclpy peer failed: {status}");
    let log = |node: &str| std::fs::read_to_string(logs.join(format!("{node}.log"))).unwrap();
    // The receive-loss hook announces itself once per process: on in both
    // nodes when asked for, off otherwise.
    for node in ["haltere_sensing", "rate_decoding"] {
        let on = log(node).contains("TEST-ONLY receive loss");
        assert_eq!(on, loss.is_some(), "{node}: loss {loss:?}:\n{}", log(node));
        if let Some(p) = loss {
            assert!(
                log(node).contains(&format!("TEST-ONLY receive loss {p} ")),
                "{node}: {}",
                log(node)
            );
        }
    }
    Cycles {
        published: count_in(
            &log("haltere_sensing"),
            "rejected), ",
            " stroke cycles published",
        ),
        decoded: count_in(
            &log("rate_decoding"),
            "shutting down after ",
            " Imu messages",
        ),
        received: read_json(&out)["received"].as_array().unwrap().len(),
    }
}

/// `reliable_afferents` repairs what the fragments of a deflection-carrying
/// message lose (best-effort loses about 70 % of the cycles here): of the
/// cycles haltere_sensing publishes, rate_decoding decodes at least 98 %
/// (the last may still be open at the end). The rclpy peer's count is
/// printed, not asserted: its Python reader can fall behind on a busy
/// machine, which is not this hop.
#[test]
fn reliable_afferents_keep_the_gyro_cycles_at_10_percent_loss() {
    let deflection: &[&str] = &["-p", "include_deflection:=true"];
    let c = gyro_cycles(153, deflection, Some(LOSS), Afferents::Reliable);
    eprintln!("reliable afferents, include_deflection, 10 % loss: {c:?}");
    assert!(c.published > 300, "{c:?}");
    assert!(
        c.decoded as f64 >= 0.98 * c.published as f64,
        "{c:?}: reliable afferents lost more than 2 % of the stroke cycles"
    );
}

#[test]
#[ignore = "a measurement (about 60 s): see the file's doc comment"]
fn gyro_stroke_cycles_lost_at_10_percent_loss() {
    let deflection: &[&str] = &["-p", "include_deflection:=true"];
    let mut rows = Vec::new();
    for (label, sensing, mode) in [
        (
            "best-effort afferents, without include_deflection",
            &[][..],
            Afferents::BestEffort,
        ),
        (
            "best-effort afferents, with include_deflection",
            deflection,
            Afferents::BestEffort,
        ),
        (
            "reliable_afferents, with include_deflection",
            deflection,
            Afferents::Reliable,
        ),
        (
            "reliable afferents (lockstep QoS), with include_deflection",
            deflection,
            Afferents::Lockstep,
        ),
    ] {
        let clean = gyro_cycles(149, sensing, None, mode);
        let lossy = gyro_cycles(149, sensing, Some(LOSS), mode);
        let lost = |c: Cycles| c.published.saturating_sub(c.decoded);
        rows.push(format!(
            "{label}: loss-free {} published, {} decoded, {} received by rclpy; \
             10 % loss {} published, {} decoded ({} lost, {:.0} %), {} received by rclpy",
            clean.published,
            clean.decoded,
            clean.received,
            lossy.published,
            lossy.decoded,
            lost(lossy),
            100.0 * lost(lossy) as f64 / lossy.published.max(1) as f64,
            lossy.received
        ));
        assert!(clean.decoded > 300, "{label}: only {clean:?} loss-free");
    }
    for r in &rows {
        eprintln!("{r}");
    }
}
