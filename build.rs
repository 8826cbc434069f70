//! Compiles `proto/motioncost/v1/*.proto` into the gRPC service and client
//! code, with the protoc from `protoc-bin-vendored` (no system protoc), and
//! writes the file descriptor set server reflection serves. It also says
//! whether the tests that need PostgreSQL run (`cfg(postgres_tests)`).

use std::path::PathBuf;

const PROTOS: [&str; 7] = [
    "proto/motioncost/v1/common.proto",
    "proto/motioncost/v1/clips.proto",
    "proto/motioncost/v1/graphs.proto",
    "proto/motioncost/v1/costmaps.proto",
    "proto/motioncost/v1/queries.proto",
    "proto/motioncost/v1/worlds.proto",
    "proto/motioncost/v1/entities.proto",
];

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // SAFETY: build scripts are single-threaded; nothing else reads the
    // environment while this runs.
    unsafe { std::env::set_var("PROTOC", protoc_bin_vendored::protoc_bin_path()?) };
    let out = PathBuf::from(std::env::var("OUT_DIR")?);
    tonic_prost_build::configure()
        .file_descriptor_set_path(out.join("motioncost_descriptor.bin"))
        .compile_protos(&PROTOS, &["proto"])?;
    println!("cargo:rerun-if-changed=proto");
    // Tests that need PostgreSQL run when MOTIONCOST_TEST_POSTGRES names a
    // server, and with CI set (where a missing server must fail them, not
    // pass them); elsewhere they are marked ignored, so that the summary
    // counts them as skipped.
    println!("cargo::rustc-check-cfg=cfg(postgres_tests)");
    println!("cargo::rerun-if-env-changed=MOTIONCOST_TEST_POSTGRES");
    println!("cargo::rerun-if-env-changed=CI");
    let set = |name: &str| std::env::var_os(name).is_some_and(|v| !v.is_empty());
    if set("MOTIONCOST_TEST_POSTGRES") || set("CI") {
        println!("cargo::rustc-cfg=postgres_tests");
    }
    Ok(())
}
