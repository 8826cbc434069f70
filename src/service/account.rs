//! Who pays for a request's work. Every call that may do heavy work gets
//! an [`Account`]: its caller, whose share of the work [`pool`] the work
//! takes, and a [`WorkBudget`] that every map it computes spends, so that
//! whatever one request asks for (64 opponents, each on a map of its own),
//! it cannot hold the pool for long.
//!
//! The caller is the token when auth is on, else the peer's address
//! without its port: a client cannot multiply itself by opening more
//! connections. A stream's every batch or situation is a request of its
//! own, with a budget of its own.
//!
//! [`pool`]: super::pool

use std::fmt;
use std::net::IpAddr;

use tonic::Request;

use super::auth::Caller;
use super::error::ServiceError;
use crate::control::WorkBudget;
use crate::digest::Digest;

/// Whose work it is, for the limits per caller.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum CallerId {
    /// A bearer token, by its SHA-256.
    Token(Digest),
    /// A peer without a token (the server runs without `--tokens`).
    Peer(IpAddr),
    /// The server's own work: the samples it imports and builds at start.
    Server,
    /// A call that came with neither (a handler called in process).
    Unknown,
}

impl CallerId {
    /// Who sent `request`: the token the auth layer admitted, else the
    /// peer's address.
    pub fn of<T>(request: &Request<T>) -> Self {
        if let Some(caller) = request.extensions().get::<Caller>() {
            return Self::Token(caller.token);
        }
        request.remote_addr().map_or(Self::Unknown, |addr| Self::Peer(addr.ip()))
    }
}

impl fmt::Display for CallerId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            // Enough of the hash to tell tokens apart, not the whole file line.
            Self::Token(hash) => write!(f, "the token sha256:{}…", &hash.hex()[..12]),
            Self::Peer(ip) => write!(f, "peer {ip}"),
            Self::Server => f.write_str("the server"),
            Self::Unknown => f.write_str("an unknown caller"),
        }
    }
}

/// What one request's work is charged to: its caller's places in the pool
/// and its budget. It ends with the request (and logs what the request
/// spent, at debug level).
#[derive(Debug)]
pub struct Account {
    pub caller: CallerId,
    pub budget: WorkBudget,
}

impl Account {
    /// A request of `caller` that may spend `limit` units of work.
    pub fn new(caller: CallerId, limit: u64) -> Self {
        Self { caller, budget: WorkBudget::new(limit) }
    }

    /// The refusal of a request that spent past its budget.
    pub fn over_budget(&self) -> ServiceError {
        ServiceError::OverBudget { limit: self.budget.limit(), spent: self.budget.spent() }
    }
}

impl Drop for Account {
    fn drop(&mut self) {
        let spent = self.budget.spent();
        if spent > 0 {
            tracing::debug!(caller = %self.caller, work = spent, limit = self.budget.limit(), "request's work");
        }
    }
}
