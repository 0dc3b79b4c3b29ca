//! The topic tables of the docs match `haltere_msgs::topics`: every row's
//! names and type are declared there with that type and publisher, and every
//! declared topic has a row.

use haltere_msgs::topics::{self, Publisher, Topic};
use std::collections::HashSet;

/// The rows of the first table under `## Topics` in a page of `docs/`:
/// (topic names with `{a,b}` expanded, type, publisher column).
fn topic_rows(page: &str) -> Vec<(Vec<String>, String, String)> {
    let path = format!("{}/../docs/{page}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let section = text
        .split("\n## Topics\n")
        .nth(1)
        .unwrap_or_else(|| panic!("{page}: no '## Topics' section"));
    let mut rows = Vec::new();
    let table = section
        .lines()
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'));
    for line in table.skip(2) {
        let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
        assert!(cells.len() >= 3, "{page}: short row {line}");
        let names = cells[0]
            .split(',')
            .map(|n| n.trim().trim_matches('`'))
            .collect::<Vec<_>>();
        // `/haltere/{right,left}/afferents` is split by the comma above too:
        // join the braces back before expanding them.
        let joined = names.join(",");
        let mut expanded = Vec::new();
        for name in split_outside_braces(&joined) {
            expanded.extend(expand(name.trim().trim_matches('`')));
        }
        rows.push((
            expanded,
            cells[1].trim_matches('`').to_owned(),
            cells[2].to_owned(),
        ));
    }
    rows
}

/// Splits at the commas that are not inside `{…}`.
fn split_outside_braces(s: &str) -> Vec<&str> {
    let (mut depth, mut start, mut out) = (0, 0, Vec::new());
    for (i, c) in s.char_indices() {
        match c {
            '{' => depth += 1,
            '}' => depth -= 1,
            ',' if depth == 0 => {
                out.push(&s[start..i]);
                start = i + 1;
            }
            _ => {}
        }
    }
    out.push(&s[start..]);
    out
}

/// `/haltere/{right,left}/state` → both names.
fn expand(name: &str) -> Vec<String> {
    match (name.find('{'), name.find('}')) {
        (Some(a), Some(b)) => name[a + 1..b]
            .split(',')
            .map(|alt| format!("{}{}{}", &name[..a], alt, &name[b + 1..]))
            .collect(),
        _ => vec![name.to_owned()],
    }
}

/// `sensor_msgs/Imu` or `sensor_msgs/msg/Imu` → `sensor_msgs/msg/Imu`.
fn full_type(t: &str) -> String {
    match t.split('/').collect::<Vec<_>>().as_slice() {
        [package, name] => format!("{package}/msg/{name}"),
        _ => t.to_owned(),
    }
}

/// How the publisher column names a node: its default name, or the short
/// name the lockstep page uses. The gyro page runs without the plant: its
/// Imu comes from "any source" and its clock from "sim".
fn spellings(p: Publisher) -> &'static [&'static str] {
    match p {
        Publisher::FlyPlant => &["fly_plant", "plant", "any source", "sim"],
        Publisher::HaltereSensing => &["haltere_sensing", "sensing", "each node"],
        Publisher::RateDecoding => &["rate_decoding", "decoding", "each node"],
        Publisher::Behaviour => &["behaviour"],
        Publisher::FlightControl => &["flight_control"],
        Publisher::Collector => &["a collector"],
    }
}

/// The column's publisher: what comes before `→` or `(`, without backticks.
fn publisher_of(column: &str) -> String {
    let end = column.find(['→', '(']).unwrap_or(column.len());
    column[..end].replace('`', "").trim().to_owned()
}

fn check_page(page: &str, expected_rows: usize, seen: &mut HashSet<&'static str>) {
    let rows = topic_rows(page);
    assert_eq!(rows.len(), expected_rows, "{page}: rows of the topic table");
    for (names, type_name, from) in &rows {
        assert!(!names.is_empty(), "{page}: a row without a topic");
        for name in names {
            let topic: Topic = topics::by_name(name)
                .unwrap_or_else(|| panic!("{page}: {name} is not in haltere_msgs::topics"));
            assert_eq!(
                full_type(type_name),
                topic.ros_type_name(),
                "{page}: the type of {name}"
            );
            let who = publisher_of(from);
            assert!(
                spellings(topic.publisher).contains(&who.as_str()),
                "{page}: {name} is published by {:?}, the table says {who:?}",
                topic.publisher
            );
            seen.insert(topic.name);
        }
    }
}

#[test]
fn the_docs_topic_tables_match_the_declarations() {
    let mut seen = HashSet::new();
    check_page("lockstep.md", 16, &mut seen);
    check_page("ros_gyro.md", 8, &mut seen);
    let missing: Vec<&str> = topics::ALL
        .iter()
        .map(|t| t.name)
        .filter(|n| !seen.contains(n))
        .collect();
    assert!(
        missing.is_empty(),
        "topics without a row in the docs: {missing:?}"
    );
    assert_eq!(seen.len(), topics::ALL.len());
}

#[test]
fn the_parser_expands_and_splits() {
    assert_eq!(
        expand("/haltere/{right,left}/state"),
        ["/haltere/right/state", "/haltere/left/state"]
    );
    assert_eq!(split_outside_braces("/a/{x,y},/b"), ["/a/{x,y}", "/b"]);
    assert_eq!(full_type("sensor_msgs/Imu"), "sensor_msgs/msg/Imu");
    assert_eq!(publisher_of("`rate_decoding` → anyone"), "rate_decoding");
    assert_eq!(
        publisher_of("`haltere_sensing` (if `publish_state`)"),
        "haltere_sensing"
    );
}
