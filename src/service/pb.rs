//! The generated protobuf messages, service traits and clients of
//! `proto/motioncost/v1/`, and the descriptor set reflection serves.

#![allow(clippy::all, clippy::pedantic, missing_docs)]

tonic::include_proto!("motioncost.v1");

/// The encoded file descriptor set of every motioncost proto file.
pub const FILE_DESCRIPTOR_SET: &[u8] = tonic::include_file_descriptor_set!("motioncost_descriptor");
