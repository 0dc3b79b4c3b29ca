//! Declared, typed and validated ROS 2 parameters, backed by one serde struct
//! per node.
//!
//! A node describes its parameters once, as a struct implementing
//! [`NodeParams`] (serde + `Default` + `validate`). Everything else is derived
//! from it:
//!
//! * **Names and types.** The struct is serialised to JSON and flattened:
//!   nested structs give dotted names (`haltere.beat_freq_hz`), `f64` gives a
//!   `double`, integers an `integer`, `bool` a `bool`, `String` and unit enum
//!   variants a `string`, `Vec<f64>` a `double_array`, and so on. Each one is
//!   declared on the ros2-client node, so rclpy's `list_parameters`,
//!   `get_parameters` and `set_parameters` see it. `None` fields are not
//!   declared.
//! * **Validation.** Setting `name = value` (from a params file, a `-p`
//!   override or a remote `set_parameters`) writes the value into the JSON
//!   tree, deserialises the struct again (so serde checks the type, integer
//!   ranges and enum names) and runs [`NodeParams::validate`]. A failure is
//!   refused with a reason that names the parameter; the node keeps its
//!   previous values. ros2-client itself refuses a change of type (e.g. an
//!   integer for a double) before our validator runs.
//! * **Defaults from a params YAML** in the ROS 2 format:
//!
//!   ```yaml
//!   haltere_sensing:          # node name ("/**" applies to every node)
//!     ros__parameters:
//!       use_sim_time: false
//!       haltere:
//!         beat_freq_hz: 200.0 # Hz
//!   ```
//!
//!   (parsed with `serde_norway`). An unknown name, a wrong type or a value
//!   that fails validation fails the load with the file, the node and the
//!   parameter named. In files, an integer is accepted for a `double`
//!   parameter (`dt: 1` means 1.0), as YAML writers often drop the `.0`.

use std::path::Path;

use ros2_client::ParameterValue;
use serde::{de::DeserializeOwned, Serialize};
use serde_json::Value as Json;
use tokio::sync::watch;

/// The built-in parameter every ROS 2 node has.
pub const USE_SIM_TIME: &str = "use_sim_time";

/// A parameter value that failed validation: the dotted name and why (the
/// workspace's one field error, re-exported for the nodes), and the
/// "finite and in range" checks that make one.
pub use haltere_frames::{
    check_finite, check_non_negative, check_positive, check_range, FieldError,
};

/// How a node reports a refused parameter, at start-up and to a
/// `set_parameters` caller: `invalid parameter 'haltere.dt': must be > 0`.
pub fn refused(e: &FieldError) -> String {
    format!("invalid parameter '{}': {}", e.field, e.reason)
}

/// One node's parameter struct.
pub trait NodeParams:
    Serialize + DeserializeOwned + Clone + Default + Send + Sync + std::fmt::Debug + 'static
{
    /// Checks the whole struct; the error names the (dotted) field.
    fn validate(&self) -> Result<(), FieldError>;

    /// Whether `name` may only be set at start-up (params file, `-p`), not
    /// by a remote `set_parameters` while the node runs.
    fn read_only(_name: &str) -> bool {
        false
    }
}

/// Why parameters could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ParamsError {
    #[error("cannot read params file {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("params file {path}: not valid YAML: {reason}")]
    Yaml { path: String, reason: String },
    #[error("params file {path}: {reason}")]
    Layout { path: String, reason: String },
    #[error("{origin}: {reason}")]
    Value { origin: String, reason: String },
    #[error("parameter struct cannot be represented as ROS parameters: {0}")]
    Struct(String),
}

/// The parameters of `params` as ROS 2 `(name, value)` pairs, sorted by name.
pub fn to_parameters<P: NodeParams>(params: &P) -> Result<Vec<(String, ParameterValue)>, String> {
    let json = serde_json::to_value(params).map_err(|e| e.to_string())?;
    let mut out = Vec::new();
    flatten_json("", &json, &mut out)?;
    out.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(out)
}

fn flatten_json(
    prefix: &str,
    v: &Json,
    out: &mut Vec<(String, ParameterValue)>,
) -> Result<(), String> {
    match v {
        Json::Object(map) => {
            for (k, v) in map {
                let name = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten_json(&name, v, out)?;
            }
            Ok(())
        }
        Json::Null => Ok(()),
        _ => {
            if prefix.is_empty() {
                return Err("the parameter struct must serialise to a map".into());
            }
            out.push((
                prefix.to_owned(),
                json_to_parameter(v).map_err(|e| format!("{prefix}: {e}"))?,
            ));
            Ok(())
        }
    }
}

fn json_to_parameter(v: &Json) -> Result<ParameterValue, String> {
    Ok(match v {
        Json::Bool(b) => ParameterValue::Boolean(*b),
        Json::Number(n) if n.is_f64() => ParameterValue::Double(n.as_f64().unwrap_or(f64::NAN)),
        Json::Number(n) => ParameterValue::Integer(
            n.as_i64()
                .ok_or_else(|| format!("integer {n} does not fit in int64"))?,
        ),
        Json::String(s) => ParameterValue::String(s.clone()),
        Json::Array(items) => {
            if items.iter().all(|i| i.is_boolean()) && !items.is_empty() {
                ParameterValue::BooleanArray(items.iter().filter_map(Json::as_bool).collect())
            } else if items.iter().all(|i| i.is_string()) && !items.is_empty() {
                ParameterValue::StringArray(
                    items
                        .iter()
                        .filter_map(|i| i.as_str().map(str::to_owned))
                        .collect(),
                )
            } else if items.iter().all(|i| i.is_i64()) && items.iter().any(|i| !i.is_f64()) {
                ParameterValue::IntegerArray(items.iter().filter_map(Json::as_i64).collect())
            } else if items.iter().all(|i| i.is_number()) {
                ParameterValue::DoubleArray(items.iter().filter_map(Json::as_f64).collect())
            } else {
                return Err("arrays must hold one scalar type".into());
            }
        }
        Json::Null | Json::Object(_) => return Err("not a scalar or an array".into()),
    })
}

fn finite(x: f64) -> Result<Json, String> {
    serde_json::Number::from_f64(x)
        .map(Json::Number)
        .ok_or_else(|| format!("must be a finite number, got {x}"))
}

/// `value` as JSON of the same kind as the current `leaf`.
fn parameter_to_json(
    value: &ParameterValue,
    leaf: &Json,
    int_as_double: bool,
) -> Result<Json, String> {
    let leaf_is_double = matches!(leaf, Json::Number(n) if n.is_f64());
    let leaf_is_int = matches!(leaf, Json::Number(n) if !n.is_f64());
    let kind = |v: &ParameterValue| format!("{:?}", v.to_parameter_type()).to_lowercase();
    let expected = match json_to_parameter(leaf) {
        Ok(p) => kind(&p),
        Err(_) => "a value".into(),
    };
    let mismatch = || format!("expected {expected}, got {}", kind(value));
    Ok(match value {
        ParameterValue::Boolean(b) if leaf.is_boolean() => Json::Bool(*b),
        ParameterValue::Double(x) if leaf_is_double => finite(*x)?,
        ParameterValue::Integer(i) if leaf_is_int => Json::from(*i),
        ParameterValue::Integer(i) if leaf_is_double && int_as_double => finite(*i as f64)?,
        ParameterValue::String(s) if leaf.is_string() => Json::String(s.clone()),
        ParameterValue::DoubleArray(xs) if leaf.is_array() => {
            Json::Array(xs.iter().map(|x| finite(*x)).collect::<Result<_, _>>()?)
        }
        ParameterValue::IntegerArray(xs) if leaf.is_array() => {
            Json::Array(xs.iter().map(|x| Json::from(*x)).collect())
        }
        ParameterValue::BooleanArray(xs) if leaf.is_array() => {
            Json::Array(xs.iter().map(|x| Json::Bool(*x)).collect())
        }
        ParameterValue::StringArray(xs) if leaf.is_array() => {
            Json::Array(xs.iter().map(|x| Json::String(x.clone())).collect())
        }
        _ => return Err(mismatch()),
    })
}

/// `current` with `name` set to `value`, deserialised and validated; the
/// error is the reason to give the caller.
pub fn apply_parameter<P: NodeParams>(
    current: &P,
    name: &str,
    value: &ParameterValue,
    int_as_double: bool,
) -> Result<P, String> {
    let mut json = serde_json::to_value(current).map_err(|e| e.to_string())?;
    let mut leaf = &mut json;
    for part in name.split('.') {
        leaf = match leaf {
            Json::Object(map) => map
                .get_mut(part)
                .ok_or_else(|| format!("unknown parameter '{name}'"))?,
            _ => return Err(format!("unknown parameter '{name}'")),
        };
    }
    if leaf.is_object() {
        return Err(format!(
            "'{name}' is a group of parameters, not a parameter"
        ));
    }
    if leaf.is_null() {
        return Err(format!("'{name}' cannot be set as a ROS parameter"));
    }
    *leaf = parameter_to_json(value, leaf, int_as_double)
        .map_err(|e| format!("parameter '{name}': {e}"))?;
    let p: P = serde_json::from_value(json).map_err(|e| format!("parameter '{name}': {e}"))?;
    p.validate().map_err(|e| refused(&e))?;
    Ok(p)
}

/// A YAML scalar or sequence as a parameter value.
fn yaml_to_parameter(v: &serde_norway::Value) -> Result<ParameterValue, String> {
    let json = serde_json::to_value(v).map_err(|e| e.to_string())?;
    json_to_parameter(&json)
}

/// Flattens a YAML mapping into dotted `(name, value)` pairs.
fn flatten_yaml(
    prefix: &str,
    v: &serde_norway::Value,
    out: &mut Vec<(String, ParameterValue)>,
) -> Result<(), String> {
    match v {
        serde_norway::Value::Mapping(map) => {
            for (k, v) in map {
                let k = k
                    .as_str()
                    .ok_or_else(|| format!("parameter names must be strings, got {k:?}"))?;
                let name = if prefix.is_empty() {
                    k.to_owned()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten_yaml(&name, v, out)?;
            }
            Ok(())
        }
        serde_norway::Value::Tagged(t) => flatten_yaml(prefix, &t.value, out),
        _ => {
            let p = yaml_to_parameter(v).map_err(|e| format!("parameter '{prefix}': {e}"))?;
            out.push((prefix.to_owned(), p));
            Ok(())
        }
    }
}

/// Parameters read from a source: the node's struct and `use_sim_time`.
#[derive(Debug, Clone)]
pub struct Loaded<P> {
    pub params: P,
    pub use_sim_time: bool,
}

impl<P: NodeParams> Default for Loaded<P> {
    fn default() -> Self {
        Self {
            params: P::default(),
            use_sim_time: false,
        }
    }
}

impl<P: NodeParams> Loaded<P> {
    /// Sets one parameter from a file or the command line (`origin` names it
    /// in errors). Integers are accepted for doubles.
    pub fn set(
        &mut self,
        name: &str,
        value: &ParameterValue,
        origin: &str,
    ) -> Result<(), ParamsError> {
        if name == USE_SIM_TIME {
            return match value {
                ParameterValue::Boolean(b) => {
                    self.use_sim_time = *b;
                    Ok(())
                }
                _ => Err(ParamsError::Value {
                    origin: origin.into(),
                    reason: "parameter 'use_sim_time': expected bool".into(),
                }),
            };
        }
        self.params = apply_parameter(&self.params, name, value, true).map_err(|reason| {
            ParamsError::Value {
                origin: origin.into(),
                reason,
            }
        })?;
        Ok(())
    }

    /// Applies the sections of a ROS 2 params file that concern `node` (its
    /// base name, `/name`, its fully qualified name, or `/**`), wildcard
    /// first. Sections of other nodes are ignored; a file with none for this
    /// node is an error, since it is surely a mistake.
    pub fn apply_file(
        &mut self,
        path: &Path,
        node_base: &str,
        node_fqn: &str,
    ) -> Result<(), ParamsError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ParamsError::Io {
            path: shown.clone(),
            source,
        })?;
        self.apply_yaml(&text, &shown, node_base, node_fqn)
    }

    /// As [`Self::apply_file`], from the text of the file.
    pub fn apply_yaml(
        &mut self,
        text: &str,
        shown: &str,
        node_base: &str,
        node_fqn: &str,
    ) -> Result<(), ParamsError> {
        let doc: serde_norway::Value =
            serde_norway::from_str(text).map_err(|e| ParamsError::Yaml {
                path: shown.into(),
                reason: e.to_string(),
            })?;
        let layout = |reason: String| ParamsError::Layout {
            path: shown.into(),
            reason,
        };
        let map = doc.as_mapping().ok_or_else(|| {
            layout("the top level must map node names to `ros__parameters`".into())
        })?;
        let fqn_no_slash = node_fqn.trim_start_matches('/');
        let mut sections = Vec::new();
        for wildcard in [true, false] {
            for (k, v) in map {
                let Some(k) = k.as_str() else { continue };
                let is_wild = k == "/**" || k == "**";
                let is_ours = k == node_base
                    || k == node_fqn
                    || k == fqn_no_slash
                    || k.trim_start_matches('/') == node_base && !fqn_no_slash.contains('/');
                if (wildcard && is_wild) || (!wildcard && is_ours && !is_wild) {
                    sections.push((k.to_owned(), v));
                }
            }
        }
        if sections.is_empty() {
            return Err(layout(format!(
                "no section for node '{node_base}' (nor '/**'); the file's nodes are {:?}",
                map.keys().filter_map(|k| k.as_str()).collect::<Vec<_>>()
            )));
        }
        for (key, section) in sections {
            let body = section
                .as_mapping()
                .and_then(|m| m.get("ros__parameters"))
                .ok_or_else(|| layout(format!("'{key}' has no 'ros__parameters' map")))?;
            if let Some(m) = section.as_mapping() {
                if let Some(other) = m
                    .keys()
                    .filter_map(|k| k.as_str())
                    .find(|k| *k != "ros__parameters")
                {
                    return Err(layout(format!(
                        "'{key}' has an unexpected key '{other}' beside 'ros__parameters'"
                    )));
                }
            }
            let mut flat = Vec::new();
            if !body.is_null() {
                flatten_yaml("", body, &mut flat).map_err(|reason| ParamsError::Value {
                    origin: format!("params file {shown}, node '{key}'"),
                    reason,
                })?;
            }
            for (name, value) in flat {
                self.set(&name, &value, &format!("params file {shown}, node '{key}'"))?;
            }
        }
        Ok(())
    }

    /// Applies a `-p name:=value` override; the value is parsed as a YAML
    /// scalar or flow sequence, as ROS 2 does.
    pub fn apply_override(&mut self, name: &str, value: &str) -> Result<(), ParamsError> {
        let origin = format!("-p {name}:={value}");
        let v: serde_norway::Value =
            serde_norway::from_str(value).map_err(|e| ParamsError::Value {
                origin: origin.clone(),
                reason: e.to_string(),
            })?;
        let p = yaml_to_parameter(&v).map_err(|reason| ParamsError::Value {
            origin: origin.clone(),
            reason,
        })?;
        self.set(name, &p, &origin)
    }
}

/// The live parameters of a running node: the current struct, replaced as a
/// whole when a remote set is accepted. Node loops `await`
/// [`ParamHandle::changed`] to react.
#[derive(Clone)]
pub struct ParamHandle<P> {
    tx: std::sync::Arc<watch::Sender<P>>,
    /// Read-only names are enforced once the node runs (ros2-client also
    /// validates the declared values while it creates the node).
    running: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

impl<P: NodeParams> ParamHandle<P> {
    pub fn new(initial: P) -> Self {
        Self {
            tx: std::sync::Arc::new(watch::Sender::new(initial)),
            running: Default::default(),
        }
    }

    /// From now on, refuse remote sets of read-only parameters.
    pub fn mark_running(&self) {
        self.running
            .store(true, std::sync::atomic::Ordering::SeqCst);
    }

    /// A copy of the current parameters.
    pub fn get(&self) -> P {
        self.tx.borrow().clone()
    }

    /// A receiver whose `changed()` fires on each accepted set.
    pub fn subscribe(&self) -> watch::Receiver<P> {
        self.tx.subscribe()
    }

    /// The check ros2-client runs before a set: refuse read-only names and
    /// values that do not deserialise or validate.
    pub fn check(&self, name: &str, value: &ParameterValue) -> Result<(), String> {
        if P::read_only(name) && self.running.load(std::sync::atomic::Ordering::SeqCst) {
            return Err(format!(
                "parameter '{name}' is read-only while the node runs; set it in the params file or with -p"
            ));
        }
        apply_parameter(&*self.tx.borrow(), name, value, false).map(|_| ())
    }

    /// The set action: applies the (already checked) value.
    pub fn set(&self, name: &str, value: &ParameterValue) -> Result<(), String> {
        let new = apply_parameter(&*self.tx.borrow(), name, value, false)?;
        self.tx.send_replace(new);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    #[serde(deny_unknown_fields, default)]
    struct Inner {
        gain: f64,
        count: u32,
    }
    impl Default for Inner {
        fn default() -> Self {
            Self {
                gain: 1.5,
                count: 3,
            }
        }
    }

    #[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
    #[serde(rename_all = "lowercase")]
    enum Mode {
        #[default]
        Fast,
        Slow,
    }

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
    #[serde(deny_unknown_fields, default)]
    struct Params {
        frame_id: String,
        mode: Mode,
        enabled: bool,
        inner: Inner,
        weights: Vec<f64>,
    }

    impl NodeParams for Params {
        fn validate(&self) -> Result<(), FieldError> {
            if self.inner.gain.is_nan() || self.inner.gain <= 0.0 {
                return Err(FieldError::new("inner.gain", "must be > 0"));
            }
            Ok(())
        }
        fn read_only(name: &str) -> bool {
            name == "frame_id"
        }
    }

    #[test]
    fn parameters_are_flattened_with_ros_types() {
        let p = Params {
            weights: vec![1.0, 2.0],
            ..Default::default()
        };
        let flat = to_parameters(&p).unwrap();
        let names: Vec<_> = flat.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(
            names,
            [
                "enabled",
                "frame_id",
                "inner.count",
                "inner.gain",
                "mode",
                "weights"
            ]
        );
        assert_eq!(flat[2].1, ParameterValue::Integer(3));
        assert_eq!(flat[3].1, ParameterValue::Double(1.5));
        assert_eq!(flat[4].1, ParameterValue::String("fast".into()));
        assert_eq!(flat[5].1, ParameterValue::DoubleArray(vec![1.0, 2.0]));
    }

    #[test]
    fn sets_are_type_checked_and_validated() {
        let p = Params::default();
        let q = apply_parameter(&p, "inner.gain", &ParameterValue::Double(2.0), false).unwrap();
        assert_eq!(q.inner.gain, 2.0);
        let e =
            apply_parameter(&p, "inner.gain", &ParameterValue::Double(-1.0), false).unwrap_err();
        assert!(e.contains("inner.gain") && e.contains("> 0"), "{e}");
        let e = apply_parameter(&p, "inner.gain", &ParameterValue::Double(f64::NAN), false)
            .unwrap_err();
        assert!(e.contains("finite"), "{e}");
        let e = apply_parameter(&p, "inner.gain", &ParameterValue::String("x".into()), false)
            .unwrap_err();
        assert!(e.contains("expected double"), "{e}");
        let e =
            apply_parameter(&p, "inner.count", &ParameterValue::Integer(-1), false).unwrap_err();
        assert!(e.contains("inner.count"), "{e}");
        let e = apply_parameter(&p, "mode", &ParameterValue::String("medium".into()), false)
            .unwrap_err();
        assert!(e.contains("mode") && e.contains("medium"), "{e}");
        let e = apply_parameter(&p, "nope", &ParameterValue::Boolean(true), false).unwrap_err();
        assert!(e.contains("unknown parameter 'nope'"), "{e}");
        let q = apply_parameter(&p, "mode", &ParameterValue::String("slow".into()), false).unwrap();
        assert_eq!(q.mode, Mode::Slow);
    }

    #[test]
    fn handle_refuses_read_only_and_keeps_last_good_values() {
        let h = ParamHandle::new(Params::default());
        h.check("frame_id", &ParameterValue::String("x".into()))
            .unwrap();
        h.mark_running();
        assert!(h
            .check("frame_id", &ParameterValue::String("x".into()))
            .unwrap_err()
            .contains("read-only"));
        assert!(h.check("inner.gain", &ParameterValue::Double(0.0)).is_err());
        assert_eq!(h.get(), Params::default());
        h.set("inner.gain", &ParameterValue::Double(4.0)).unwrap();
        assert_eq!(h.get().inner.gain, 4.0);
    }

    #[test]
    fn params_yaml_is_applied_by_node_name_wildcard_first() {
        let yaml = r#"
/**:
  ros__parameters:
    use_sim_time: true
    inner:
      gain: 9.0
my_node:
  ros__parameters:
    frame_id: base_link
    inner:
      gain: 2      # an integer for a double is fine in a file
    weights: [1, 2.5]
other_node:
  ros__parameters:
    whatever: 1
"#;
        let mut l = Loaded::<Params>::default();
        l.apply_yaml(yaml, "f.yaml", "my_node", "/my_node").unwrap();
        assert!(l.use_sim_time);
        assert_eq!(l.params.frame_id, "base_link");
        assert_eq!(l.params.inner.gain, 2.0);
        assert_eq!(l.params.weights, vec![1.0, 2.5]);
        l.apply_override("mode", "slow").unwrap();
        assert_eq!(l.params.mode, Mode::Slow);
        l.apply_override("inner.count", "7").unwrap();
        assert_eq!(l.params.inner.count, 7);
    }

    #[test]
    fn invalid_params_files_fail_naming_the_field() {
        let cases = [
            (
                "my_node:\n  ros__parameters:\n    inner:\n      gain: -1.0\n",
                "inner.gain",
            ),
            (
                "my_node:\n  ros__parameters:\n    inner:\n      gian: 1.0\n",
                "inner.gian",
            ),
            (
                "my_node:\n  ros__parameters:\n    enabled: maybe\n",
                "enabled",
            ),
            (
                "my_node:\n  ros__parameters:\n    use_sim_time: 3\n",
                "use_sim_time",
            ),
            (
                "my_node:\n  params:\n    enabled: true\n",
                "ros__parameters",
            ),
            (
                "someone_else:\n  ros__parameters: {}\n",
                "no section for node 'my_node'",
            ),
            ("my_node: [\n", "not valid YAML"),
        ];
        for (yaml, needle) in cases {
            let mut l = Loaded::<Params>::default();
            let e = l
                .apply_yaml(yaml, "f.yaml", "my_node", "/my_node")
                .unwrap_err()
                .to_string();
            assert!(
                e.contains(needle) && e.contains("f.yaml")
                    || e.contains(needle) && needle == "use_sim_time",
                "{yaml:?}: {e}"
            );
        }
    }
}
