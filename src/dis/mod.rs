//! The DIS gateway (IEEE 1278.1): military simulations broadcast every
//! entity as Entity State PDUs on UDP; the gateway keeps the ones whose
//! type maps to one of our classes as live actors, so that a query can
//! name an entity instead of spelling out its pose and motion.
//!
//! Data flows: [`gateway`] receives datagrams on a tokio UDP socket;
//! [`pdu`] checks each PDU and decodes it with `dis-rs`; [`rules`] maps its
//! entity type to a class; [`table`] keeps the entities (bounded), expires
//! the silent ones and tells watchers; at query time [`reckon`]
//! extrapolates an entity to now and [`geodesy`] takes it from ECEF into
//! the site's east-north-up frame. [`send`] writes Entity State PDUs, for
//! the command line's sender and the tests.
//!
//! Nothing here knows gRPC: the service's `EntityService` and the query
//! handlers read the [`Entities`] handle.

pub mod gateway;
pub mod geodesy;
pub mod pdu;
pub mod reckon;
pub mod rules;
pub mod send;
pub mod table;

pub use gateway::{Gateway, GatewayConfig};
pub use geodesy::{Geodetic, LocalFrame};
pub use pdu::PduResult;
pub use rules::{Actor, EntityType, Rule, RuleError, Rules};
pub use table::{Change, Entities, EntitySnapshot, Missing, Removal, TableConfig};

use std::fmt;
use std::str::FromStr;

/// A DIS entity id, `site:application:entity`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct EntityId {
    pub site: u16,
    pub application: u16,
    pub entity: u16,
}

impl fmt::Display for EntityId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}:{}", self.site, self.application, self.entity)
    }
}

/// An entity id that does not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0:?} is not a DIS entity id (site:application:entity, each 0–65535)")]
pub struct BadEntityId(pub String);

impl FromStr for EntityId {
    type Err = BadEntityId;

    fn from_str(s: &str) -> Result<Self, BadEntityId> {
        let bad = || BadEntityId(s.to_string());
        let mut parts = s.trim().split(':').map(|p| p.parse::<u16>().map_err(|_| bad()));
        let (Some(site), Some(application), Some(entity), None) =
            (parts.next(), parts.next(), parts.next(), parts.next())
        else {
            return Err(bad());
        };
        Ok(Self { site: site?, application: application?, entity: entity? })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entity_ids_parse_and_print() {
        let id: EntityId = "1:3101:42".parse().unwrap();
        assert_eq!(id, EntityId { site: 1, application: 3101, entity: 42 });
        assert_eq!(id.to_string(), "1:3101:42");
        for bad in ["", "1:2", "1:2:3:4", "1:2:x", "1:2:65536", "-1:2:3"] {
            assert!(bad.parse::<EntityId>().is_err(), "{bad}");
        }
    }
}
