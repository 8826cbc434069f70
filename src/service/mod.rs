//! The gRPC service (DESIGN.md §5): ClipService, GraphService,
//! CostMapService, QueryService, WorldService and EntityService over the
//! library, with the store beneath (and the DIS gateway's table beside).
//!
//! Data flows one way: [`server`] checks the caller's token ([`auth`]),
//! then routes the call to its handler ([`clips`], [`graphs`],
//! [`costmaps`], [`queries`] with [`reach`], [`worlds`], [`entities`] (which
//! also turns a query's DIS entity id into an actor); [`validation`] for
//! `ValidateClass`'s work), which turns the request into library types
//! ([`convert`]; a path-cost batch's rows or columns in
//! [`path_batch`]), opens its [`account`] (its caller's share of the pool,
//! its work budget), asks the [`engine`] (store, built graphs, [`cache`],
//! single [`flight`]s on the work [`pool`]) and answers through
//! [`describe`] and [`stream`] ([`capability`] gathers a report's maps
//! through the engine). Errors become statuses in [`error`] only;
//! [`observe`] counts, logs and ids every call.

pub mod account;
pub mod auth;
pub mod cache;
pub mod capability;
pub mod classes;
pub mod clips;
pub mod convert;
pub mod costmaps;
pub mod describe;
pub mod engine;
pub mod entities;
pub mod error;
pub mod flight;
pub mod graphs;
pub mod observe;
pub mod path_batch;
pub mod pb;
pub mod pool;
pub mod queries;
pub mod reach;
pub mod server;
pub mod shared;
pub mod stream;
pub mod upload;
pub mod validation;
pub mod worlds;

pub use account::{Account, CallerId};
pub use auth::Tokens;
pub use engine::{Config, Engine};
pub use server::{Options, Running, ServeError, start};
