//! The DDS domain id.
//!
//! ros2-client 0.12's `Context::new()` always joins domain 0; rcl reads
//! `ROS_DOMAIN_ID`. We read it ourselves and pass it to
//! `ContextOptions::domain_id`.

/// Largest domain id ROS 2 accepts (rmw: 232 with the default port mapping).
pub const MAX_DOMAIN_ID: u16 = 232;

/// Why `ROS_DOMAIN_ID` is unusable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DomainIdError {
    #[error("ROS_DOMAIN_ID={0:?} is not a whole number")]
    NotANumber(String),
    #[error("ROS_DOMAIN_ID={0} is out of the range 0..=232 that ROS 2 allows")]
    OutOfRange(u64),
    #[error("ROS_DOMAIN_ID is not valid unicode")]
    NotUnicode,
}

/// Parses a `ROS_DOMAIN_ID` value; empty means 0, as in rcl.
pub fn parse_domain_id(s: &str) -> Result<u16, DomainIdError> {
    let t = s.trim();
    if t.is_empty() {
        return Ok(0);
    }
    let id: u64 = t
        .parse()
        .map_err(|_| DomainIdError::NotANumber(s.to_owned()))?;
    if id > u64::from(MAX_DOMAIN_ID) {
        return Err(DomainIdError::OutOfRange(id));
    }
    Ok(id as u16)
}

/// `ROS_DOMAIN_ID` from the environment, 0 when unset.
pub fn domain_id_from_env() -> Result<u16, DomainIdError> {
    match std::env::var("ROS_DOMAIN_ID") {
        Err(std::env::VarError::NotPresent) => Ok(0),
        Err(std::env::VarError::NotUnicode(_)) => Err(DomainIdError::NotUnicode),
        Ok(s) => parse_domain_id(&s),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn domain_ids_are_validated() {
        assert_eq!(parse_domain_id(""), Ok(0));
        assert_eq!(parse_domain_id(" 42 "), Ok(42));
        assert_eq!(parse_domain_id("232"), Ok(232));
        assert_eq!(parse_domain_id("233"), Err(DomainIdError::OutOfRange(233)));
        assert!(matches!(
            parse_domain_id("-1"),
            Err(DomainIdError::NotANumber(_))
        ));
        assert!(matches!(
            parse_domain_id("seven"),
            Err(DomainIdError::NotANumber(_))
        ));
    }
}
