//! An SROS2 keystore, its enclaves and their permissions (the library
//! behind `haltere security`), with the layout and files `ros2 security` (sros2) makes, so
//! that a haltere node (DDS Security through RustDDS, `haltere_ros::security`)
//! or an rclpy node with `ROS_SECURITY_KEYSTORE` can use them.
//!
//! ```text
//! KEYSTORE/
//!   public/   ca.cert.pem, identity_ca.cert.pem -> ca.cert.pem, permissions_ca.cert.pem -> ca.cert.pem
//!   private/  ca.key.pem,  identity_ca.key.pem  -> ca.key.pem,  permissions_ca.key.pem  -> ca.key.pem
//!   enclaves/ governance.xml, governance.p7s
//!     <enclave>/  cert.pem, key.pem, permissions.xml, permissions.p7s,
//!                 governance.p7s -> ../governance.p7s,
//!                 identity_ca.cert.pem, permissions_ca.cert.pem -> public/ca.cert.pem
//! ```
//!
//! As in sros2: one self-signed ECDSA P-256 CA serves as identity CA and
//! permissions CA; each enclave has a P-256 key (unencrypted PKCS#8) and a
//! certificate `CN=<enclave>` signed by the CA; the governance (encrypted
//! discovery, liveliness and data, signed RTPS, join and read/write access
//! control) and each permissions document are signed by the CA as text-mode
//! detached S/MIME (`openssl smime -sign -text`). `create-enclave` grants
//! the enclave every topic and service, as sros2's default policy does;
//! `create-permission` replaces the grant with one made from a policy file
//! (sros2's policy format 0.2.0).
//!
//! Differences from sros2, on purpose: the documents cover domains
//! 0..=232 unless `--domain-id` narrows them (sros2 writes 0..=230 into the
//! governance and the `ROS_DOMAIN_ID` of the moment into each permission;
//! `haltere fly --graph` uses private domains up to 232); `xi:include`
//! elements of a policy are not expanded; instead every profile always gets
//! what any ROS 2 node needs (see [`ros_node_basics`]).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, Context};
use openssl::asn1::{Asn1Integer, Asn1Time};
use openssl::bn::{BigNum, MsbOption};
use openssl::ec::{EcGroup, EcKey};
use openssl::hash::MessageDigest;
use openssl::nid::Nid;
use openssl::pkcs7::{Pkcs7, Pkcs7Flags};
use openssl::pkey::{PKey, Private};
use openssl::stack::Stack;
use openssl::x509::extension::{BasicConstraints, KeyUsage};
use openssl::x509::{X509Builder, X509NameBuilder, X509};

/// Why a keystore operation failed.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A bad argument or input: a domain id, an enclave name, a policy, a
    /// folder that is not (or already is) a keystore.
    #[error("{0}")]
    Invalid(String),
    /// A file could not be read, written or parsed, or OpenSSL failed.
    #[error(transparent)]
    Failed(#[from] anyhow::Error),
}

impl From<openssl::error::ErrorStack> for Error {
    fn from(e: openssl::error::ErrorStack) -> Self {
        Error::Failed(e.into())
    }
}

pub type Result<T = (), E = Error> = std::result::Result<T, E>;

/// A DDS domain id the documents can name: 0..=232 (DDS port mapping).
pub fn check_domain(d: Option<u16>) -> Result {
    match d {
        Some(d) if d > 232 => Err(Error::Invalid(format!("--domain-id {d}: must be 0..=232"))),
        _ => Ok(()),
    }
}

/// rcl's enclave name rules (those of a namespace): absolute, tokens of
/// `[A-Za-z0-9_]` not starting with a digit, no `//`, no trailing `/`
/// except for `/` itself. `/` is valid for rcl but is the keystore's
/// `enclaves/` folder itself, so it is refused here.
pub fn check_enclave_name(name: &str) -> Result<(), String> {
    let bad = |why: &str| Err(format!("enclave name {name:?} is not valid: {why}"));
    if !name.starts_with('/') {
        return bad("it must be absolute (start with /)");
    }
    if name == "/" {
        return bad("/ is the keystore's enclaves folder itself; name the enclave, e.g. /haltere");
    }
    for token in name[1..].split('/') {
        if token.is_empty() {
            return bad("empty token (// or a trailing /)");
        }
        if !token.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return bad("only letters, digits, _ and / are allowed");
        }
        if token.starts_with(|c: char| c.is_ascii_digit()) {
            return bad("a token must not start with a digit");
        }
    }
    Ok(())
}

fn enclave_dir(keystore: &Path, name: &str) -> PathBuf {
    keystore.join("enclaves").join(name.trim_start_matches('/'))
}

fn write_file(path: &Path, bytes: &[u8], private: bool) -> anyhow::Result<()> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(if private { 0o600 } else { 0o644 })
        .open(path)
        .with_context(|| format!("creating {}", path.display()))?;
    f.write_all(bytes)
        .with_context(|| format!("writing {}", path.display()))
}

/// A relative symlink `link` → `target` (both paths), replacing an old one.
fn symlink(target: &Path, link: &Path) -> anyhow::Result<()> {
    let base = link.parent().unwrap_or(Path::new("."));
    let rel = relative(target, base);
    if link.symlink_metadata().is_ok() {
        std::fs::remove_file(link).with_context(|| format!("replacing {}", link.display()))?;
    }
    std::os::unix::fs::symlink(&rel, link)
        .with_context(|| format!("linking {} -> {}", link.display(), rel.display()))
}

/// `target` relative to the directory `base` (both under the same root).
fn relative(target: &Path, base: &Path) -> PathBuf {
    let t: Vec<_> = target.components().collect();
    let b: Vec<_> = base.components().collect();
    let common = t.iter().zip(&b).take_while(|(x, y)| x == y).count();
    let mut out = PathBuf::new();
    for _ in common..b.len() {
        out.push("..");
    }
    for c in &t[common..] {
        out.push(c);
    }
    out
}

fn p256_key() -> anyhow::Result<PKey<Private>> {
    let group = EcGroup::from_curve_name(Nid::X9_62_PRIME256V1)?;
    Ok(PKey::from_ec_key(EcKey::generate(&group)?)?)
}

fn serial() -> anyhow::Result<Asn1Integer> {
    let mut bn = BigNum::new()?;
    bn.rand(159, MsbOption::MAYBE_ZERO, false)?;
    Ok(bn.to_asn1_integer()?)
}

/// Certificates and documents are valid for ten years, as sros2's.
const VALID_DAYS: u32 = 3650;

fn certificate(
    common_name: &str,
    key: &PKey<Private>,
    issuer: Option<(&X509, &PKey<Private>)>,
) -> anyhow::Result<X509> {
    let mut name = X509NameBuilder::new()?;
    name.append_entry_by_nid(Nid::COMMONNAME, common_name)?;
    let name = name.build();
    let mut b = X509Builder::new()?;
    b.set_version(2)?;
    let serial = serial()?;
    b.set_serial_number(&serial)?;
    b.set_subject_name(&name)?;
    b.set_pubkey(key)?;
    let (from, to) = (
        Asn1Time::days_from_now(0)?,
        Asn1Time::days_from_now(VALID_DAYS)?,
    );
    b.set_not_before(&from)?;
    b.set_not_after(&to)?;
    match issuer {
        None => {
            b.set_issuer_name(&name)?;
            b.append_extension(BasicConstraints::new().critical().ca().pathlen(1).build()?)?;
            b.append_extension(
                KeyUsage::new()
                    .critical()
                    .key_cert_sign()
                    .crl_sign()
                    .digital_signature()
                    .build()?,
            )?;
            b.sign(key, MessageDigest::sha256())?;
        }
        Some((ca, ca_key)) => {
            b.set_issuer_name(ca.subject_name())?;
            b.append_extension(BasicConstraints::new().critical().build()?)?;
            b.sign(ca_key, MessageDigest::sha256())?;
        }
    }
    Ok(b.build())
}

/// `content` signed by the CA as text-mode detached S/MIME, as
/// `openssl smime -sign -text` and sros2 write it.
fn smime_sign(content: &[u8], ca: &X509, ca_key: &PKey<Private>) -> anyhow::Result<Vec<u8>> {
    let flags = Pkcs7Flags::DETACHED | Pkcs7Flags::TEXT;
    let certs = Stack::new()?;
    let p7 = Pkcs7::sign(ca, ca_key, &certs, content, flags)?;
    Ok(p7.to_smime(content, flags)?)
}

struct Keystore {
    root: PathBuf,
    ca: X509,
    ca_key: PKey<Private>,
}

fn open_keystore(root: &Path) -> Result<Keystore> {
    let cert = root.join("public").join("ca.cert.pem");
    let key = root.join("private").join("ca.key.pem");
    if !cert.is_file() || !key.is_file() {
        return Err(Error::Invalid(format!(
            "{} is not a keystore (no {} or {}): run `haltere security create-keystore` first",
            root.display(),
            cert.display(),
            key.display()
        )));
    }
    let ca = X509::from_pem(&std::fs::read(&cert).with_context(|| cert.display().to_string())?)
        .with_context(|| format!("parsing {}", cert.display()))?;
    let ca_key = PKey::private_key_from_pem(
        &std::fs::read(&key).with_context(|| key.display().to_string())?,
    )
    .with_context(|| format!("parsing {}", key.display()))?;
    Ok(Keystore {
        root: root.to_owned(),
        ca,
        ca_key,
    })
}

fn domains_xml(domain_id: Option<u16>, indent: &str) -> String {
    match domain_id {
        Some(d) => format!("{indent}<domains>\n{indent}  <id>{d}</id>\n{indent}</domains>\n"),
        None => format!(
            "{indent}<domains>\n{indent}  <id_range>\n{indent}    <min>0</min>\n{indent}    \
             <max>232</max>\n{indent}  </id_range>\n{indent}</domains>\n"
        ),
    }
}

/// What the governance says; [`Governance::default`] is sros2's default
/// but for the data protection (see `--data-protection`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Governance {
    pub domain_id: Option<u16>,
    pub rtps_protection: String,
    pub data_protection: String,
}

impl Default for Governance {
    fn default() -> Self {
        Governance {
            domain_id: None,
            rtps_protection: "SIGN".into(),
            data_protection: "NONE".into(),
        }
    }
}

/// The domain governance: sros2's default (`policy/defaults/dds/governance.xml`)
/// with the protection kinds of `g`.
pub fn governance_xml(g: &Governance) -> String {
    let (rtps_protection, data_protection) = (&g.rtps_protection, &g.data_protection);
    format!(
        r#"<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
{}      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>{rtps_protection}</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
          <data_protection_kind>{data_protection}</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
"#,
        domains_xml(g.domain_id, "      ")
    )
}

/// Creates the keystore folders, the CA and the signed governance.
pub fn create_keystore(root: &Path, governance: &Governance) -> Result {
    check_domain(governance.domain_id)?;
    if root.join("public").join("ca.cert.pem").exists() {
        return Err(Error::Invalid(format!(
            "{} already holds a keystore (public/ca.cert.pem); remove it or pick another folder",
            root.display()
        )));
    }
    for sub in ["public", "private", "enclaves"] {
        std::fs::create_dir_all(root.join(sub))
            .with_context(|| format!("creating {}", root.join(sub).display()))?;
    }
    let ca_key = p256_key()?;
    let ca = certificate("sros2testCA", &ca_key, None)?;
    let public = root.join("public");
    let private = root.join("private");
    write_file(
        &public.join("ca.cert.pem"),
        &ca.to_pem().map_err(anyhow::Error::from)?,
        false,
    )?;
    write_file(
        &private.join("ca.key.pem"),
        &ca_key
            .private_key_to_pem_pkcs8()
            .map_err(anyhow::Error::from)?,
        true,
    )?;
    for role in ["identity_ca", "permissions_ca"] {
        symlink(
            &public.join("ca.cert.pem"),
            &public.join(format!("{role}.cert.pem")),
        )?;
        symlink(
            &private.join("ca.key.pem"),
            &private.join(format!("{role}.key.pem")),
        )?;
    }
    let gov = governance_xml(governance);
    let enclaves = root.join("enclaves");
    write_file(&enclaves.join("governance.xml"), gov.as_bytes(), false)?;
    write_file(
        &enclaves.join("governance.p7s"),
        &smime_sign(gov.as_bytes(), &ca, &ca_key)?,
        false,
    )?;
    Ok(())
}

/// Creates (or renews) an enclave: key, certificate, links to the CA and
/// the governance, and permissions allowing every topic and service.
pub fn create_enclave(root: &Path, name: &str, domain_id: Option<u16>) -> Result<PathBuf> {
    check_domain(domain_id)?;
    check_enclave_name(name).map_err(Error::Invalid)?;
    let ks = open_keystore(root)?;
    let dir = enclave_dir(root, name);
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let ca_cert = ks.root.join("public").join("ca.cert.pem");
    symlink(&ca_cert, &dir.join("identity_ca.cert.pem"))?;
    symlink(&ca_cert, &dir.join("permissions_ca.cert.pem"))?;
    symlink(
        &ks.root.join("enclaves").join("governance.p7s"),
        &dir.join("governance.p7s"),
    )?;
    let key = p256_key()?;
    let cert = certificate(name, &key, Some((&ks.ca, &ks.ca_key)))?;
    write_file(
        &dir.join("key.pem"),
        &key.private_key_to_pem_pkcs8()
            .map_err(anyhow::Error::from)?,
        true,
    )?;
    write_file(
        &dir.join("cert.pem"),
        &cert.to_pem().map_err(anyhow::Error::from)?,
        false,
    )?;
    let all = Rules {
        allow_publish: vec![
            "rt/*".into(),
            "rq/*".into(),
            "rr/*".into(),
            "ros_discovery_info".into(),
        ],
        allow_subscribe: vec![
            "rt/*".into(),
            "rq/*".into(),
            "rr/*".into(),
            "ros_discovery_info".into(),
        ],
        ..Rules::default()
    };
    write_permissions(root, name, &[all], domain_id)?;
    Ok(dir)
}

/// The DDS topic names one profile allows and denies.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct Rules {
    pub allow_publish: Vec<String>,
    pub allow_subscribe: Vec<String>,
    pub deny_publish: Vec<String>,
    pub deny_subscribe: Vec<String>,
}

fn criteria(tag: &str, topics: &[String], out: &mut String) {
    if topics.is_empty() {
        return;
    }
    let _ = writeln!(out, "        <{tag}>\n          <topics>");
    for t in topics {
        let _ = writeln!(out, "            <topic>{}</topic>", xml_escape(t));
    }
    let _ = writeln!(out, "          </topics>\n        </{tag}>");
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A UTC instant as `YYYY-MM-DDTHH:MM:SS` (the permissions' validity).
fn xsd_datetime(unix_s: i64) -> String {
    let days = unix_s.div_euclid(86_400);
    let secs = unix_s.rem_euclid(86_400);
    // Howard Hinnant's civil_from_days.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}",
        secs / 3600,
        secs / 60 % 60,
        secs % 60
    )
}

/// The permissions document of one enclave: one grant for `CN=<name>`,
/// deny rules first, then one allow rule per profile, default DENY.
pub fn permissions_xml(name: &str, rules: &[Rules], domain_id: Option<u16>, now_s: i64) -> String {
    let domains = domains_xml(domain_id, "        ");
    let mut body = String::new();
    for r in rules {
        if r.deny_publish.is_empty() && r.deny_subscribe.is_empty() {
            continue;
        }
        body.push_str("      <deny_rule>\n");
        body.push_str(&domains);
        criteria("publish", &r.deny_publish, &mut body);
        criteria("subscribe", &r.deny_subscribe, &mut body);
        body.push_str("      </deny_rule>\n");
    }
    for r in rules {
        if r.allow_publish.is_empty() && r.allow_subscribe.is_empty() {
            continue;
        }
        body.push_str("      <allow_rule>\n");
        body.push_str(&domains);
        criteria("publish", &r.allow_publish, &mut body);
        criteria("subscribe", &r.allow_subscribe, &mut body);
        body.push_str("      </allow_rule>\n");
    }
    let name = xml_escape(name);
    format!(
        r#"<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd">
  <permissions>
    <grant name="{name}">
      <subject_name>CN={name}</subject_name>
      <validity>
        <not_before>{}</not_before>
        <not_after>{}</not_after>
      </validity>
{body}      <default>DENY</default>
    </grant>
  </permissions>
</dds>
"#,
        xsd_datetime(now_s),
        xsd_datetime(now_s + i64::from(VALID_DAYS) * 86_400)
    )
}

fn write_permissions(root: &Path, name: &str, rules: &[Rules], domain_id: Option<u16>) -> Result {
    let ks = open_keystore(root)?;
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_err(|e| anyhow!("clock before 1970: {e}"))?
        .as_secs() as i64;
    let xml = permissions_xml(name, rules, domain_id, now);
    let dir = enclave_dir(root, name);
    write_file(&dir.join("permissions.xml"), xml.as_bytes(), false)?;
    write_file(
        &dir.join("permissions.p7s"),
        &smime_sign(xml.as_bytes(), &ks.ca, &ks.ca_key)?,
        false,
    )?;
    Ok(())
}

/// Replaces the permissions of enclave `name` with those its profiles in
/// the policy file `policy` (sros2's format 0.2.0) grant; returns how many
/// profiles the enclave has there.
pub fn create_permission(
    root: &Path,
    name: &str,
    policy: &Path,
    domain_id: Option<u16>,
) -> Result<usize> {
    check_domain(domain_id)?;
    check_enclave_name(name).map_err(Error::Invalid)?;
    open_keystore(root)?;
    let text = std::fs::read_to_string(policy)
        .with_context(|| format!("reading the policy {}", policy.display()))?;
    let parsed = Policy::parse(&text)
        .map_err(|e| Error::Invalid(format!("policy {}: {e}", policy.display())))?;
    let profiles = parsed.enclave(name).ok_or_else(|| {
        Error::Invalid(format!(
            "policy {} has no <enclave path=\"{}\"> (it has: {})",
            policy.display(),
            name,
            parsed
                .enclaves
                .iter()
                .map(|e| e.path.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ))
    })?;
    let dir = enclave_dir(root, name);
    if !dir.join("cert.pem").is_file() {
        return Err(Error::Invalid(format!(
            "enclave {} does not exist in {} (no {}): run create-enclave first",
            name,
            root.display(),
            dir.join("cert.pem").display()
        )));
    }
    let rules = profiles.iter().map(Profile::rules).collect::<Vec<_>>();
    write_permissions(root, name, &rules, domain_id)?;
    Ok(profiles.len())
}

/// An sros2 policy (format 0.2.0): enclaves, each with node profiles.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Policy {
    pub enclaves: Vec<PolicyEnclave>,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PolicyEnclave {
    pub path: String,
    pub profiles: Vec<Profile>,
}

/// One node's profile: `<profile ns="/" node="fly_plant">` with its
/// `<topics publish|subscribe="ALLOW|DENY">` and `<services reply|request=…>`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Profile {
    pub ns: String,
    pub node: String,
    /// (fully qualified topic, publish, allow) for each topic × permission.
    pub topics: Vec<(String, Access, bool)>,
    /// (fully qualified service, access, allow).
    pub services: Vec<(String, Access, bool)>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// Topic publish / service reply (server).
    Publish,
    /// Topic subscribe / service request (client).
    Subscribe,
}

impl Profile {
    /// The node's fully qualified name.
    pub fn fqn(&self) -> String {
        let ns = self.ns.trim_end_matches('/');
        format!("{ns}/{}", self.node)
    }

    /// A name of this profile made absolute: `/x` stays, `~/x` (or `~x`)
    /// is under the node's name, `x` is under its namespace.
    fn resolve(&self, name: &str) -> String {
        if let Some(rest) = name.strip_prefix('~') {
            format!("{}/{}", self.fqn(), rest.trim_start_matches('/'))
        } else if name.starts_with('/') {
            name.to_owned()
        } else {
            format!("{}/{name}", self.ns.trim_end_matches('/'))
        }
    }

    /// The DDS topic names this profile grants (and denies), with what
    /// every ROS 2 node needs added ([`ros_node_basics`]).
    pub fn rules(&self) -> Rules {
        let mut r = ros_node_basics(&self.fqn());
        for (t, access, allow) in &self.topics {
            let dds = format!("rt{t}");
            match (access, allow) {
                (Access::Publish, true) => r.allow_publish.push(dds),
                (Access::Subscribe, true) => r.allow_subscribe.push(dds),
                (Access::Publish, false) => r.deny_publish.push(dds),
                (Access::Subscribe, false) => r.deny_subscribe.push(dds),
            }
        }
        for (s, access, allow) in &self.services {
            let (rq, rr) = (format!("rq{s}Request"), format!("rr{s}Reply"));
            // A server reads requests and writes replies; a client the reverse.
            let (publish, subscribe) = match access {
                Access::Publish => (rr, rq),
                Access::Subscribe => (rq, rr),
            };
            if *allow {
                r.allow_publish.push(publish);
                r.allow_subscribe.push(subscribe);
            } else {
                r.deny_publish.push(publish);
                r.deny_subscribe.push(subscribe);
            }
        }
        for v in [
            &mut r.allow_publish,
            &mut r.allow_subscribe,
            &mut r.deny_publish,
            &mut r.deny_subscribe,
        ] {
            let mut seen = std::collections::HashSet::new();
            v.retain(|t| seen.insert(t.clone()));
        }
        r
    }
}

/// The parameter services every node serves (rcl and ros2-client).
pub const PARAMETER_SERVICES: [&str; 6] = [
    "describe_parameters",
    "get_parameter_types",
    "get_parameters",
    "list_parameters",
    "set_parameters",
    "set_parameters_atomically",
];

/// What any ROS 2 node (rcl's, or ros2-client's) uses whatever its job, and
/// what sros2's `common/node.xml` and its XSLT grant: `ros_discovery_info`
/// both ways, `/rosout` and `/parameter_events` out (the latter in as
/// well), `/clock` in, and its own parameter services (and rcl's logger
/// level services) as a server.
pub fn ros_node_basics(fqn: &str) -> Rules {
    let mut r = Rules {
        allow_publish: vec![
            "ros_discovery_info".into(),
            "rt/rosout".into(),
            "rt/parameter_events".into(),
        ],
        allow_subscribe: vec![
            "ros_discovery_info".into(),
            "rt/clock".into(),
            "rt/parameter_events".into(),
        ],
        ..Rules::default()
    };
    for s in PARAMETER_SERVICES
        .iter()
        .chain(&["get_logger_levels", "set_logger_levels"])
    {
        r.allow_subscribe.push(format!("rq{fqn}/{s}Request"));
        r.allow_publish.push(format!("rr{fqn}/{s}Reply"));
    }
    r
}

fn allow_attr(node: roxmltree::Node, attr: &str) -> Result<Option<bool>, String> {
    match node.attribute(attr) {
        None => Ok(None),
        Some("ALLOW") => Ok(Some(true)),
        Some("DENY") => Ok(Some(false)),
        Some(other) => Err(format!(
            "<{} {attr}=\"{other}\">: expected ALLOW or DENY",
            node.tag_name().name()
        )),
    }
}

fn elements<'a, 'i>(
    node: roxmltree::Node<'a, 'i>,
    tag: &'static str,
) -> impl Iterator<Item = roxmltree::Node<'a, 'i>> {
    node.children()
        .filter(move |c| c.is_element() && c.tag_name().name() == tag)
}

impl Policy {
    /// Parses a policy: `<policy><enclaves><enclave path><profiles>
    /// <profile ns node>` with `<topics>`/`<topic>` and `<services>`/
    /// `<service>`. `<actions>` are refused (no haltere node uses one);
    /// `xi:include` is skipped (the basics it would bring are always
    /// granted).
    pub fn parse(text: &str) -> Result<Policy, String> {
        let doc = roxmltree::Document::parse(text).map_err(|e| format!("not XML: {e}"))?;
        let root = doc.root_element();
        if root.tag_name().name() != "policy" {
            return Err(format!(
                "root element <{}>: expected <policy>",
                root.tag_name().name()
            ));
        }
        let mut enclaves = Vec::new();
        for e in elements(root, "enclaves").flat_map(|n| elements(n, "enclave")) {
            let path = e
                .attribute("path")
                .ok_or("<enclave> without a path attribute")?
                .to_owned();
            check_enclave_name(&path)?;
            let mut profiles = Vec::new();
            for p in elements(e, "profiles").flat_map(|n| elements(n, "profile")) {
                let mut prof = Profile {
                    ns: p.attribute("ns").unwrap_or("/").to_owned(),
                    node: p
                        .attribute("node")
                        .ok_or_else(|| format!("<profile> of {path} without a node attribute"))?
                        .to_owned(),
                    ..Profile::default()
                };
                if !prof.ns.starts_with('/') {
                    return Err(format!("profile {}: ns must be absolute", prof.node));
                }
                for c in p.children().filter(|c| c.is_element()) {
                    let (is_topic, item, attrs): (_, _, [(&str, Access); 2]) =
                        match c.tag_name().name() {
                            "topics" => (
                                true,
                                "topic",
                                [
                                    ("publish", Access::Publish),
                                    ("subscribe", Access::Subscribe),
                                ],
                            ),
                            "services" => (
                                false,
                                "service",
                                [("reply", Access::Publish), ("request", Access::Subscribe)],
                            ),
                            "include" => continue,
                            other => {
                                return Err(format!(
                                "profile {}: <{other}> is not supported (topics and services are)",
                                prof.fqn()
                            ))
                            }
                        };
                    let mut modes = Vec::new();
                    for (attr, access) in attrs {
                        if let Some(allow) = allow_attr(c, attr)? {
                            modes.push((access, allow));
                        }
                    }
                    if modes.is_empty() {
                        return Err(format!(
                            "profile {}: <{}> names no permission ({} or {})",
                            prof.fqn(),
                            c.tag_name().name(),
                            attrs[0].0,
                            attrs[1].0
                        ));
                    }
                    let mut names = Vec::new();
                    for t in elements(c, item) {
                        let name = t.text().unwrap_or("").trim();
                        if name.is_empty() {
                            return Err(format!("profile {}: empty <{item}>", prof.fqn()));
                        }
                        names.push(prof.resolve(name));
                    }
                    let list = if is_topic {
                        &mut prof.topics
                    } else {
                        &mut prof.services
                    };
                    for n in names {
                        for &(access, allow) in &modes {
                            list.push((n.clone(), access, allow));
                        }
                    }
                }
                profiles.push(prof);
            }
            enclaves.push(PolicyEnclave { path, profiles });
        }
        if enclaves.is_empty() {
            return Err("the policy has no <enclaves><enclave>".to_owned());
        }
        Ok(Policy { enclaves })
    }

    /// The profiles of enclave `path`.
    pub fn enclave(&self, path: &str) -> Option<&[Profile]> {
        self.enclaves
            .iter()
            .find(|e| e.path == path)
            .map(|e| e.profiles.as_slice())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const POLICY: &str = r#"<?xml version="1.0" encoding="UTF-8"?>
<policy version="0.2.0" xmlns:xi="http://www.w3.org/2001/XInclude">
  <enclaves>
    <enclave path="/demo/talker">
      <profiles>
        <profile ns="/robot" node="talker">
          <xi:include href="common/node.xml" parse="xml" xpointer="xpointer(/profile/*)"/>
          <topics publish="ALLOW"><topic>chatter</topic><topic>/abs</topic></topics>
          <topics subscribe="ALLOW" publish="DENY"><topic>~private</topic></topics>
          <services request="ALLOW"><service>/add</service></services>
        </profile>
      </profiles>
    </enclave>
  </enclaves>
</policy>"#;

    #[test]
    fn a_policy_becomes_dds_topic_rules() {
        let p = Policy::parse(POLICY).unwrap();
        let prof = &p.enclave("/demo/talker").unwrap()[0];
        assert_eq!(prof.fqn(), "/robot/talker");
        let r = prof.rules();
        for t in ["rt/robot/chatter", "rt/abs", "rq/addRequest", "rt/rosout"] {
            assert!(r.allow_publish.contains(&t.to_owned()), "{t}: {r:?}");
        }
        for t in [
            "rt/robot/talker/private",
            "rr/addReply",
            "rt/clock",
            "ros_discovery_info",
            "rq/robot/talker/get_parametersRequest",
        ] {
            assert!(r.allow_subscribe.contains(&t.to_owned()), "{t}: {r:?}");
        }
        assert!(r
            .allow_publish
            .contains(&"rr/robot/talker/set_parametersReply".to_owned()));
        assert_eq!(r.deny_publish, ["rt/robot/talker/private"]);
        assert!(!r
            .allow_publish
            .contains(&"rt/robot/talker/private".to_owned()));
    }

    #[test]
    fn bad_policies_are_refused_with_a_reason() {
        let cases = [
            ("<nope/>", "expected <policy>"),
            ("<policy><enclaves/></policy>", "no <enclaves>"),
            (
                r#"<policy><enclaves><enclave path="rel"/></enclaves></policy>"#,
                "absolute",
            ),
            (
                r#"<policy><enclaves><enclave path="/a"><profiles><profile node="n"><topics publish="MAYBE"><topic>x</topic></topics></profile></profiles></enclave></enclaves></policy>"#,
                "ALLOW or DENY",
            ),
            (
                r#"<policy><enclaves><enclave path="/a"><profiles><profile node="n"><actions call="ALLOW"><action>x</action></actions></profile></profiles></enclave></enclaves></policy>"#,
                "<actions> is not supported",
            ),
        ];
        for (xml, want) in cases {
            let e = Policy::parse(xml).unwrap_err();
            assert!(e.contains(want), "{xml}: {e}");
        }
    }

    #[test]
    fn enclave_names_follow_rcl() {
        for ok in ["/a", "/haltere/fly_plant", "/_x/y2"] {
            assert!(check_enclave_name(ok).is_ok(), "{ok}");
        }
        for bad in ["a", "/", "/a/", "//a", "/a-b", "/1a", "/a/ b"] {
            assert!(check_enclave_name(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn dates_are_xsd() {
        assert_eq!(xsd_datetime(0), "1970-01-01T00:00:00");
        assert_eq!(xsd_datetime(951_782_400), "2000-02-29T00:00:00");
        assert_eq!(xsd_datetime(1_700_000_000), "2023-11-14T22:13:20");
    }

    /// The keystore's files are where sros2 puts them, and its signatures
    /// verify with OpenSSL against the CA.
    #[test]
    fn keystore_enclave_and_permission_files() {
        let tmp = tempfile::tempdir().unwrap();
        let ks = tmp.path().join("ks");
        create_keystore(&ks, &Governance::default()).unwrap();
        assert!(
            create_keystore(&ks, &Governance::default()).is_err(),
            "a second keystore over the first"
        );
        let dir = create_enclave(&ks, "/demo/talker", None).unwrap();
        for f in [
            "identity_ca.cert.pem",
            "cert.pem",
            "key.pem",
            "permissions_ca.cert.pem",
            "governance.p7s",
            "permissions.p7s",
        ] {
            assert!(dir.join(f).is_file(), "{f}");
        }
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(dir.join("key.pem"))
            .unwrap()
            .permissions()
            .mode();
        assert_eq!(mode & 0o077, 0, "key.pem readable by others: {mode:o}");
        let ca = X509::from_pem(&std::fs::read(ks.join("public/ca.cert.pem")).unwrap()).unwrap();
        let cert = X509::from_pem(&std::fs::read(dir.join("cert.pem")).unwrap()).unwrap();
        assert!(cert.verify(&ca.public_key().unwrap()).unwrap());
        let cn = cert
            .subject_name()
            .entries_by_nid(Nid::COMMONNAME)
            .next()
            .unwrap()
            .data()
            .to_string();
        assert_eq!(cn.unwrap(), "/demo/talker");

        let policy = tmp.path().join("policy.xml");
        std::fs::write(&policy, POLICY).unwrap();
        assert!(
            matches!(
                create_permission(&ks, "/demo/other", &policy, Some(7)),
                Err(Error::Invalid(_))
            ),
            "an enclave the policy does not name"
        );
        assert_eq!(
            create_permission(&ks, "/demo/talker", &policy, Some(7)).unwrap(),
            1,
            "the policy's one profile of /demo/talker"
        );
        let xml = std::fs::read_to_string(dir.join("permissions.xml")).unwrap();
        assert!(xml.contains("<topic>rt/robot/chatter</topic>"), "{xml}");
        assert!(xml.contains("<id>7</id>"), "{xml}");
        assert!(xml.contains("<subject_name>CN=/demo/talker</subject_name>"));

        for doc in [
            dir.join("permissions.p7s"),
            ks.join("enclaves/governance.p7s"),
        ] {
            let smime = std::fs::read(&doc).unwrap();
            let (p7, content) = Pkcs7::from_smime(&smime).unwrap();
            let mut store = openssl::x509::store::X509StoreBuilder::new().unwrap();
            store.add_cert(ca.clone()).unwrap();
            let store = store.build();
            let mut out = Vec::new();
            p7.verify(
                &Stack::new().unwrap(),
                &store,
                content.as_deref(),
                Some(&mut out),
                Pkcs7Flags::TEXT,
            )
            .unwrap_or_else(|e| panic!("{}: {e}", doc.display()));
            assert!(
                String::from_utf8_lossy(&out).contains("<dds"),
                "{}",
                doc.display()
            );
        }
    }
}
