//! The gRPC service: ClipService, GraphService, CostMapService and
//! QueryService over the library, with the store beneath.

pub mod pb;
