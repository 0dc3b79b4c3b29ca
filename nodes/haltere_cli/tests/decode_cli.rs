//! `haltere decode` and `haltere datasheet` as a user runs them.

use std::process::{Command, Output};

fn haltere(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_haltere"))
        .args(args)
        .output()
        .expect("run haltere")
}

#[test]
fn decode_writes_metrics_and_figures_and_is_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str| {
        let json = dir.path().join(name);
        let o = haltere(&[
            "decode",
            "--case",
            "ch4",
            "--decoder",
            "campaniform",
            "--json",
            json.to_str().unwrap(),
            "--plot-dir",
            dir.path().join("figs").to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        std::fs::read_to_string(json).unwrap()
    };
    let a = run("a.json");
    assert_eq!(a, run("b.json"));
    let v: serde_json::Value = serde_json::from_str(&a).unwrap();
    for axis in ["roll", "pitch", "yaw"] {
        let m = &v["metrics"][axis];
        assert!(m["rms_error"].as_f64().unwrap() > 0.0);
        assert!(m["correlation"].as_f64().unwrap() > 0.8, "{axis}: {m}");
        assert!(m["lag_s"].as_f64().is_some());
    }
    let f = v["fraction_no_yaw_sign"].as_f64().unwrap();
    assert!((0.0..0.5).contains(&f), "{f}");
    for fig in ["fig4-4", "fig4-6", "fig4-7"] {
        let b = std::fs::read(dir.path().join("figs").join(format!("{fig}.png"))).unwrap();
        assert!(b.starts_with(b"\x89PNG\r\n\x1a\n"));
    }
}

#[test]
fn bad_rates_files_and_fields_exit_2_naming_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ("t,roll,pitch\n0,0,0\n1,0,0\n", "missing column 'yaw'"),
        (
            "t,roll,pitch,yaw\n0,0,0,0\n0.1,0,NaN,0\n",
            "'pitch': NaN is not finite",
        ),
        (
            "t,roll,pitch,yaw\n0,0,0,0\n0.1,0,0,0\n0.05,0,0,0\n",
            "time goes backwards",
        ),
    ];
    for (i, (text, want)) in cases.iter().enumerate() {
        let p = dir.path().join(format!("r{i}.csv"));
        std::fs::write(&p, text).unwrap();
        let o = haltere(&["decode", "--body-rates", p.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2));
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains(want), "{e}");
    }
    let o = haltere(&["decode", "--sensilla", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--sensilla"));
    let o = haltere(&["datasheet", "--threshold-min", "0.002"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("inverted"));
}

#[test]
fn new_subcommands_have_help() {
    for sub in ["decode", "datasheet", "calibrate"] {
        let o = haltere(&[sub, "--help"]);
        assert!(o.status.success());
        assert!(String::from_utf8_lossy(&o.stdout).contains("Usage"));
    }
}

fn read_json(p: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// `haltere calibrate` writes the calibrated decoder's tables; `decode
/// --calibration` decodes with them as with a fresh calibration, and refuses
/// them for other haltere settings, naming the setting.
#[test]
fn calibrate_writes_a_file_that_decode_loads_and_refuses_for_other_settings() {
    let dir = tempfile::tempdir().unwrap();
    let cal = dir.path().join("cal.json");
    let o = haltere(&["calibrate", "--out", cal.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v = read_json(&cal);
    assert_eq!(v["decoder"], "calibrated");
    assert_eq!(v["haltere"]["beat_freq_hz"], 200.0);
    let decode = |extra: &[&str], name: &str| {
        let json = dir.path().join(name);
        let figs = dir.path().join("figs");
        let mut args = vec![
            "decode",
            "--case",
            "ch4",
            "--json",
            json.to_str().unwrap(),
            "--plot-dir",
            figs.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let o = haltere(&args);
        (o.status.code(), read_json_or_null(&json), o)
    };
    let (code, loaded, o) = decode(&["--calibration", cal.to_str().unwrap()], "a.json");
    assert_eq!(code, Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let (_, fresh, _) = decode(&["--decoder", "calibrated"], "b.json");
    assert_eq!(loaded["decoder"], "calibrated");
    for axis in ["roll", "pitch", "yaw"] {
        let (a, b) = (
            loaded["metrics"][axis]["rms_error"].as_f64().unwrap(),
            fresh["metrics"][axis]["rms_error"].as_f64().unwrap(),
        );
        assert!((a - b).abs() < 1e-9, "{axis}: {a} vs {b}");
    }
    // The report names the calibration's settings, not its table.
    assert_eq!(loaded["calibration"]["grid_nodes"][0], 41);
    let (code, _, o) = decode(
        &["--calibration", cal.to_str().unwrap(), "--chapter", "5"],
        "c.json",
    );
    assert_eq!(code, Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("--calibration") && e.contains("beat_freq_hz"),
        "{e}"
    );
}

fn read_json_or_null(p: &std::path::Path) -> serde_json::Value {
    std::fs::read_to_string(p)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(serde_json::Value::Null)
}

/// `decode --constant-rates`: the calibrated decoder meets the issue-11
/// targets on held-out combined rates; the printed (4-7) beside it does not
/// on yaw; the mid-stroke reference is reported too.
#[test]
fn constant_rates_report_puts_the_printed_decoder_beside_the_calibrated() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("cr.json");
    let o = haltere(&[
        "decode",
        "--constant-rates",
        "--decoder",
        "calibrated",
        "--samples",
        "40",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v = read_json(&json);
    let reports = v["reports"].as_array().unwrap();
    let names: Vec<&str> = reports
        .iter()
        .map(|r| r["decoder"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["calibrated", "campaniform", "midstroke"]);
    let axes = reports[0]["axes"].as_array().unwrap();
    assert_eq!(axes.len(), 3);
    for a in axes {
        assert!(a["median"].as_f64().unwrap() < 0.03, "{a}");
        assert!(a["p95"].as_f64().unwrap() < 0.10, "{a}");
    }
    assert!(reports[1]["axes"][2]["median"].as_f64().unwrap() > 0.10);
    // Every rate stays inside 80 % of each axis's full scale.
    let fs = &v["full_scale"];
    let top = reports[0]["rate_norm_range"][1].as_f64().unwrap();
    let box_norm = (0..3)
        .map(|k| (0.8 * fs[k].as_f64().unwrap()).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(top <= box_norm, "{top} > {box_norm}");
    let o = haltere(&["decode", "--constant-rates", "--samples", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--samples"));
}

/// `printed` names the dissertation's decoder as well as `campaniform`.
#[test]
fn printed_is_another_name_of_the_campaniform_decoder() {
    let dir = tempfile::tempdir().unwrap();
    let run = |d: &str| {
        let json = dir.path().join(format!("{d}.json"));
        let o = haltere(&[
            "decode",
            "--decoder",
            d,
            "--json",
            json.to_str().unwrap(),
            "--plot-dir",
            dir.path().join(d).to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        std::fs::read_to_string(json).unwrap()
    };
    let (a, b) = (run("printed"), run("campaniform"));
    assert_eq!(a, b);
    assert!(a.contains("\"decoder\": \"campaniform\""));
}
