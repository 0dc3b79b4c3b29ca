//! `haltere design-study` as a scheduler's array task runs it: a fixed point
//! numbering, one tiny point at a time, resumable, the summary once the grid
//! is complete, and refusal of another study's points. `campaign --species`
//! flies a species preset.

mod common;
use common::{assert_ok, haltere, read_json, stderr};

use serde_json::Value;
use std::path::{Path, PathBuf};

fn repo_file(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(rel)
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 temp path")
}

#[test]
fn list_is_deterministic_and_complete() {
    let args = [
        "design-study",
        "--list",
        "--ratios",
        "1.5,2",
        "--dampings",
        "0.7,1",
        "--sensilla",
        "55,110,220",
        "--field-range-mrad",
        "12.5",
        "--beats",
        "150,200",
    ];
    let (a, b) = (haltere(&args), haltere(&args));
    assert_ok(&a, "list");
    assert_eq!(a.stdout, b.stdout);
    let v: Value = serde_json::from_slice(&a.stdout).unwrap();
    let points = v.as_array().unwrap();
    assert_eq!(points.len(), 2 * 2 * 3 * 2);
    for (k, p) in points.iter().enumerate() {
        assert_eq!(p["index"].as_u64(), Some(k as u64));
    }
    assert_eq!(points[0]["design"]["beat_hz"].as_f64(), Some(150.0));
    assert_eq!(points[23]["design"]["beat_hz"].as_f64(), Some(200.0));
    // A point outside the grid is refused.
    let mut outside: Vec<&str> = args.iter().copied().filter(|a| *a != "--list").collect();
    outside.extend(["--point", "24"]);
    let o = haltere(&outside);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--point"), "{}", stderr(&o));
}

#[test]
fn tiny_points_run_resume_and_summarize() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ds");
    let grid = [
        "design-study",
        "--arenas",
        "2",
        "--duration",
        "0.3",
        "--ratios",
        "2",
        "--dampings",
        "1",
        "--sensilla",
        "110",
        "--field-range-mrad",
        "12.5",
        "--beats",
        "150,200",
        "--out",
        s(&out),
    ];
    let run = |extra: &[&str]| haltere(&[&grid[..], extra].concat());
    let o = run(&["--point", "1"]);
    assert_ok(&o, "point 1");
    let p1 = read_json(&out.join("points/point_0001.json"));
    assert_eq!(p1["index"].as_u64(), Some(1));
    assert_eq!(p1["design"]["beat_hz"].as_f64(), Some(200.0));
    assert!(p1["error"].is_null(), "{}", p1["error"]);
    let runs = p1["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 2);
    for r in runs {
        assert_eq!(r["feedback"].as_str(), Some("haltere"));
    }
    assert_eq!(p1["stats"]["runs"].as_u64(), Some(2));
    // Not complete yet: no summary, and --summarize names what is missing.
    assert!(!out.join("design_study.json").exists());
    let o = run(&["--summarize"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("missing: [0]"), "{}", stderr(&o));
    // --partial summarizes what is there and lists the rest.
    assert_ok(&run(&["--summarize", "--partial"]), "partial");
    let partial = read_json(&out.join("design_study.json"));
    assert_eq!(partial["points"].as_u64(), Some(1));
    assert_eq!(partial["missing"], serde_json::json!([0]));
    assert_eq!(partial["best"]["index"].as_u64(), Some(1));
    // The other point completes the grid and writes the summary.
    assert_ok(&run(&["--point", "0"]), "point 0");
    let summary = read_json(&out.join("design_study.json"));
    assert_eq!(summary["points"].as_u64(), Some(2));
    assert_eq!(summary["missing"], serde_json::json!([]));
    assert_eq!(summary["flights"].as_u64(), Some(4));
    assert_eq!(summary["rows"].as_array().unwrap().len(), 2);
    // The Ch. 5 design (150 Hz, 2, 1, 110, 12.5 mrad) is point 0.
    assert_eq!(summary["chapter5"]["index"].as_u64(), Some(0));
    let csv = std::fs::read_to_string(out.join("design_study.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "{csv}");
    for f in ["design_study_rate_error.png", "design_study_success.png"] {
        let b = std::fs::read(out.join(f)).unwrap();
        assert!(b.starts_with(b"\x89PNG\r\n\x1a\n"), "{f}");
    }
    // Re-running a finished point does not fly it again; the result is kept.
    let before = std::fs::read(out.join("points/point_0001.json")).unwrap();
    let o = run(&["--points", "0..2"]);
    assert_ok(&o, "rerun");
    assert!(
        stderr(&o).contains("2 of the 2 selected points are already"),
        "{}",
        stderr(&o)
    );
    assert_eq!(
        std::fs::read(out.join("points/point_0001.json")).unwrap(),
        before
    );
    // Points of another study (other arena count) are refused by name.
    let mut other: Vec<&str> = grid.to_vec();
    other[2] = "3";
    let o = haltere(&[&other[..], &["--point", "0"]].concat());
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("point_0000.json") && stderr(&o).contains("another study"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn campaign_flies_a_species_preset() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("c.json");
    let preset = repo_file("launch_configs/species/drosophila_melanogaster.yaml");
    let o = haltere(&[
        "campaign",
        "--arenas",
        "1",
        "--modes",
        "truth",
        "--species",
        s(&preset),
        "--json",
        s(&json),
    ]);
    assert_ok(&o, "campaign --species");
    let r = read_json(&json);
    assert_eq!(r["runs"].as_array().unwrap().len(), 1);
    // A broken preset is refused with its field.
    let bad = dir.path().join("bad.yaml");
    let text = std::fs::read_to_string(&preset).unwrap();
    std::fs::write(&bad, text.replace("mass_kg: 1.0e-6", "mass_kg: -1.0e-6")).unwrap();
    let o = haltere(&[
        "campaign",
        "--arenas",
        "1",
        "--species",
        s(&bad),
        "--json",
        s(&json),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("mass_kg"), "{}", stderr(&o));
}

/// `haltere` with extra environment variables (a job array's task).
fn haltere_env(args: &[&str], env: &[(&str, &str)]) -> std::process::Output {
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_haltere"));
    c.args(args)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .env_remove("JOB_COMPLETION_INDEX");
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("run haltere")
}

/// A point file without its wall time (the one field that differs between runs).
fn point_without_wall(path: &Path) -> Value {
    let mut v = read_json(path);
    let o = v.as_object_mut().expect("a point file is an object");
    assert!(
        o.remove("wall_s").is_some(),
        "{}: no wall_s",
        path.display()
    );
    v
}

#[test]
fn sharded_study_merges_to_the_unsharded_one() {
    let dir = tempfile::tempdir().unwrap();
    let (whole, sharded) = (dir.path().join("whole"), dir.path().join("sharded"));
    // Three points, so the two shards are of unequal size (1 and 2 points).
    let grid = [
        "design-study",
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
    let with = |out: &Path, extra: &[&str]| -> Vec<String> {
        grid.iter()
            .chain(["--out", s(out)].iter())
            .chain(extra)
            .map(|a| a.to_string())
            .collect()
    };
    let run = |args: &[String], env: &[(&str, &str)]| {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        haltere_env(&a, env)
    };
    assert_ok(
        &run(&with(&whole, &[]), &[("RAYON_NUM_THREADS", "2")]),
        "unsharded",
    );

    // Shard 1 of 2 first, from a Slurm array's environment, on one thread.
    let slurm1 = [
        ("SLURM_ARRAY_TASK_ID", "1"),
        ("SLURM_ARRAY_TASK_COUNT", "2"),
        ("SLURM_ARRAY_TASK_MIN", "0"),
        ("RAYON_NUM_THREADS", "1"),
    ];
    let o = run(&with(&sharded, &["--shard", "auto"]), &slurm1);
    assert_ok(&o, "shard auto (1/2)");
    assert!(
        stderr(&o).contains("shard 1/2: points 1..3"),
        "{}",
        stderr(&o)
    );
    assert!(!sharded.join("points/point_0000.json").exists());
    assert!(sharded.join("points/point_0002.json").exists());
    assert!(
        !sharded.join("design_study.json").exists(),
        "a shard writes no summary"
    );
    // The merge refuses an incomplete grid, naming the missing point.
    let o = run(&with(&sharded, &["--summarize"]), &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("missing: [0]"), "{}", stderr(&o));
    assert!(!sharded.join("design_study.json").exists());
    // A shard index outside the split is refused.
    let o = run(&with(&sharded, &["--shard", "2/2"]), &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("out of range"), "{}", stderr(&o));
    assert_ok(&run(&with(&sharded, &["--shard", "0/2"]), &[]), "shard 0/2");
    // A re-submitted task reuses its points.
    let o = run(&with(&sharded, &["--shard", "auto"]), &slurm1);
    assert_ok(&o, "shard 1/2 again");
    assert!(
        stderr(&o).contains("2 of the 2 selected points are already"),
        "{}",
        stderr(&o)
    );
    assert_ok(&run(&with(&sharded, &["--summarize"]), &[]), "merge");

    // The merged summary is the unsharded one, byte for byte.
    for f in [
        "design_study.json",
        "design_study.csv",
        "design_study_rate_error.png",
        "design_study_success.png",
    ] {
        let (a, b) = (
            std::fs::read(whole.join(f)).unwrap(),
            std::fs::read(sharded.join(f)).unwrap(),
        );
        assert!(!a.is_empty(), "{f}");
        assert!(
            a == b,
            "{f} differs between the unsharded and the merged study"
        );
    }
    let summary = read_json(&whole.join("design_study.json"));
    assert_eq!(summary["points"].as_u64(), Some(3));
    assert_eq!(summary["flights"].as_u64(), Some(6));
    assert!(
        !std::fs::read_to_string(whole.join("design_study.json"))
            .unwrap()
            .contains("wall_s"),
        "the summary holds no wall-clock time"
    );
    // Every point, flights included, is the same apart from its wall time.
    for k in 0..3 {
        let f = format!("points/point_{k:04}.json");
        let p = point_without_wall(&whole.join(&f));
        assert_eq!(p["runs"].as_array().map(Vec::len), Some(2), "{f}");
        assert_eq!(p, point_without_wall(&sharded.join(&f)), "{f}");
    }
    let timing = read_json(&sharded.join("timing.json"));
    let t = timing["points"].as_array().unwrap();
    assert_eq!(t.len(), 3);
    for (k, p) in t.iter().enumerate() {
        assert_eq!(p["index"].as_u64(), Some(k as u64));
        assert!(p["wall_s"].as_f64().unwrap() > 0.0, "{p}");
    }
}
