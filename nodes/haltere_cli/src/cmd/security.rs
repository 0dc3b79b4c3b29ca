//! `haltere security`: the arguments of the SROS2 keystore commands; the
//! keystore itself (layout, keys, certificates, governance, permissions,
//! sros2 policies) is [`haltere_sros2`].

use std::path::PathBuf;

use clap::{Args, Subcommand};
use haltere_sros2::{create_enclave, create_keystore, create_permission, Governance};

use crate::output::{CliError, CliResult};

impl From<haltere_sros2::Error> for CliError {
    fn from(e: haltere_sros2::Error) -> Self {
        match e {
            haltere_sros2::Error::Invalid(why) => CliError::Usage(why),
            haltere_sros2::Error::Failed(e) => CliError::Failed(e),
        }
    }
}

const AFTER_HELP: &str = "\
Makes the files `ros2 security` makes (sros2's layout): a keystore with one ECDSA P-256 CA \
(public/ca.cert.pem, private/ca.key.pem, and the identity_ca / permissions_ca links to them), \
a signed governance (enclaves/governance.p7s: authentication required, discovery, liveliness \
and data encrypted, RTPS messages signed, read and write access control), and per enclave a key, \
a certificate CN=<enclave>, and signed permissions. Run a node in an enclave with \
ROS_SECURITY_ENABLE=true ROS_SECURITY_STRATEGY=Enforce ROS_SECURITY_KEYSTORE=DIR and \
`--ros-args --enclave /NAME` (or ROS_SECURITY_ENCLAVE_OVERRIDE=/NAME). \
Private keys are written unencrypted (mode 0600), as sros2 writes them: protect the keystore. \
Exit status: 0 done, 2 for a bad argument or policy, 1 when a file cannot be read or written.";

#[derive(Args)]
#[command(after_help = AFTER_HELP)]
pub struct SecurityArgs {
    #[command(subcommand)]
    pub command: SecurityCommand,
}

#[derive(Subcommand)]
// The names are `ros2 security`'s (create-keystore, create-enclave, create-permission).
#[allow(clippy::enum_variant_names)]
pub enum SecurityCommand {
    /// Create a keystore: the CA, and the governance signed by it
    CreateKeystore(KeystoreArgs),
    /// Create an enclave: key, certificate CN=NAME, permissions allowing every topic and service
    CreateEnclave(EnclaveArgs),
    /// Replace an enclave's permissions with those its profiles in POLICY (sros2 format) grant
    CreatePermission(PermissionArgs),
}

#[derive(Args)]
pub struct KeystoreArgs {
    /// Keystore directory (created; an existing keystore is refused)
    pub dir: PathBuf,
    /// Restrict the governance to this one DDS domain (default: 0..=232)
    #[arg(long)]
    pub domain_id: Option<u16>,
    /// rtps_protection_kind of the governance: NONE, SIGN (sros2's) or ENCRYPT
    #[arg(long, default_value = "SIGN", value_parser = ["NONE", "SIGN", "ENCRYPT"])]
    pub rtps_protection: String,
    /// data_protection_kind (the payload, end to end) of every topic: NONE,
    /// SIGN or ENCRYPT (sros2's). The default NONE still encrypts each whole
    /// submessage, payload included (metadata_protection_kind ENCRYPT): with
    /// ENCRYPT, RustDDS 0.15.1 drops every sample above about 1 kB
    /// (docs/ros_security.md)
    #[arg(long, default_value = "NONE", value_parser = ["NONE", "SIGN", "ENCRYPT"])]
    pub data_protection: String,
}

#[derive(Args)]
pub struct EnclaveArgs {
    /// Keystore directory (from create-keystore)
    pub dir: PathBuf,
    /// Enclave name, absolute like a namespace: /haltere/fly_plant
    pub name: String,
    /// Restrict the permissions to this one DDS domain (default: 0..=232)
    #[arg(long)]
    pub domain_id: Option<u16>,
}

#[derive(Args)]
pub struct PermissionArgs {
    /// Keystore directory (from create-keystore)
    pub dir: PathBuf,
    /// Enclave name, as given to create-enclave
    pub name: String,
    /// Policy XML (sros2 format 0.2.0) with an <enclave path="NAME">
    pub policy: PathBuf,
    /// Restrict the permissions to this one DDS domain (default: 0..=232)
    #[arg(long)]
    pub domain_id: Option<u16>,
}

pub fn run(a: SecurityArgs) -> CliResult {
    match a.command {
        SecurityCommand::CreateKeystore(k) => {
            let gov = Governance {
                domain_id: k.domain_id,
                rtps_protection: k.rtps_protection,
                data_protection: k.data_protection,
            };
            create_keystore(&k.dir, &gov)?;
            println!("keystore {}", k.dir.display());
        }
        SecurityCommand::CreateEnclave(e) => {
            let dir = create_enclave(&e.dir, &e.name, e.domain_id)?;
            println!("enclave {} in {}", e.name, dir.display());
        }
        SecurityCommand::CreatePermission(p) => {
            let profiles = create_permission(&p.dir, &p.name, &p.policy, p.domain_id)?;
            println!(
                "permissions of {} from {} ({} profile(s))",
                p.name,
                p.policy.display(),
                profiles
            );
        }
    }
    Ok(())
}
