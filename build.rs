//! Compiles `proto/swp/v1/swp.proto` with protox (pure Rust, so no protoc is needed) and
//! generates the tonic service and prost messages, plus the descriptor set the reflection
//! service serves.

use std::path::PathBuf;

use prost::Message;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("cargo:rerun-if-changed=proto");
    let fds = protox::compile(["swp/v1/swp.proto"], ["proto"])?;
    let out = PathBuf::from(std::env::var("OUT_DIR")?);
    std::fs::write(out.join("swp_descriptor.bin"), fds.encode_to_vec())?;
    // Frame data as `bytes::Bytes`: one encoded frame is shared by every stream without a copy.
    tonic_prost_build::configure().bytes(".swp.v1.HeightFrame.data").compile_fds(fds)?;
    Ok(())
}
