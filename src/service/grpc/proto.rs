//! Generated messages and service stubs of `proto/swp/v1/swp.proto`.
#![allow(missing_docs, clippy::all)]

tonic::include_proto!("swp.v1");

/// The encoded descriptor set the reflection service serves.
pub const FILE_DESCRIPTOR_SET: &[u8] = tonic::include_file_descriptor_set!("swp_descriptor");
