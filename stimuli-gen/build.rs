//! Tells the tests whether the shared test avatar is beside the checkout
//! (`../shared/characters/brunette-t.glb`, a Ready Player Me avatar under CC BY-NC that is never
//! copied into the project): the tests that read it are ignored, and say why, where it is not.

fn main() {
    println!("cargo::rustc-check-cfg=cfg(shared_avatar)");
    println!("cargo::rerun-if-changed=build.rs");
    let dir = std::env::var("CARGO_MANIFEST_DIR").unwrap_or_default();
    let avatar = std::path::Path::new(&dir).join("../../shared/characters/brunette-t.glb");
    if avatar.is_file() {
        println!("cargo::rerun-if-changed={}", avatar.display());
        println!("cargo::rustc-cfg=shared_avatar");
    }
}
