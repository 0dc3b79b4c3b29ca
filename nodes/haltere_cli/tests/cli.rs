//! The `haltere` command as a user runs it: outputs, formats and exit codes.

use std::path::Path;
use std::process::{Command, Output};

fn haltere(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_haltere"))
        .args(args)
        .output()
        .expect("run haltere")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn is_png(path: &Path) -> bool {
    std::fs::read(path)
        .map(|b| b.starts_with(b"\x89PNG\r\n\x1a\n"))
        .unwrap_or(false)
}

#[test]
fn every_subcommand_has_help() {
    for sub in ["trajectory", "compare-models", "error-map"] {
        let o = haltere(&[sub, "--help"]);
        assert!(o.status.success(), "{sub} --help");
        assert!(String::from_utf8_lossy(&o.stdout).contains("Usage"));
    }
}

#[test]
fn trajectory_writes_one_row_per_step_from_t_zero() {
    let dir = tempfile::tempdir().unwrap();
    let (csv, png) = (dir.path().join("t.csv"), dir.path().join("t.png"));
    let o = haltere(&[
        "trajectory",
        "--omega",
        "10,0,0",
        "--damping",
        "0.1",
        "--cycles",
        "4",
        "--average-cycles",
        "2",
        "--csv",
        csv.to_str().unwrap(),
        "--plot",
        png.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("t,gamma,theta,theta_dot"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    // 4 cycles at 200 Hz and dt = 5e-5 s: 400 steps, plus the initial row.
    assert_eq!(rows.len(), 401);
    assert_eq!(rows[0], vec![0.0, 0.0, 0.0, 0.0]);
    for (i, r) in rows.iter().enumerate() {
        assert!((r[0] - i as f64 * 5e-5).abs() < 1e-12);
        // γ = (π/2) sin(ωh t), eq. (4-1)
        let gamma = std::f64::consts::FRAC_PI_2 * (std::f64::consts::TAU * 200.0 * r[0]).sin();
        assert!((r[1] - gamma).abs() < 1e-8);
    }
    assert!(is_png(&png));
}

#[test]
fn body_rates_need_a_side_and_map_through_the_haltere_frame() {
    let o = haltere(&["trajectory", "--body", "1,2,3"]);
    assert_eq!(o.status.code(), Some(2));
    // Pure yaw W3 = 5 on the right haltere is Ω1 = −5 (eq. 3-11): same CSV as --omega -5,0,0.
    let dir = tempfile::tempdir().unwrap();
    let run = |extra: &[&str], name: &str| {
        let csv = dir.path().join(name);
        let mut args = vec![
            "trajectory",
            "--cycles",
            "2",
            "--average-cycles",
            "1",
            "--csv",
            csv.to_str().unwrap(),
        ];
        let png = dir.path().join(format!("{name}.png"));
        args.extend_from_slice(&["--plot", png.to_str().unwrap()]);
        args.extend_from_slice(extra);
        let o = haltere(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        std::fs::read_to_string(csv).unwrap()
    };
    assert_eq!(
        run(&["--body", "0,0,5", "--side", "right"], "a.csv"),
        run(&["--omega", "-5,0,0"], "b.csv")
    );
}

#[test]
fn bad_input_exits_2_and_names_the_option() {
    let cases: [(&[&str], &str); 7] = [
        (
            &["trajectory", "--omega", "1,0,0", "--natural-freq-hz", "-5"],
            "--natural-freq-hz",
        ),
        (
            &["trajectory", "--omega", "1,0,0", "--beat-freq-hz", "nan"],
            "--beat-freq-hz",
        ),
        (
            &["trajectory", "--omega", "1,0,0", "--damping", "-0.1"],
            "--damping",
        ),
        (
            &["trajectory", "--omega", "1,0,0", "--cycles", "0"],
            "--cycles",
        ),
        (&["trajectory", "--omega", "1,0,0", "--dt", "0.001"], "--dt"),
        (&["trajectory", "--omega", "1,x,0"], "--omega"),
        (&["error-map", "--points", "1"], "--points"),
    ];
    for (args, option) in cases {
        let o = haltere(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(option), "{args:?}: {}", stderr(&o));
        assert!(!stderr(&o).contains("panicked"));
    }
}

#[test]
fn error_map_reports_per_axis_errors_in_json() {
    let dir = tempfile::tempdir().unwrap();
    let (json, png) = (dir.path().join("m.json"), dir.path().join("m.png"));
    let o = haltere(&[
        "error-map",
        "--roll",
        "5",
        "--points",
        "5",
        "--cycles",
        "10",
        "--average-cycles",
        "5",
        "--json",
        json.to_str().unwrap(),
        "--plot",
        png.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    for key in ["max_abs_error", "rms_abs_error"] {
        for axis in ["roll", "pitch", "yaw"] {
            let x = v[key][axis]
                .as_f64()
                .unwrap_or_else(|| panic!("{key}.{axis}"));
            assert!(x.is_finite() && x >= 0.0);
        }
        assert!(
            v[key]["roll"].as_f64() > Some(0.0),
            "a nonlinear map has some error"
        );
    }
    assert!(v["rms_abs_error"]["roll"].as_f64() <= v["max_abs_error"]["roll"].as_f64());
    assert_eq!(v["settings"]["points"], 5);
    assert_eq!(v["settings"]["params"]["natural_freq_hz"], 400.0);
    assert!(is_png(&png));
}

#[test]
fn compare_models_reports_3_13_closer_than_3_14() {
    let dir = tempfile::tempdir().unwrap();
    let (json, png) = (dir.path().join("c.json"), dir.path().join("c.png"));
    let o = haltere(&[
        "compare-models",
        "--body",
        "10,10,0",
        "--json",
        json.to_str().unwrap(),
        "--plot",
        png.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    for side in ["right", "left"] {
        let d13 = v[side]["linear_3_13"]["relative_max"].as_f64().unwrap();
        let d14 = v[side]["linear_simple_3_14"]["relative_max"]
            .as_f64()
            .unwrap();
        assert!(d13 < d14, "{side}: {d13} vs {d14}");
    }
    assert!(is_png(&png));
}
