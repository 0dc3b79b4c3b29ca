//! Issue 12 §6, two hosts: the lockstep fly graph split over two network
//! namespaces joined by a veth pair (10.77.0.1/24 and 10.77.0.2/24, no other
//! address, removed on drop, also when a test fails). `fly_plant`,
//! `behaviour`, `flight_control` and the `haltere fly --graph` collector run
//! in the first, `haltere_sensing` and `rate_decoding` in the second
//! (`ip netns exec`), so every afferent, Imu and progress message crosses the
//! pair. The trajectory must be the one of the same flight on one host, bit
//! for bit.
//!
//! * with multicast routed over the pair, discovery needs nothing more;
//! * with multicast off on the pair (no multicast route, `multicast off` on
//!   both ends), the graph does not form without static peers (plant exit 3
//!   naming `/fly/wrench`), and does with `ROS_STATIC_PEERS` set on one side.
//!
//! Needs root (`ip netns add`); fails, never skips, without it. Domains
//! 140-144 belong to this file.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use haltere_system_tests::{haltere_with_fly_nodes, profile_dir};

const SPLIT: [&str; 2] = ["haltere_sensing", "rate_decoding"];
const STAY: [&str; 3] = ["fly_plant", "behaviour", "flight_control"];

fn ip(args: &[&str]) -> Result<(), String> {
    let o = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("ip {}: {e}", args.join(" ")))?;
    if o.status.success() {
        Ok(())
    } else {
        Err(format!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&o.stderr).trim()
        ))
    }
}

/// Two namespaces `hx_a<pid><tag>` and `hx_b<pid><tag>` joined by a veth
/// pair; deleted (with the pair) on drop.
struct NetnsPair {
    a: String,
    b: String,
    dev_a: String,
    dev_b: String,
}

impl NetnsPair {
    fn new(tag: &str, multicast: bool) -> NetnsPair {
        let pid = std::process::id();
        let pair = NetnsPair {
            a: format!("hx_a{pid}{tag}"),
            b: format!("hx_b{pid}{tag}"),
            dev_a: format!("hxa{pid}{tag}"),
            dev_b: format!("hxb{pid}{tag}"),
        };
        // The guard exists before the first `ip`, so a half-built pair is
        // removed too.
        let setup = || -> Result<(), String> {
            ip(&["netns", "add", &pair.a])?;
            ip(&["netns", "add", &pair.b])?;
            ip(&[
                "link",
                "add",
                &pair.dev_a,
                "type",
                "veth",
                "peer",
                "name",
                &pair.dev_b,
            ])?;
            for (ns, dev, addr) in [
                (&pair.a, &pair.dev_a, "10.77.0.1/24"),
                (&pair.b, &pair.dev_b, "10.77.0.2/24"),
            ] {
                ip(&["link", "set", dev, "netns", ns])?;
                ip(&["-n", ns, "addr", "add", addr, "dev", dev])?;
                ip(&["-n", ns, "link", "set", "lo", "up"])?;
                if multicast {
                    ip(&["-n", ns, "link", "set", dev, "up"])?;
                    ip(&["-n", ns, "route", "add", "224.0.0.0/4", "dev", dev])?;
                } else {
                    ip(&["-n", ns, "link", "set", dev, "multicast", "off"])?;
                    ip(&["-n", ns, "link", "set", dev, "up"])?;
                }
            }
            Ok(())
        };
        if let Err(e) = setup() {
            drop(pair);
            panic!("cannot build the two namespaces (this test needs root and `ip`): {e}");
        }
        pair
    }
}

impl Drop for NetnsPair {
    fn drop(&mut self) {
        for ns in [&self.a, &self.b] {
            let _ = ip(&["netns", "del", ns]);
        }
        // Deleting a namespace deletes the veth end in it, and with it the
        // pair; a pair never moved is removed here.
        let _ = ip(&["link", "del", &self.dev_a]);
    }
}

/// The network namespace (`net:[inode]`) of `ns`, or of this process.
fn netns_id(ns: Option<&str>) -> String {
    let o = match ns {
        Some(ns) => Command::new("ip")
            .args(["netns", "exec", ns, "readlink", "/proc/self/ns/net"])
            .output(),
        None => Command::new("readlink").arg("/proc/self/ns/net").output(),
    }
    .unwrap();
    String::from_utf8_lossy(&o.stdout).trim().to_owned()
}

/// A folder with `haltere` (hard-linked or copied, so that it looks for the
/// nodes beside itself), links to the three nodes that stay, and, for the two
/// gyro nodes, scripts that record their namespace in `<name>.netns` and
/// `exec` them in namespace `b` with `env` added.
fn split_bin_dir(tag: &str, b: &str, env_b: &[(&str, &str)]) -> PathBuf {
    let haltere = haltere_with_fly_nodes();
    let real = haltere.parent().unwrap().to_path_buf();
    let dir = profile_dir().join(format!("two_hosts_{}{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    if std::fs::hard_link(&haltere, dir.join("haltere")).is_err() {
        std::fs::copy(&haltere, dir.join("haltere")).unwrap();
    }
    for n in STAY {
        std::os::unix::fs::symlink(real.join(n), dir.join(n)).unwrap();
    }
    let exports: String = env_b
        .iter()
        .map(|(k, v)| format!("export {k}='{v}'\n"))
        .collect();
    for n in SPLIT {
        let script = format!(
            "#!/bin/sh\n{exports}exec ip netns exec {b} sh -c \
             'readlink /proc/self/ns/net > \"$1\"; shift; exec \"$0\" \"$@\"' {} {} \"$@\"\n",
            real.join(n).display(),
            dir.join(format!("{n}.netns")).display()
        );
        let p = dir.join(n);
        std::fs::write(&p, script).unwrap();
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    dir
}

fn text(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned() + &String::from_utf8_lossy(&o.stdout)
}

const FLIGHT: [&str; 6] = ["fly", "--graph", "--seed", "1", "--duration", "0.5"];

/// `haltere fly --graph` (the 0.5 s flight) from `haltere` in namespace `ns`
/// (or this one), with `env`.
fn fly(
    haltere: &Path,
    ns: Option<&str>,
    domain: u16,
    out: &Path,
    extra: &[&str],
    env: &[(&str, &str)],
) -> Output {
    let mut cmd = match ns {
        Some(ns) => {
            let mut c = Command::new("ip");
            c.args(["netns", "exec", ns]).arg(haltere);
            c
        }
        None => Command::new(haltere),
    };
    cmd.args(FLIGHT)
        .args(["--domain-id", &domain.to_string(), "--out"])
        .arg(out)
        .args(extra)
        .env_remove("ROS_STATIC_PEERS")
        .env_remove("ROS_AUTOMATIC_DISCOVERY_RANGE")
        .env_remove("ROS_LOCALHOST_ONLY")
        .envs(env.iter().copied())
        .stdin(Stdio::null());
    cmd.output().unwrap()
}

fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("haltere_two_hosts_{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// The same flight on one host, flown once per test binary.
fn one_host_trajectory() -> &'static str {
    static ONE: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    ONE.get_or_init(|| {
        let out = out_dir("one_host");
        let o = fly(&haltere_with_fly_nodes(), None, 140, &out, &[], &[]);
        assert!(o.status.success(), "one-host flight failed:\n{}", text(&o));
        std::fs::read_to_string(out.join("trajectory.csv")).unwrap()
    })
}

/// Runs the split flight and checks where each node ran and the trajectory.
fn split_flight(
    pair: &NetnsPair,
    tag: &str,
    domain: u16,
    env_a: &[(&str, &str)],
    env_b: &[(&str, &str)],
) {
    let dir = split_bin_dir(tag, &pair.b, env_b);
    let out = out_dir(tag);
    let t0 = std::time::Instant::now();
    let o = fly(
        &dir.join("haltere"),
        Some(&pair.a),
        domain,
        &out,
        &["--start-timeout-s", "20"],
        env_a,
    );
    let wall = t0.elapsed().as_secs_f64();
    assert!(o.status.success(), "split flight failed:\n{}", text(&o));
    let (a, b, here) = (
        netns_id(Some(&pair.a)),
        netns_id(Some(&pair.b)),
        netns_id(None),
    );
    assert_ne!(a, b);
    assert_ne!(b, here);
    for n in SPLIT {
        let ran_in = std::fs::read_to_string(dir.join(format!("{n}.netns")))
            .unwrap_or_else(|e| panic!("{n} did not record its namespace: {e}"));
        assert_eq!(ran_in.trim(), b, "{n} ran outside the second namespace");
    }
    let got = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    assert!(
        got == one_host_trajectory(),
        "the split flight's trajectory.csv differs from the one-host flight's"
    );
    eprintln!(
        "{tag}: split over the veth pair, trajectory bit-identical to one host ({wall:.2} s)"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_lockstep_flight_split_over_two_namespaces_equals_one_host() {
    let pair = NetnsPair::new("m", true);
    split_flight(&pair, "m", 141, &[], &[]);
}

#[test]
fn without_multicast_static_peers_make_the_graph() {
    let pair = NetnsPair::new("s", false);
    // Control: multicast does not cross, so without static peers the plant
    // never gets its first wrench.
    let dir = split_bin_dir("s0", &pair.b, &[]);
    let o = fly(
        &dir.join("haltere"),
        Some(&pair.a),
        142,
        &out_dir("s0"),
        &["--start-timeout-s", "3"],
        &[],
    );
    let t = text(&o);
    assert!(
        !o.status.success() && t.contains("exit code 3") && t.contains("/fly/wrench"),
        "without multicast or static peers the graph formed anyway (or failed otherwise):\n{t}"
    );
    let _ = std::fs::remove_dir_all(&dir);
    // ROS_STATIC_PEERS on the first namespace's side only: the second side
    // learns our locators from our announcement and answers.
    split_flight(&pair, "s", 143, &[("ROS_STATIC_PEERS", "10.77.0.2")], &[]);
}

#[test]
fn a_malformed_static_peer_is_named() {
    let o = fly(
        &haltere_with_fly_nodes(),
        None,
        144,
        &out_dir("bad"),
        &[],
        &[("ROS_STATIC_PEERS", "10.77.0.2;10.77.0.300")],
    );
    let t = text(&o);
    assert!(
        !o.status.success() && t.contains("ROS_STATIC_PEERS") && t.contains("10.77.0.300"),
        "{t}"
    );
}
