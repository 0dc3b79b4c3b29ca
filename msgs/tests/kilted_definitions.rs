//! The definition texts of the standard mirrors ([`RosType::DEFINITION`],
//! which bags store as `ros2msg` schemas) equal the Kilted interface files
//! the PyPI wheels install: the same constants, field types, names and
//! defaults in the same order, as rosidl_adapter parses both. tf2_msgs has no
//! wheel; its one-field TFMessage is checked against rosbags' Kilted
//! typestore instead.
//!
//! Needs the venv: `scripts/setup_python.sh`.

mod common;

use std::io::Write;
use std::process::Stdio;

use haltere_msgs::ALL_TYPES;

#[test]
fn standard_definitions_equal_the_kilted_files() {
    let input: Vec<_> = ALL_TYPES
        .iter()
        .filter(|(p, ..)| *p != "haltere_msgs")
        .map(|(p, i, n, d)| serde_json::json!({ "type": format!("{p}/{i}/{n}"), "definition": d }))
        .collect();
    let script = common::py_script("definitions.py");
    let mut child = common::python_command(60, &script, &[])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start Python");
    child
        .stdin
        .take()
        .unwrap()
        .write_all(serde_json::to_string(&input).unwrap().as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "definitions.py failed ({}):\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let reply: Vec<serde_json::Value> = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(reply.len(), input.len());
    let mut without_file = Vec::new();
    for (i, r) in input.iter().zip(&reply) {
        let name = i["type"].as_str().unwrap();
        if r["file"].is_null() {
            assert_eq!(
                r["rosbags_equal"].as_bool(),
                Some(true),
                "{name}: differs from rosbags' Kilted typestore"
            );
            without_file.push(name.to_owned());
            continue;
        }
        assert!(
            r["equal"].as_bool().unwrap(),
            "{name}: differs from {}\n  ours:   {}\n  Kilted: {}",
            r["file"],
            r["ours"],
            r["kilted"]
        );
    }
    assert_eq!(
        without_file,
        ["tf2_msgs/msg/TFMessage"],
        "only tf2_msgs lacks a wheel"
    );
}
