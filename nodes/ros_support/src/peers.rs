//! `ROS_STATIC_PEERS`, honoured as rcl does, for RustDDS.
//!
//! rcl (Iron and later) splits `ROS_STATIC_PEERS` at `;`, skips empty
//! entries, and hands each one (an IP address or a host name) to the rmw,
//! which adds it to discovery as a unicast peer: Fast DDS makes it an initial
//! peer on the SPDP well-known unicast ports of the first participant ids of
//! that host. ros2-client knows nothing of the variable. We resolve each entry
//! to its IPv4 addresses and give the RustDDS participant the SPDP unicast
//! port of participant ids `0..PEER_PARTICIPANT_IDS` on each
//! (`DomainParticipantBuilder::static_discovery_peers`, an option of our
//! vendored rustdds, `vendor/rustdds/HALTERE.md`), so it announces itself
//! there as well as to the multicast group. The peer then learns our unicast
//! locators from that announcement.
//!
//! Static peers work whatever the discovery range (rcl ignores them only
//! under `OFF`, which we refuse anyway). A malformed entry is an error naming
//! the variable and the entry.

use std::net::{IpAddr, SocketAddr, ToSocketAddrs};

/// Participant ids tried on each static peer: the SPDP unicast ports of ids
/// `0..12` (Fast DDS tries 0..4 by default; a haltere graph on one host has
/// five nodes and a collector or recorder).
pub const PEER_PARTICIPANT_IDS: u16 = 12;

/// Longest entry rcl accepts (`RMW_DISCOVERY_OPTIONS_STATIC_PEERS_MAX_LENGTH`).
pub const MAX_PEER_LENGTH: usize = 256;

/// Why `ROS_STATIC_PEERS` is unusable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum StaticPeersError {
    #[error("ROS_STATIC_PEERS entry {0:?} is not an IP address or host name")]
    Malformed(String),
    #[error("ROS_STATIC_PEERS entry {0:?} is longer than {MAX_PEER_LENGTH} characters")]
    TooLong(String),
    #[error("ROS_STATIC_PEERS entry {0:?} does not resolve to an IPv4 address: {1}")]
    Unresolved(String, String),
    #[error("ROS_STATIC_PEERS entry {0:?} is IPv6; RustDDS discovery here is IPv4 only")]
    Ipv6(String),
    #[error("ROS_STATIC_PEERS is not valid unicode")]
    NotUnicode,
}

/// A static peer as written: an address, or a name to resolve.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Peer {
    Address(IpAddr),
    Host(String),
}

/// Splits a `ROS_STATIC_PEERS` value as rcl does (`;`, empty entries and
/// surrounding blanks skipped) and checks each entry's form. Unlike rcl,
/// which skips an entry that is too long with a warning, we refuse it.
pub fn parse_static_peers(value: &str) -> Result<Vec<Peer>, StaticPeersError> {
    let mut peers = Vec::new();
    for entry in value.split(';').map(str::trim).filter(|e| !e.is_empty()) {
        if entry.len() > MAX_PEER_LENGTH {
            return Err(StaticPeersError::TooLong(entry.to_owned()));
        }
        if let Ok(ip) = entry.parse::<IpAddr>() {
            if ip.is_ipv6() {
                return Err(StaticPeersError::Ipv6(entry.to_owned()));
            }
            peers.push(Peer::Address(ip));
            continue;
        }
        if !is_host_name(entry) {
            return Err(StaticPeersError::Malformed(entry.to_owned()));
        }
        peers.push(Peer::Host(entry.to_owned()));
    }
    Ok(peers)
}

/// RFC 1123 host name: dot-separated labels of letters, digits and inner
/// hyphens, each 1–63 characters. A dotted quad that did not parse as an
/// address (`10.77.0.300`) is refused, not looked up.
fn is_host_name(s: &str) -> bool {
    let labels: Vec<&str> = s.strip_suffix('.').unwrap_or(s).split('.').collect();
    let all_numeric = labels
        .iter()
        .all(|l| !l.is_empty() && l.bytes().all(|b| b.is_ascii_digit()));
    !all_numeric
        && labels.iter().all(|l| {
            !l.is_empty()
                && l.len() <= 63
                && l.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-')
                && !l.starts_with('-')
                && !l.ends_with('-')
        })
}

/// The SPDP well-known unicast port of `participant_id` on `domain_id`
/// (RTPS 2.5 §9.6.2.3: `PB + DG·domain + d1 + PG·id`, 7400, 250, 10, 2).
pub fn spdp_unicast_port(domain_id: u16, participant_id: u16) -> u16 {
    7400 + 250 * domain_id + 10 + 2 * participant_id
}

/// The SPDP destinations for `peers` on `domain_id`: each IPv4 address of
/// each peer (names resolved now) at the ports of participant ids
/// `0..PEER_PARTICIPANT_IDS`.
pub fn spdp_destinations(
    peers: &[Peer],
    domain_id: u16,
) -> Result<Vec<SocketAddr>, StaticPeersError> {
    let mut addrs: Vec<IpAddr> = Vec::new();
    for p in peers {
        match p {
            Peer::Address(ip) => addrs.push(*ip),
            Peer::Host(name) => {
                let found: Vec<IpAddr> = (name.as_str(), 0)
                    .to_socket_addrs()
                    .map_err(|e| StaticPeersError::Unresolved(name.clone(), e.to_string()))?
                    .map(|a| a.ip())
                    .filter(IpAddr::is_ipv4)
                    .collect();
                if found.is_empty() {
                    return Err(StaticPeersError::Unresolved(
                        name.clone(),
                        "no IPv4 address".to_owned(),
                    ));
                }
                addrs.extend(found);
            }
        }
    }
    let mut seen = std::collections::BTreeSet::new();
    addrs.retain(|a| seen.insert(*a));
    Ok(addrs
        .iter()
        .flat_map(|ip| {
            (0..PEER_PARTICIPANT_IDS)
                .map(move |id| SocketAddr::new(*ip, spdp_unicast_port(domain_id, id)))
        })
        .collect())
}

/// The static peers of the environment (`ROS_STATIC_PEERS`; unset: none).
pub fn static_peers_from_env() -> Result<Vec<Peer>, StaticPeersError> {
    match std::env::var("ROS_STATIC_PEERS") {
        Err(std::env::VarError::NotPresent) => Ok(Vec::new()),
        Err(std::env::VarError::NotUnicode(_)) => Err(StaticPeersError::NotUnicode),
        Ok(s) => parse_static_peers(&s),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entries_split_as_rcl_does() {
        assert_eq!(parse_static_peers(""), Ok(vec![]));
        assert_eq!(parse_static_peers(" ; ;"), Ok(vec![]));
        assert_eq!(
            parse_static_peers("10.77.0.2; robot-1.local ;;192.168.1.7;"),
            Ok(vec![
                Peer::Address("10.77.0.2".parse().unwrap()),
                Peer::Host("robot-1.local".to_owned()),
                Peer::Address("192.168.1.7".parse().unwrap()),
            ])
        );
        assert_eq!(
            parse_static_peers("localhost"),
            Ok(vec![Peer::Host("localhost".to_owned())])
        );
    }

    #[test]
    fn malformed_entries_are_named() {
        for bad in [
            "10.77.0.300",
            "10.77.0.2:7410",
            "10.77.0.2,10.77.0.3",
            "robot 1",
            "-robot",
            "a..b",
            "tcp://10.0.0.1",
        ] {
            let e = parse_static_peers(&format!("10.77.0.1;{bad}")).unwrap_err();
            assert_eq!(e, StaticPeersError::Malformed(bad.to_owned()), "{bad}");
            assert!(e.to_string().contains("ROS_STATIC_PEERS"), "{e}");
            assert!(e.to_string().contains(bad), "{e}");
        }
        let long = "a".repeat(MAX_PEER_LENGTH + 1);
        assert_eq!(
            parse_static_peers(&long),
            Err(StaticPeersError::TooLong(long.clone()))
        );
        assert_eq!(
            parse_static_peers("::1"),
            Err(StaticPeersError::Ipv6("::1".to_owned()))
        );
    }

    #[test]
    fn destinations_cover_the_first_participant_ids() {
        let peers = parse_static_peers("10.77.0.2;10.77.0.2;127.0.0.1").unwrap();
        let d = spdp_destinations(&peers, 140).unwrap();
        // Duplicates collapse; 12 ports per host.
        assert_eq!(d.len(), 2 * PEER_PARTICIPANT_IDS as usize);
        assert_eq!(d[0], "10.77.0.2:42410".parse().unwrap());
        assert_eq!(d[1], "10.77.0.2:42412".parse().unwrap());
        assert_eq!(d[12], "127.0.0.1:42410".parse().unwrap());
        // Domain 0, id 0: the well-known 7410 every DDS uses.
        assert_eq!(spdp_unicast_port(0, 0), 7410);
        assert_eq!(spdp_unicast_port(232, 11), 7400 + 58000 + 10 + 22);
    }

    #[test]
    fn names_resolve_or_fail_with_the_entry() {
        let d = spdp_destinations(&[Peer::Host("localhost".to_owned())], 0).unwrap();
        assert!(d.contains(&"127.0.0.1:7410".parse().unwrap()), "{d:?}");
        let e = spdp_destinations(&[Peer::Host("no-such-host.invalid".to_owned())], 0).unwrap_err();
        assert!(
            matches!(&e, StaticPeersError::Unresolved(n, _) if n == "no-such-host.invalid"),
            "{e}"
        );
    }
}
