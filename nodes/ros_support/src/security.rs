//! DDS Security (SROS2) from the environment, as rcl reads it.
//!
//! ros2-client's `security` feature gives a participant RustDDS's built-in
//! plugins (authentication PKI-DH, access control Permissions, AES-GCM-GMAC
//! crypto) from an enclave folder with the rmw_dds_common file names
//! ([`ENCLAVE_FILES`]), but reads no `ROS_SECURITY_*` variable. This module
//! does what rcl (`rcl/src/rcl/security.c`) and rmw (`rmw_dds_common`'s
//! `get_security_files`) do:
//!
//! * `ROS_SECURITY_ENABLE`: security is on only for the exact value `true`.
//! * `ROS_SECURITY_STRATEGY`: `Enforce` (exactly) or anything else, which
//!   means `Permissive`.
//! * `ROS_SECURITY_KEYSTORE`: the keystore; the enclave folder is
//!   `<keystore>/enclaves/<enclave without its leading />`
//!   (`<keystore>/enclaves` for the default enclave `/`).
//! * The enclave: `ROS_SECURITY_ENCLAVE_OVERRIDE` if set and not empty,
//!   else the node's `--enclave` ros-arg, else `/`. Its name must be valid
//!   (rcl's enclave name rules, those of a namespace).
//! * Enforce: a missing keystore variable, enclave folder or any of the six
//!   files is an error that names it, and the node does not start.
//!   Permissive: the node starts unsecured, with a warning saying why (rcl
//!   and rmw do that too). With every file present, both strategies run
//!   secured; a file that is present but bad (a signature that does not
//!   verify, a certificate of another CA, a subject without a grant) makes
//!   RustDDS refuse the participant, whatever the strategy.
//!
//! Keys must be unencrypted (RustDDS reads no password-protected key;
//! sros2 writes none). The hook is [`secure`], called by
//! [`crate::domain::dds_context_in_enclave`] on every participant a haltere
//! process builds. Without the crate's `security` feature a request for
//! security is an error under Enforce and a warning under Permissive.

use std::path::{Path, PathBuf};

use ros2_client::dds::rustdds::DomainParticipantBuilder;

/// The files an enclave folder must hold (rmw_dds_common's names).
pub const ENCLAVE_FILES: [&str; 6] = [
    "identity_ca.cert.pem",
    "cert.pem",
    "key.pem",
    "permissions_ca.cert.pem",
    "governance.p7s",
    "permissions.p7s",
];

/// What to do when the enclave cannot be found (`ROS_SECURITY_STRATEGY`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Strategy {
    /// Refuse to start.
    Enforce,
    /// Start unsecured, with a warning.
    Permissive,
}

/// The variables, as read from the environment (or given by a test).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SecurityEnv {
    pub enable: Option<String>,
    pub strategy: Option<String>,
    pub keystore: Option<String>,
    pub enclave_override: Option<String>,
}

impl SecurityEnv {
    /// From the process environment; a variable that is not unicode is an
    /// error naming it.
    pub fn from_env() -> Result<SecurityEnv, SecurityError> {
        let var = |name: &'static str| match std::env::var(name) {
            Err(std::env::VarError::NotPresent) => Ok(None),
            Err(std::env::VarError::NotUnicode(_)) => Err(SecurityError::NotUnicode(name)),
            Ok(s) => Ok(Some(s)),
        };
        Ok(SecurityEnv {
            enable: var("ROS_SECURITY_ENABLE")?,
            strategy: var("ROS_SECURITY_STRATEGY")?,
            keystore: var("ROS_SECURITY_KEYSTORE")?,
            enclave_override: var("ROS_SECURITY_ENCLAVE_OVERRIDE")?,
        })
    }
}

/// What a participant is to do.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Security {
    /// `ROS_SECURITY_ENABLE` is not `true`.
    Off,
    /// Permissive, and the enclave is incomplete: unsecured, for the reason
    /// given.
    Unsecured { reason: String },
    /// Secured with the enclave folder `dir`.
    Enclave {
        enclave: String,
        dir: PathBuf,
        strategy: Strategy,
    },
}

/// Why security could not be set up.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SecurityError {
    #[error("{0} is not valid unicode")]
    NotUnicode(&'static str),
    #[error("enclave name {name:?} ({origin}) is not valid: {why}")]
    EnclaveName {
        name: String,
        origin: &'static str,
        why: String,
    },
    /// The enclave or its files are missing, under Enforce.
    #[error("ROS_SECURITY_STRATEGY=Enforce: {0}")]
    Enforced(String),
}

/// rcl's enclave name check (`rcl_validate_enclave_name`, the namespace
/// rules): absolute, tokens of `[A-Za-z0-9_]` that do not start with a
/// digit, no `//`, no trailing `/` except for `/` itself.
pub fn validate_enclave_name(name: &str) -> Result<(), String> {
    if !name.starts_with('/') {
        return Err("it must be absolute (start with /)".into());
    }
    if name == "/" {
        return Ok(());
    }
    for token in name[1..].split('/') {
        if token.is_empty() {
            return Err("empty token (// or a trailing /)".into());
        }
        if !token.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(format!(
                "token {token:?}: only letters, digits and _ are allowed"
            ));
        }
        if token.starts_with(|c: char| c.is_ascii_digit()) {
            return Err(format!("token {token:?} starts with a digit"));
        }
    }
    Ok(())
}

/// The enclave folder of `enclave` in `keystore` (rcl's exact match lookup).
pub fn enclave_dir(keystore: &Path, enclave: &str) -> PathBuf {
    let enclaves = keystore.join("enclaves");
    match enclave.trim_start_matches('/') {
        "" => enclaves,
        rest => enclaves.join(rest),
    }
}

fn non_empty(v: &Option<String>) -> Option<&str> {
    v.as_deref().filter(|s| !s.is_empty())
}

/// Decides, from the variables and the node's `--enclave` (if any), what a
/// participant does; looks at the file system for the enclave's files.
pub fn resolve(env: &SecurityEnv, enclave_arg: Option<&str>) -> Result<Security, SecurityError> {
    if env.enable.as_deref() != Some("true") {
        return Ok(Security::Off);
    }
    let strategy = if env.strategy.as_deref() == Some("Enforce") {
        Strategy::Enforce
    } else {
        Strategy::Permissive
    };
    let (enclave, origin) = match (non_empty(&env.enclave_override), enclave_arg) {
        (Some(o), _) => (o, "ROS_SECURITY_ENCLAVE_OVERRIDE"),
        (None, Some(a)) => (a, "--enclave"),
        (None, None) => ("/", "the default enclave"),
    };
    validate_enclave_name(enclave).map_err(|why| SecurityError::EnclaveName {
        name: enclave.to_owned(),
        origin,
        why,
    })?;
    let missing = |reason: String| match strategy {
        Strategy::Enforce => Err(SecurityError::Enforced(reason)),
        Strategy::Permissive => Ok(Security::Unsecured { reason }),
    };
    let Some(keystore) = non_empty(&env.keystore) else {
        return missing("ROS_SECURITY_ENABLE=true but ROS_SECURITY_KEYSTORE is not set".into());
    };
    let dir = enclave_dir(Path::new(keystore), enclave);
    if !dir.is_dir() {
        return missing(format!(
            "no folder for enclave {enclave} ({origin}): {} does not exist \
             (ROS_SECURITY_KEYSTORE={keystore}; make it with `haltere security create-enclave`)",
            dir.display()
        ));
    }
    let absent: Vec<&str> = ENCLAVE_FILES
        .iter()
        .copied()
        .filter(|f| !dir.join(f).is_file())
        .collect();
    if !absent.is_empty() {
        return missing(format!(
            "enclave {enclave} ({}) lacks {}",
            dir.display(),
            absent.join(", ")
        ));
    }
    Ok(Security::Enclave {
        enclave: enclave.to_owned(),
        dir,
        strategy,
    })
}

/// Gives `builder` the security `sec` asks for, and says on stderr what was
/// done (rcl logs the security directory it found, and warns when it runs
/// unsecured).
pub fn apply(
    builder: DomainParticipantBuilder,
    sec: &Security,
) -> Result<DomainParticipantBuilder, SecurityError> {
    match sec {
        Security::Off => Ok(builder),
        Security::Unsecured { reason } => {
            eprintln!(
                "[WARN] [security] ROS_SECURITY_STRATEGY is Permissive, so running UNSECURED: {reason}"
            );
            Ok(builder)
        }
        Security::Enclave {
            enclave,
            dir,
            strategy,
        } => with_enclave(builder, enclave, dir, *strategy),
    }
}

#[cfg(feature = "security")]
fn with_enclave(
    builder: DomainParticipantBuilder,
    enclave: &str,
    dir: &Path,
    _strategy: Strategy,
) -> Result<DomainParticipantBuilder, SecurityError> {
    use ros2_client::dds::rustdds::DomainParticipantSecurityConfigFiles;
    eprintln!(
        "[INFO] [security] enclave {enclave}: found security directory {}",
        dir.display()
    );
    // SROS2 keys carry no password.
    Ok(builder.builtin_security(
        DomainParticipantSecurityConfigFiles::with_ros_default_names(dir, String::new()),
    ))
}

#[cfg(not(feature = "security"))]
fn with_enclave(
    builder: DomainParticipantBuilder,
    enclave: &str,
    dir: &Path,
    strategy: Strategy,
) -> Result<DomainParticipantBuilder, SecurityError> {
    let reason = format!(
        "enclave {enclave} ({}) found, but this program was built without haltere_ros's \
         `security` feature",
        dir.display()
    );
    match strategy {
        Strategy::Enforce => Err(SecurityError::Enforced(reason)),
        Strategy::Permissive => apply(builder, &Security::Unsecured { reason }),
    }
}

/// The hook: `builder` secured as the environment and `enclave_arg` (a
/// node's `--enclave`) say.
pub fn secure(
    builder: DomainParticipantBuilder,
    enclave_arg: Option<&str>,
) -> Result<DomainParticipantBuilder, SecurityError> {
    let sec = resolve(&SecurityEnv::from_env()?, enclave_arg)?;
    apply(builder, &sec)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env(enable: &str, strategy: &str, keystore: Option<&Path>, ovr: &str) -> SecurityEnv {
        let opt = |s: &str| (!s.is_empty()).then(|| s.to_owned());
        SecurityEnv {
            enable: opt(enable),
            strategy: opt(strategy),
            keystore: keystore.map(|p| p.display().to_string()),
            enclave_override: opt(ovr),
        }
    }

    fn enclave(root: &Path, name: &str, files: &[&str]) -> PathBuf {
        let dir = enclave_dir(root, name);
        std::fs::create_dir_all(&dir).unwrap();
        for f in files {
            std::fs::write(dir.join(f), b"x").unwrap();
        }
        dir
    }

    #[test]
    fn only_the_exact_value_true_enables_security() {
        for v in ["", "1", "True", "TRUE", "yes", "false"] {
            assert_eq!(
                resolve(&env(v, "Enforce", None, ""), None),
                Ok(Security::Off),
                "{v:?}"
            );
        }
        assert!(resolve(&env("true", "Enforce", None, ""), None).is_err());
    }

    #[test]
    fn the_enclave_is_the_override_then_the_arg_then_root() {
        let tmp = tempfile::tempdir().unwrap();
        let a = enclave(tmp.path(), "/haltere/a", &ENCLAVE_FILES);
        let b = enclave(tmp.path(), "/haltere/b", &ENCLAVE_FILES);
        let root = enclave(tmp.path(), "/", &ENCLAVE_FILES);
        let ks = Some(tmp.path());
        let dir = |s: Result<Security, SecurityError>| match s {
            Ok(Security::Enclave { dir, .. }) => dir,
            other => panic!("{other:?}"),
        };
        assert_eq!(
            dir(resolve(&env("true", "Enforce", ks, ""), Some("/haltere/a"))),
            a
        );
        assert_eq!(
            dir(resolve(
                &env("true", "Enforce", ks, "/haltere/b"),
                Some("/haltere/a")
            )),
            b
        );
        assert_eq!(dir(resolve(&env("true", "Enforce", ks, ""), None)), root);
        // Any strategy but the exact "Enforce" is Permissive; complete
        // enclaves run secured under both.
        match resolve(&env("true", "enforce", ks, ""), Some("/haltere/a")) {
            Ok(Security::Enclave { strategy, .. }) => assert_eq!(strategy, Strategy::Permissive),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn missing_pieces_fail_under_enforce_and_fall_back_under_permissive() {
        let tmp = tempfile::tempdir().unwrap();
        enclave(tmp.path(), "/part", &ENCLAVE_FILES[..4]);
        let ks = Some(tmp.path());
        let cases: [(Option<&Path>, &str, &[&str]); 3] = [
            (None, "/part", &["ROS_SECURITY_KEYSTORE is not set"]),
            (
                ks,
                "/nowhere",
                &["enclave /nowhere", "does not exist", "--enclave"],
            ),
            (ks, "/part", &["lacks governance.p7s, permissions.p7s"]),
        ];
        for (keystore, name, want) in cases {
            let e = resolve(&env("true", "Enforce", keystore, ""), Some(name))
                .unwrap_err()
                .to_string();
            for w in want {
                assert!(e.contains(w), "{name}: {e}");
            }
            assert!(e.contains("ROS_SECURITY_STRATEGY=Enforce"), "{e}");
            match resolve(&env("true", "Permissive", keystore, ""), Some(name)) {
                Ok(Security::Unsecured { reason }) => {
                    assert!(reason.contains(want[0]), "{reason}")
                }
                other => panic!("{name}: {other:?}"),
            }
        }
    }

    #[test]
    fn bad_enclave_names_are_refused_naming_their_origin() {
        let e = resolve(&env("true", "Permissive", None, "rel/name"), None).unwrap_err();
        assert!(
            e.to_string().contains("ROS_SECURITY_ENCLAVE_OVERRIDE"),
            "{e}"
        );
        let e = resolve(&env("true", "Enforce", None, ""), Some("/a//b")).unwrap_err();
        assert!(e.to_string().contains("--enclave"), "{e}");
        for ok in ["/", "/a", "/a_1/b"] {
            assert_eq!(validate_enclave_name(ok), Ok(()), "{ok}");
        }
        for bad in ["", "a", "/a/", "/1a", "/a-b"] {
            assert!(validate_enclave_name(bad).is_err(), "{bad}");
        }
    }
}
