//! The command line of a node binary: the subset of ROS 2's `--ros-args` the
//! project uses, so that `haltere launch` (and a user) can start a node the
//! way `ros2 run` would:
//!
//! ```text
//! haltere_sensing [--ros-args] [--params-file FILE]... [-p NAME:=VALUE]...
//!                 [-r FROM:=TO]... [-r __node:=NAME] [-r __ns:=/NS]
//!                 [--enclave /NAME]
//! ```
//!
//! Later params files and `-p` override earlier ones; `-p` is applied after
//! every file. `--log-level` is accepted and ignored.

use std::path::PathBuf;

/// A bad command line.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct ArgsError(pub String);

/// The parsed command line.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct NodeArgs {
    pub params_files: Vec<PathBuf>,
    /// `-p name:=value`, in order.
    pub overrides: Vec<(String, String)>,
    /// `-r from:=to` topic remaps, in order (first match wins).
    pub remaps: Vec<(String, String)>,
    /// `__node:=` remap.
    pub node_name: Option<String>,
    /// `__ns:=` remap.
    pub namespace: Option<String>,
    /// `--enclave NAME` / `-e NAME`: the SROS2 enclave (`crate::security`).
    pub enclave: Option<String>,
    /// `-h` / `--help` was given.
    pub help: bool,
}

fn split_assign(flag: &str, s: &str) -> Result<(String, String), ArgsError> {
    s.split_once(":=")
        .map(|(a, b)| (a.to_owned(), b.to_owned()))
        .filter(|(a, _)| !a.is_empty())
        .ok_or_else(|| ArgsError(format!("{flag} expects NAME:=VALUE, got {s:?}")))
}

impl NodeArgs {
    /// Parses `args` (without the program name).
    pub fn parse<I: IntoIterator<Item = String>>(args: I) -> Result<NodeArgs, ArgsError> {
        let mut out = NodeArgs::default();
        let mut it = args.into_iter();
        while let Some(a) = it.next() {
            let mut value = |flag: &str| {
                it.next()
                    .ok_or_else(|| ArgsError(format!("{flag} needs a value")))
            };
            match a.as_str() {
                "--ros-args" | "--" => {}
                "-h" | "--help" => out.help = true,
                "--params-file" => out.params_files.push(PathBuf::from(value(&a)?)),
                "-e" | "--enclave" => out.enclave = Some(value(&a)?),
                "--log-level" => {
                    value(&a)?;
                }
                "-p" | "--param" => {
                    let v = value(&a)?;
                    out.overrides.push(split_assign("-p", &v)?);
                }
                "-r" | "--remap" => {
                    let v = value(&a)?;
                    let (from, to) = split_assign("-r", &v)?;
                    match from.as_str() {
                        "__node" | "__name" => out.node_name = Some(to),
                        "__ns" => out.namespace = Some(to),
                        _ => out.remaps.push((from, to)),
                    }
                }
                other if other.starts_with("__node:=") => {
                    out.node_name = Some(other["__node:=".len()..].to_owned())
                }
                other if other.starts_with("__ns:=") => {
                    out.namespace = Some(other["__ns:=".len()..].to_owned())
                }
                other => return Err(ArgsError(format!("unknown argument {other:?}"))),
            }
        }
        Ok(out)
    }

    /// From the process's arguments.
    pub fn from_env() -> Result<NodeArgs, ArgsError> {
        Self::parse(std::env::args().skip(1))
    }

    /// The topic name to use for a node's default `name`, after remaps.
    /// Remap sources match the absolute name or the name without its leading
    /// `/`.
    pub fn resolve_topic(&self, name: &str) -> String {
        let bare = name.trim_start_matches('/');
        self.remaps
            .iter()
            .find(|(from, _)| from == name || from.trim_start_matches('/') == bare)
            .map(|(_, to)| to.clone())
            .unwrap_or_else(|| name.to_owned())
    }

    /// Usage text common to the node binaries.
    pub fn usage(program: &str, about: &str) -> String {
        format!(
            "{about}\n\nUsage: {program} [--ros-args] [--params-file FILE]... [-p NAME:=VALUE]... \
             [-r FROM:=TO]... [-r __node:=NAME] [-r __ns:=/NS] [--enclave /NAME]\n\n\
             ROS_DOMAIN_ID selects the DDS domain (default 0). SIGINT/SIGTERM stop the node.\n\
             ROS_SECURITY_ENABLE=true, ROS_SECURITY_STRATEGY, ROS_SECURITY_KEYSTORE and \
             ROS_SECURITY_ENCLAVE_OVERRIDE secure it with an SROS2 enclave, as in rcl.\n"
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<NodeArgs, ArgsError> {
        NodeArgs::parse(s.split_whitespace().map(str::to_owned))
    }

    #[test]
    fn ros_args_subset_is_parsed() {
        let a = parse(
            "--ros-args --params-file a.yaml -p frame_id:=imu_link -r /fly/imu/truth:=/imu \
             -r __node:=sense2 -r __ns:=/robot",
        )
        .unwrap();
        assert_eq!(a.params_files, [PathBuf::from("a.yaml")]);
        assert_eq!(a.overrides, [("frame_id".into(), "imu_link".into())]);
        assert_eq!(a.node_name.as_deref(), Some("sense2"));
        assert_eq!(a.namespace.as_deref(), Some("/robot"));
        assert_eq!(a.resolve_topic("/fly/imu/truth"), "/imu");
        assert_eq!(a.resolve_topic("/haltere/imu"), "/haltere/imu");
        assert_eq!(a.enclave, None);
        assert_eq!(
            parse("--ros-args --enclave /haltere/fly_plant")
                .unwrap()
                .enclave
                .as_deref(),
            Some("/haltere/fly_plant")
        );
        assert_eq!(parse("-e /a").unwrap().enclave.as_deref(), Some("/a"));
        assert!(parse("--enclave").is_err());
        assert!(parse("-p novalue").is_err());
        assert!(parse("--bogus").is_err());
        assert!(parse("--params-file").is_err());
    }
}
