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
    for sub in ["decode", "datasheet"] {
        let o = haltere(&[sub, "--help"]);
        assert!(o.status.success());
        assert!(String::from_utf8_lossy(&o.stdout).contains("Usage"));
    }
}
