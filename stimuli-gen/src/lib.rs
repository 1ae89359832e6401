//! Mien's stimulus generator: characters and their rigs, human performances, the capture
//! methods that map one onto the other, offscreen wgpu rendering, landmarks, PNG/MP4 encoding
//! and the manifest `study-app` checks before a session.
//!
//! Pure cores ([`face`], [`rig`], [`performance`], [`landmarks`]) are plain functions over plain
//! data; [`render`], [`video`] and [`generate`] are the GPU and disk shells.

pub mod arkit;
pub mod audio;
pub mod auto_landmarks;
pub mod camera;
pub mod cast;
pub mod character;
pub mod contact_sheet;
pub mod evaluate;
pub mod face;
pub mod generate;
pub mod gltf_head;
pub mod gltf_read;
pub mod gltf_write;
pub mod landmarks;
pub mod learned;
pub mod mesh;
pub mod performance;
pub mod render;
pub mod rig;
pub mod rigs;
pub mod texture;
pub mod video;
