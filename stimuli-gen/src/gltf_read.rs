//! The parts of reading a glTF 2.0 file that the gltf crate leaves to its user, as web avatars
//! are written (glTF-Transform, gltfpack):
//!
//! - buffers from the GLB chunk, data URIs or files, with every `EXT_meshopt_compression`
//!   buffer view decoded into its fallback buffer (meshopt-rs, a port of meshoptimizer's
//!   reference decoders), so accessors read it as if it had never been compressed;
//! - accessors of any component type, normalized or not (`KHR_mesh_quantization`), with
//!   sparse substitution (glTF 2.0 §3.6.2.3, §5.1.6);
//! - images as PNG, JPEG or WebP (`EXT_texture_webp`), as `texture::Texture`s checked to
//!   decode within size limits.
//!
//! Every index and length the file gives is checked against the data before it is used: a
//! malformed file is an error, never a panic.

use std::path::{Path, PathBuf};

use gltf::accessor::{DataType, Dimensions};

/// Extensions a file may require that the import reads. `KHR_materials_*` change only shading
/// the renderer does not model, so requiring them is accepted and they are ignored.
pub const SUPPORTED_REQUIRED: &[&str] = &[
    "KHR_texture_transform",
    "KHR_mesh_quantization",
    "EXT_meshopt_compression",
    "EXT_texture_webp",
];

/// The most components a sparse accessor without a bufferView may claim (its zeros are allocated
/// before its few values are substituted).
const MAX_UNBACKED_VALUES: u64 = 1 << 26;
/// The most bytes a buffer that meshopt views decode into may claim.
const MAX_DECODED_BUFFER: u64 = 2 << 30;

/// A glTF file as read: the validated document, its buffers (meshopt views decoded) and the
/// folder its relative URIs are resolved against.
#[derive(Debug)]
pub struct GltfFile {
    pub document: gltf::Document,
    pub buffers: Vec<Vec<u8>>,
    base: PathBuf,
}

/// Whether a required extension is read (or safely ignored) by the import.
pub fn is_supported(extension: &str) -> bool {
    SUPPORTED_REQUIRED.contains(&extension) || extension.starts_with("KHR_materials_")
}

impl GltfFile {
    /// Reads `path`: parses the JSON, validates it (the required extensions against
    /// [`SUPPORTED_REQUIRED`], not the gltf crate's list), loads every buffer and decodes
    /// every meshopt-compressed view. The caller refuses unsupported required extensions
    /// first, with how to export without them.
    pub fn open(path: &Path) -> Result<GltfFile, String> {
        let bytes = std::fs::read(path).map_err(|e| format!("cannot read the file: {e}"))?;
        let gltf::Gltf { document, blob } = gltf::Gltf::from_slice_without_validation(&bytes)
            .map_err(|e| format!("not a glTF 2.0 file: {e}"))?;
        let mut json = document.into_json();
        // The gltf crate refuses required extensions it does not itself read; this module
        // reads them, so they are taken out of its validation (and only out of that).
        json.extensions_required
            .retain(|e| gltf::json::extensions::ENABLED_EXTENSIONS.contains(&e.as_str()));
        let document = gltf::Document::from_json(json).map_err(|e| format!("invalid glTF: {e}"))?;
        let base = path.parent().unwrap_or(Path::new(".")).to_path_buf();
        let buffers = load_buffers(&document, &base, blob)?;
        let mut file = GltfFile {
            document,
            buffers,
            base,
        };
        file.decode_meshopt_views()?;
        Ok(file)
    }

    /// Decodes every buffer view with `EXT_meshopt_compression` into its own (fallback)
    /// buffer, where accessors then read it.
    fn decode_meshopt_views(&mut self) -> Result<(), String> {
        let views: Vec<(usize, usize, usize, usize, serde_json::Value)> = self
            .document
            .views()
            .filter_map(|v| {
                let ext = v.extension_value("EXT_meshopt_compression")?.clone();
                Some((v.index(), v.buffer().index(), v.offset(), v.length(), ext))
            })
            .collect();
        for (index, target, offset, view_length, ext) in views {
            let field = |name: &str| ext.get(name).and_then(|v| v.as_u64());
            let place = format!("bufferView {index}'s EXT_meshopt_compression");
            let (Some(source), Some(count), Some(stride), Some(length)) = (
                field("buffer"),
                field("count"),
                field("byteStride"),
                field("byteLength"),
            ) else {
                return Err(format!(
                    "{place} lacks buffer, byteLength, byteStride or count"
                ));
            };
            let start = field("byteOffset").unwrap_or(0);
            let mode = ext.get("mode").and_then(|m| m.as_str()).unwrap_or("");
            let filter = ext.get("filter").and_then(|m| m.as_str()).unwrap_or("NONE");
            let compressed = self
                .buffers
                .get(source as usize)
                .and_then(|b| b.get(start as usize..start.checked_add(length)? as usize))
                .ok_or_else(|| format!("{place} reads past the end of buffer {source}"))?
                .to_vec();
            let size = count
                .checked_mul(stride)
                .filter(|s| *s <= MAX_DECODED_BUFFER)
                .ok_or_else(|| format!("{place} claims {count} × {stride} bytes"))?
                as usize;
            if size > view_length {
                return Err(format!(
                    "{place} decodes {count} × {stride} = {size} bytes into a bufferView of {view_length}"
                ));
            }
            let decoded =
                decode_meshopt(&compressed, mode, filter, count as usize, stride as usize)
                    .map_err(|e| format!("{place}: {e}"))?;
            let destination = self
                .buffers
                .get_mut(target)
                .and_then(|b| b.get_mut(offset..offset.checked_add(size)?))
                .ok_or_else(|| {
                    format!("{place} decodes to {size} bytes, past the end of buffer {target}")
                })?;
            destination.copy_from_slice(&decoded);
        }
        Ok(())
    }

    /// An accessor's values as `f32`, `count × components` of them in order: floats as they
    /// are, normalized integers mapped to [0, 1] or [−1, 1] (glTF 2.0 §3.11), other integers
    /// as their values; sparse values substituted.
    pub fn floats(&self, accessor: &gltf::Accessor<'_>) -> Result<Vec<f32>, String> {
        let normalized = accessor.normalized();
        self.read(accessor, |data_type, bytes| {
            let value = component(data_type, bytes);
            if !normalized {
                return value as f32;
            }
            // §3.11: f = max(c / (2^(b−1) − 1), −1) for signed, c / (2^b − 1) for unsigned.
            (match data_type {
                DataType::I8 => (value / 127.0).max(-1.0),
                DataType::U8 => value / 255.0,
                DataType::I16 => (value / 32767.0).max(-1.0),
                DataType::U16 => value / 65535.0,
                DataType::U32 => value / 4_294_967_295.0,
                DataType::F32 => value,
            }) as f32
        })
    }

    /// An accessor's values as unsigned integers (indices, joints).
    pub fn integers(&self, accessor: &gltf::Accessor<'_>) -> Result<Vec<u32>, String> {
        if accessor.data_type() == DataType::F32 {
            return Err(format!(
                "accessor {} holds floats where integers are expected",
                accessor.index()
            ));
        }
        self.read(accessor, |data_type, bytes| {
            component(data_type, bytes).max(0.0) as u32
        })
    }

    /// `count × components` values of `accessor`, each converted by `convert` from its
    /// component type and little-endian bytes.
    fn read<T: Copy + Default>(
        &self,
        accessor: &gltf::Accessor<'_>,
        convert: impl Fn(DataType, &[u8]) -> T,
    ) -> Result<Vec<T>, String> {
        let place = format!("accessor {}", accessor.index());
        let data_type = accessor.data_type();
        let size = data_type.size();
        let components = accessor.dimensions().multiplicity();
        if matches!(
            accessor.dimensions(),
            Dimensions::Mat2 | Dimensions::Mat3 | Dimensions::Mat4
        ) && size < 4
        {
            // Byte matrices pad their columns to 4 bytes (§3.6.2.4); no exporter writes them.
            return Err(format!("{place} is a matrix of 1- or 2-byte components"));
        }
        let count = accessor.count();
        let element = size * components;
        // Checked against the data before anything is allocated: a few bytes of JSON can
        // claim a billion values.
        let view = match accessor.view() {
            Some(view) => {
                let stride = view.stride().unwrap_or(element);
                let bytes = self.view_bytes(&view)?;
                let start = accessor.offset();
                let fits = count == 0
                    || (count - 1)
                        .checked_mul(stride)
                        .and_then(|e| e.checked_add(start))
                        .and_then(|e| e.checked_add(element))
                        .is_some_and(|e| e <= bytes.len());
                if !fits {
                    return Err(format!(
                        "{place}'s {count} values run past the end of bufferView {}",
                        view.index()
                    ));
                }
                Some((bytes, start, stride))
            }
            None if count.saturating_mul(components) as u64 > MAX_UNBACKED_VALUES => {
                return Err(format!(
                    "{place} claims {count} values with no bufferView behind them (at most {MAX_UNBACKED_VALUES} components)"
                ));
            }
            None => None,
        };
        let mut values = vec![T::default(); count * components];
        if let Some((bytes, start, stride)) = view {
            for (i, value) in values.chunks_exact_mut(components).enumerate() {
                let at = start + i * stride;
                for (c, v) in value.iter_mut().enumerate() {
                    *v = convert(data_type, &bytes[at + c * size..at + (c + 1) * size]);
                }
            }
        } else if accessor.sparse().is_none() {
            return Err(format!(
                "{place} has neither a bufferView nor sparse values"
            ));
        }
        if let Some(sparse) = accessor.sparse() {
            let n = sparse.count();
            let indices = sparse.indices();
            let index_size = match indices.index_type() {
                gltf::accessor::sparse::IndexType::U8 => 1,
                gltf::accessor::sparse::IndexType::U16 => 2,
                gltf::accessor::sparse::IndexType::U32 => 4,
            };
            let index_bytes = self
                .view_bytes(&indices.view())?
                .get(indices.offset()..)
                .filter(|b| b.len() >= n * index_size)
                .ok_or_else(|| format!("{place}'s {n} sparse indices run past their bufferView"))?;
            let values_view = sparse.values();
            let value_bytes = self
                .view_bytes(&values_view.view())?
                .get(values_view.offset()..)
                .filter(|b| b.len() >= n * element)
                .ok_or_else(|| format!("{place}'s {n} sparse values run past their bufferView"))?;
            for k in 0..n {
                let raw = &index_bytes[k * index_size..(k + 1) * index_size];
                let i = match index_size {
                    1 => raw[0] as usize,
                    2 => u16::from_le_bytes([raw[0], raw[1]]) as usize,
                    _ => u32::from_le_bytes([raw[0], raw[1], raw[2], raw[3]]) as usize,
                };
                if i >= count {
                    return Err(format!(
                        "{place}'s sparse index {i} is past its {count} values"
                    ));
                }
                for c in 0..components {
                    let at = k * element + c * size;
                    values[i * components + c] = convert(data_type, &value_bytes[at..at + size]);
                }
            }
        }
        Ok(values)
    }

    /// The bytes of a buffer view, checked against its buffer.
    fn view_bytes(&self, view: &gltf::buffer::View<'_>) -> Result<&[u8], String> {
        self.buffers
            .get(view.buffer().index())
            .and_then(|b| b.get(view.offset()..view.offset().checked_add(view.length())?))
            .ok_or_else(|| {
                format!(
                    "bufferView {} runs past the end of buffer {}",
                    view.index(),
                    view.buffer().index()
                )
            })
    }

    /// The image a texture shows: its `EXT_texture_webp` source where it has one, else its
    /// `source`.
    pub fn image_of(&self, texture: &gltf::Texture<'_>) -> Result<usize, String> {
        let webp = texture
            .extension_value("EXT_texture_webp")
            .and_then(|e| e.get("source")?.as_u64());
        match (webp, texture.source()) {
            (Some(i), _) => Ok(i as usize),
            (None, Some(image)) => Ok(image.index()),
            (None, None) => Err(format!(
                "texture {} has no image this import reads (PNG, JPEG or WebP)",
                texture.index()
            )),
        }
    }

    /// Image `index` as a texture (PNG, JPEG or WebP, told by its bytes; `texture::Texture`
    /// checks it decodes within its limits and keeps it encoded).
    pub fn image_texture(&self, index: usize) -> Result<crate::texture::Texture, String> {
        let image =
            self.document.images().nth(index).ok_or_else(|| {
                format!("a texture names image {index}, which is not in the file")
            })?;
        let place = format!(
            "image {index}{}",
            image.name().map(|n| format!(" `{n}`")).unwrap_or_default()
        );
        let bytes: Vec<u8> = match image.source() {
            gltf::image::Source::View { view, .. } => self.view_bytes(&view)?.to_vec(),
            gltf::image::Source::Uri { uri, .. } => {
                gltf::buffer::Data::from_source(gltf::buffer::Source::Uri(uri), Some(&self.base))
                    .map_err(|e| format!("{place}: cannot read `{uri}`: {e}"))?
                    .0
            }
        };
        crate::texture::Texture::encoded(bytes, place)
    }
}

/// One little-endian component as `f64`.
fn component(data_type: DataType, b: &[u8]) -> f64 {
    match data_type {
        DataType::I8 => b[0] as i8 as f64,
        DataType::U8 => b[0] as f64,
        DataType::I16 => i16::from_le_bytes([b[0], b[1]]) as f64,
        DataType::U16 => u16::from_le_bytes([b[0], b[1]]) as f64,
        DataType::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        DataType::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
    }
}

/// Every buffer's bytes. A buffer that is only a meshopt fallback (no URI) starts as zeros of
/// its declared length; the decoded views fill it.
fn load_buffers(
    document: &gltf::Document,
    base: &Path,
    mut blob: Option<Vec<u8>>,
) -> Result<Vec<Vec<u8>>, String> {
    let mut buffers = Vec::new();
    for buffer in document.buffers() {
        let fallback = buffer
            .extension_value("EXT_meshopt_compression")
            .and_then(|e| e.get("fallback")?.as_bool())
            .unwrap_or(false);
        let length = buffer.length();
        let data = match buffer.source() {
            // A meshopt fallback is zeros the decoded views fill, whether or not its URI (an
            // uncompressed copy, seldom shipped) is there.
            _ if fallback => {
                if length as u64 > MAX_DECODED_BUFFER {
                    return Err(format!(
                        "buffer {} claims {length} bytes once decoded; a head needs at most {MAX_DECODED_BUFFER}",
                        buffer.index()
                    ));
                }
                vec![0; length]
            }
            gltf::buffer::Source::Bin if blob.is_none() => {
                return Err(format!(
                    "buffer {} has no URI and the file has no binary chunk",
                    buffer.index()
                ));
            }
            source => {
                gltf::buffer::Data::from_source_and_blob(source, Some(base), &mut blob)
                    .map_err(|e| format!("buffer {}: {e}", buffer.index()))?
                    .0
            }
        };
        if data.len() < length {
            return Err(format!(
                "buffer {} has {} bytes where the file declares {length}",
                buffer.index(),
                data.len()
            ));
        }
        buffers.push(data);
    }
    Ok(buffers)
}

/// One `EXT_meshopt_compression` view decoded: `count` elements of `stride` bytes, by `mode`
/// (ATTRIBUTES, TRIANGLES, INDICES) and `filter` (NONE, OCTAHEDRAL, QUATERNION,
/// EXPONENTIAL), as the extension's specification defines them.
pub fn decode_meshopt(
    source: &[u8],
    mode: &str,
    filter: &str,
    count: usize,
    stride: usize,
) -> Result<Vec<u8>, String> {
    use meshopt_rs::index::buffer::decode_index_buffer;
    use meshopt_rs::index::sequence::decode_index_sequence;
    // The decoders are meant for untrusted input; a panic in one is still caught, so a
    // malformed file cannot end the render.
    let decoded = std::panic::catch_unwind(|| -> Result<Vec<u8>, String> {
        match mode {
            "ATTRIBUTES" => {
                if stride == 0 || stride > 256 || !stride.is_multiple_of(4) {
                    return Err(format!(
                        "ATTRIBUTES byteStride {stride} is not a multiple of 4 up to 256"
                    ));
                }
                let mut data = decode_attributes(source, count, stride)?;
                unfilter(&mut data, filter, stride)?;
                Ok(data)
            }
            "TRIANGLES" | "INDICES" => {
                if filter != "NONE" {
                    return Err(format!("{mode} cannot have the filter {filter}"));
                }
                if mode == "TRIANGLES" && !count.is_multiple_of(3) {
                    return Err(format!("TRIANGLES count {count} is not a multiple of 3"));
                }
                let mut indices = vec![0u32; count];
                let result = if mode == "TRIANGLES" {
                    decode_index_buffer(&mut indices, source)
                } else {
                    decode_index_sequence(&mut indices, source)
                };
                result.map_err(|e| format!("the index stream is malformed ({e:?})"))?;
                match stride {
                    2 => Ok(indices
                        .iter()
                        .flat_map(|i| (*i as u16).to_le_bytes())
                        .collect()),
                    4 => Ok(indices.iter().flat_map(|i| i.to_le_bytes()).collect()),
                    _ => Err(format!("{mode} byteStride {stride} is neither 2 nor 4")),
                }
            }
            other => Err(format!("unknown mode `{other}`")),
        }
    })
    .map_err(|_| "the compressed data is malformed (the decoder stopped)".to_owned())??;
    Ok(decoded)
}

/// The vertex codec's output for `count` elements of `stride` bytes. meshopt-rs sizes a
/// vertex by its Rust type, so each stride the codec allows (4 to 256 bytes, by 4) gets one.
fn decode_attributes(source: &[u8], count: usize, stride: usize) -> Result<Vec<u8>, String> {
    fn decode<const N: usize>(source: &[u8], count: usize) -> Result<Vec<u8>, String> {
        let mut vertices = vec![[0u8; N]; count];
        meshopt_rs::vertex::buffer::decode_vertex_buffer(&mut vertices, source)
            .map_err(|e| format!("the vertex stream is malformed ({e:?})"))?;
        Ok(vertices.into_iter().flatten().collect())
    }
    macro_rules! strides {
        ($($n:literal)*) => {
            match stride {
                $($n => decode::<$n>(source, count),)*
                _ => Err(format!("byteStride {stride} is not a multiple of 4 up to 256")),
            }
        };
    }
    strides!(4 8 12 16 20 24 28 32 36 40 44 48 52 56 60 64 68 72 76 80 84 88 92 96 100 104 108
        112 116 120 124 128 132 136 140 144 148 152 156 160 164 168 172 176 180 184 188 192 196
        200 204 208 212 216 220 224 228 232 236 240 244 248 252 256)
}

/// Undoes an attribute filter in place (the extension's "Filters" section).
fn unfilter(data: &mut [u8], filter: &str, stride: usize) -> Result<(), String> {
    use meshopt_rs::vertex::filter as f;
    match (filter, stride) {
        ("NONE", _) => {}
        ("OCTAHEDRAL", 4) => {
            let mut v: Vec<[u8; 4]> = bytemuck::pod_collect_to_vec(data);
            f::decode_filter_oct_8(&mut v);
            data.copy_from_slice(bytemuck::cast_slice(&v));
        }
        ("OCTAHEDRAL", 8) => {
            let mut v: Vec<[u16; 4]> = bytemuck::pod_collect_to_vec(data);
            f::decode_filter_oct_16(&mut v);
            data.copy_from_slice(bytemuck::cast_slice(&v));
        }
        ("QUATERNION", 8) => {
            let mut v: Vec<[u16; 4]> = bytemuck::pod_collect_to_vec(data);
            f::decode_filter_quat(&mut v);
            data.copy_from_slice(bytemuck::cast_slice(&v));
        }
        ("EXPONENTIAL", s) if s % 4 == 0 => {
            let mut v: Vec<u32> = bytemuck::pod_collect_to_vec(data);
            f::decode_filter_exp(&mut v);
            data.copy_from_slice(bytemuck::cast_slice(&v));
        }
        (filter, stride) => {
            return Err(format!(
                "the filter {filter} with byteStride {stride} is not one the extension defines"
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `.gltf` beside its `.bin` in a fresh folder, opened.
    fn open_json(name: &str, bin: &[u8], mut json: serde_json::Value) -> Result<GltfFile, String> {
        let dir =
            std::env::temp_dir().join(format!("mien-gltf-read-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("data.bin"), bin).unwrap();
        json["asset"] = serde_json::json!({"version": "2.0"});
        json["buffers"] = serde_json::json!([{"uri": "data.bin", "byteLength": bin.len()}]);
        let path = dir.join("file.gltf");
        std::fs::write(&path, serde_json::to_vec(&json).unwrap()).unwrap();
        let file = GltfFile::open(&path);
        let _ = std::fs::remove_dir_all(&dir);
        file
    }

    /// Quantized accessors (KHR_mesh_quantization) read as glTF 2.0 §3.11 defines them —
    /// signed normalized max(c / 127 or 32767, −1), unsigned c / 255 or 65535, unnormalized
    /// as the integers — through a padded byte stride, with sparse values substituted.
    #[test]
    fn quantized_and_sparse_accessors_read_as_the_spec_defines() {
        let mut bin: Vec<u8> = vec![];
        // View 0: three i16 VEC3, each padded to 8 bytes.
        for v in [[32767i16, 0, -32768], [16384, -16384, 1], [7, 7, 7]] {
            for c in v {
                bin.extend(c.to_le_bytes());
            }
            bin.extend([0, 0]);
        }
        // View 1: sparse index 2 (u8), then its i16 VEC3 value.
        bin.extend([2u8, 0]);
        for c in [0i16, 32767, 0] {
            bin.extend(c.to_le_bytes());
        }
        // View 2: u8 VEC2 normalized [255, 51], u16 SCALAR unnormalized [513].
        bin.extend([255u8, 51, 1, 2]);
        let json = serde_json::json!({
            "bufferViews": [
                {"buffer": 0, "byteOffset": 0, "byteLength": 24, "byteStride": 8},
                {"buffer": 0, "byteOffset": 24, "byteLength": 8},
                {"buffer": 0, "byteOffset": 32, "byteLength": 4}
            ],
            "accessors": [
                {"bufferView": 0, "componentType": 5122, "normalized": true, "count": 3, "type": "VEC3",
                 "sparse": {"count": 1, "indices": {"bufferView": 1, "componentType": 5121},
                            "values": {"bufferView": 1, "byteOffset": 2}}},
                {"bufferView": 2, "componentType": 5121, "normalized": true, "count": 1, "type": "VEC2"},
                {"bufferView": 2, "byteOffset": 2, "componentType": 5123, "count": 1, "type": "SCALAR"},
                {"componentType": 5122, "normalized": true, "count": 3, "type": "VEC3",
                 "sparse": {"count": 1, "indices": {"bufferView": 1, "componentType": 5121},
                            "values": {"bufferView": 1, "byteOffset": 2}}}
            ]
        });
        let file = open_json("quantized", &bin, json).unwrap();
        let accessor = |i: usize| file.document.accessors().nth(i).unwrap();
        let positions = file.floats(&accessor(0)).unwrap();
        let half = 16384.0 / 32767.0;
        let want = [1.0, 0.0, -1.0, half, -half, 1.0 / 32767.0, 0.0, 1.0, 0.0];
        for (got, want) in positions.iter().zip(want) {
            assert!((got - want).abs() < 1e-6, "{positions:?}");
        }
        assert_eq!(file.floats(&accessor(1)).unwrap(), [1.0, 0.2]);
        assert_eq!(file.integers(&accessor(2)).unwrap(), [513]);
        // Sparse only, no bufferView: zeros, then the substitution.
        assert_eq!(
            file.floats(&accessor(3)).unwrap(),
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]
        );
    }

    /// Lengths and indices the file gets wrong are errors that say where, not panics.
    #[test]
    fn accessors_past_their_data_and_malformed_meshopt_streams_are_errors() {
        let bin = vec![0u8; 16];
        let json = serde_json::json!({
            "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 16}],
            "accessors": [
                {"bufferView": 0, "componentType": 5126, "count": 2, "type": "VEC3"},
                {"bufferView": 0, "componentType": 5126, "count": 1, "type": "SCALAR",
                 "sparse": {"count": 1, "indices": {"bufferView": 0, "componentType": 5121},
                            "values": {"bufferView": 0, "byteOffset": 4}}}
            ]
        });
        let file = open_json("bounds", &bin, json).unwrap();
        let accessor = |i: usize| file.document.accessors().nth(i).unwrap();
        let error = file.floats(&accessor(0)).unwrap_err();
        assert!(
            error.contains("accessor 0's 2 values run past the end of bufferView 0"),
            "{error}"
        );
        // Index 0 is in range; make it 7 and it is not.
        let mut bytes = bin.clone();
        bytes[0] = 7;
        let json = serde_json::json!({
            "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 16}],
            "accessors": [{"bufferView": 0, "componentType": 5126, "count": 1, "type": "SCALAR",
                 "sparse": {"count": 1, "indices": {"bufferView": 0, "componentType": 5121},
                            "values": {"bufferView": 0, "byteOffset": 4}}}]
        });
        let file = open_json("sparse-index", &bytes, json).unwrap();
        let error = file
            .floats(&file.document.accessors().next().unwrap())
            .unwrap_err();
        assert!(
            error.contains("sparse index 7 is past its 1 values"),
            "{error}"
        );
        for (stream, mode, stride) in [
            (&[0xa0u8, 1, 2, 3][..], "ATTRIBUTES", 12),
            (&[0xffu8; 40][..], "ATTRIBUTES", 12),
            (&[0xe1u8; 8][..], "TRIANGLES", 4),
            (&[0u8; 64][..], "INDICES", 2),
        ] {
            assert!(
                decode_meshopt(stream, mode, "NONE", 9, stride).is_err(),
                "{mode}"
            );
        }
        assert!(decode_meshopt(&[0xa0; 64], "ATTRIBUTES", "NONE", 2, 6).is_err());
        assert!(decode_meshopt(&[0xa0; 64], "POINTS", "NONE", 2, 4).is_err());
    }
}
