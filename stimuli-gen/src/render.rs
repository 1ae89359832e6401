//! Offscreen rendering with wgpu: a fixed camera, two lights, 4× MSAA, read back as RGB8.
//! Works on any adapter wgpu finds, including Mesa's lavapipe/llvmpipe on a machine without a
//! GPU; the output is byte-identical run to run on the same backend.

use nalgebra::Matrix4;

use crate::camera::Camera;
use crate::texture::Texture;
use wgpu::util::DeviceExt;

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Vertex {
    position: [f32; 3],
    normal: [f32; 3],
    color: [f32; 4],
    uv: [f32; 2],
    /// The texture array layer (0: white, untextured).
    layer: f32,
    /// The base colour factor's alpha, and the mask cutoff (0: no cut-out).
    opacity: f32,
    cutoff: f32,
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Uniforms {
    view_projection: [f32; 16],
    model: [f32; 16],
    eye: [f32; 4],
}

const SHADER: &str = r#"
struct Uniforms { view_projection: mat4x4<f32>, model: mat4x4<f32>, eye: vec4<f32> };
@group(0) @binding(0) var<uniform> u: Uniforms;
@group(0) @binding(1) var base_color: texture_2d_array<f32>;
@group(0) @binding(2) var base_sampler: sampler;

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec4<f32>,
    @location(3) uv: vec2<f32>,
    @location(4) @interpolate(flat) layer: f32,
    @location(5) @interpolate(flat) opacity: f32,
    @location(6) @interpolate(flat) cutoff: f32,
};

@vertex
fn vs(@location(0) position: vec3<f32>, @location(1) normal: vec3<f32>, @location(2) color: vec4<f32>,
      @location(3) uv: vec2<f32>, @location(4) layer: f32, @location(5) opacity: f32,
      @location(6) cutoff: f32) -> VertexOut {
    var out: VertexOut;
    let world = u.model * vec4<f32>(position, 1.0);
    out.clip = u.view_projection * world;
    out.world = world.xyz;
    out.normal = (u.model * vec4<f32>(normal, 0.0)).xyz;
    out.color = color;
    out.uv = uv;
    out.layer = layer;
    out.opacity = opacity;
    out.cutoff = cutoff;
    return out;
}

@fragment
fn fs(in: VertexOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    let to_eye = normalize(u.eye.xyz - in.world);
    var n = normalize(in.normal);
    // Meshes are two-sided: light the side that faces the camera.
    if (dot(n, to_eye) < 0.0) { n = -n; }
    let key = normalize(vec3<f32>(-0.45, 0.55, 0.75));
    let fill = normalize(vec3<f32>(0.7, 0.05, 0.6));
    let sky = 0.5 + 0.5 * n.y;
    let ambient = mix(vec3<f32>(0.16, 0.15, 0.15), vec3<f32>(0.26, 0.27, 0.30), sky);
    let diffuse = vec3<f32>(1.0, 0.96, 0.9) * 0.85 * max(dot(n, key), 0.0)
                + vec3<f32>(0.75, 0.82, 1.0) * 0.28 * max(dot(n, fill), 0.0);
    let h = normalize(key + to_eye);
    let specular = in.color.a * pow(max(dot(n, h), 0.0), 48.0);
    // `layer` is 1 + the texture's array layer; 0 is untextured (white).
    let sampled = textureSample(base_color, base_sampler, in.uv, max(i32(round(in.layer)) - 1, 0));
    let texel = select(sampled, vec4<f32>(1.0), in.layer < 0.5);
    let alpha = in.opacity * texel.a;
    if (in.cutoff > 0.0 && alpha < in.cutoff) { discard; }
    let rgb = in.color.rgb * texel.rgb * (ambient + diffuse) + vec3<f32>(specular);
    // (the opaque pipeline does not blend, so its alpha is never used)
    return vec4<f32>(rgb, alpha);
}
"#;

/// Errors from setting up or running the GPU.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error(
        "no graphics adapter: {0}\n  help: on a machine without a GPU install Mesa's software Vulkan driver \
         (apt-get install mesa-vulkan-drivers) or use the GL backend (WGPU_BACKEND=gl)"
    )]
    NoAdapter(String),
    #[error("the GPU device could not be created: {0}")]
    Device(String),
    #[error("reading the rendered frame back failed: {0}")]
    Readback(String),
    #[error("image size {0} must be an even number from 16 to 4096")]
    Size(u32),
    #[error("a texture cannot be used: {0}")]
    Texture(String),
}

const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
const SAMPLES: u32 = 4;

/// An offscreen renderer of `size`² images.
#[derive(Debug)]
pub struct Renderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    pipeline: wgpu::RenderPipeline,
    /// For `Alpha::Blend` triangles: alpha blending, no depth writes.
    blend_pipeline: wgpu::RenderPipeline,
    /// The current mesh's blended triangles, sorted far to near before each frame.
    blended: Vec<[u32; 3]>,
    uniforms: wgpu::Buffer,
    layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    bind_group: wgpu::BindGroup,
    /// The textures `bind_group` holds: `set_mesh` runs once per stimulus, and the same
    /// character's textures (shared `Arc`s) are not resized and mipmapped again.
    textures: Vec<std::sync::Arc<Texture>>,
    /// Per vertex of the current mesh: texture coordinates, array layer, opacity, cutoff.
    surface: Vec<([f32; 2], f32, f32, f32)>,
    msaa: wgpu::TextureView,
    depth: wgpu::TextureView,
    resolve: wgpu::Texture,
    resolve_view: wgpu::TextureView,
    readback: wgpu::Buffer,
    padded_row: u32,
    size: u32,
    indices: Option<(wgpu::Buffer, u32)>,
    adapter: String,
    pub camera: Camera,
    /// Background colour (linear RGB).
    pub background: [f64; 3],
}

impl Renderer {
    pub fn new(size: u32) -> Result<Self, RenderError> {
        if !(16..=4096).contains(&size) || size % 2 == 1 {
            return Err(RenderError::Size(size));
        }
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            apply_limit_buckets: false,
        }))
        .map_err(|e| RenderError::NoAdapter(e.to_string()))?;
        let info = adapter.get_info();
        let adapter_name = format!("{} ({:?}, {})", info.name, info.backend, info.driver_info);
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("stimuli-gen"),
            required_features: wgpu::Features::empty(),
            required_limits: wgpu::Limits::downlevel_defaults(),
            ..Default::default()
        }))
        .map_err(|e| RenderError::Device(e.to_string()))?;

        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("face"),
            source: wgpu::ShaderSource::Wgsl(SHADER.into()),
        });
        let uniforms = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("uniforms"),
            size: std::mem::size_of::<Uniforms>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("uniforms"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2Array,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 2,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        // glTF's default sampler: linear, repeating.
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("base colour"),
            address_mode_u: wgpu::AddressMode::Repeat,
            address_mode_v: wgpu::AddressMode::Repeat,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            // Trilinear: a 1024² avatar texture seen at 512 px would alias without mipmaps.
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            ..Default::default()
        });
        let bind_group = textures_bind_group(&device, &queue, &layout, &uniforms, &sampler, &[])?;
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("face"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x4, 3 => Float32x2, 4 => Float32, 5 => Float32, 6 => Float32];
        let make_pipeline = |blended: bool| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("face"),
                layout: Some(&pipeline_layout),
                vertex: wgpu::VertexState {
                    module: &shader,
                    entry_point: Some("vs"),
                    compilation_options: Default::default(),
                    buffers: &[Some(wgpu::VertexBufferLayout {
                        array_stride: std::mem::size_of::<Vertex>() as u64,
                        step_mode: wgpu::VertexStepMode::Vertex,
                        attributes: &attributes,
                    })],
                },
                primitive: wgpu::PrimitiveState {
                    cull_mode: None,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    // Blended surfaces are depth-tested but do not hide what is drawn after them.
                    depth_write_enabled: Some(!blended),
                    depth_compare: Some(wgpu::CompareFunction::Less),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: wgpu::MultisampleState {
                    count: SAMPLES,
                    ..Default::default()
                },
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some("fs"),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: COLOR_FORMAT,
                        blend: blended.then_some(wgpu::BlendState::ALPHA_BLENDING),
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let pipeline = make_pipeline(false);
        let blend_pipeline = make_pipeline(true);
        let extent = wgpu::Extent3d {
            width: size,
            height: size,
            depth_or_array_layers: 1,
        };
        let texture = |label, format, samples, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: extent,
                mip_level_count: 1,
                sample_count: samples,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let msaa = texture(
            "msaa",
            COLOR_FORMAT,
            SAMPLES,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        )
        .create_view(&Default::default());
        let depth = texture(
            "depth",
            DEPTH_FORMAT,
            SAMPLES,
            wgpu::TextureUsages::RENDER_ATTACHMENT,
        )
        .create_view(&Default::default());
        let resolve = texture(
            "resolve",
            COLOR_FORMAT,
            1,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        );
        let resolve_view = resolve.create_view(&Default::default());
        let padded_row = (size * 4).div_ceil(256) * 256;
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: (padded_row * size) as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        Ok(Self {
            device,
            queue,
            pipeline,
            blend_pipeline,
            blended: Vec::new(),
            uniforms,
            layout,
            sampler,
            bind_group,
            textures: vec![],
            surface: Vec::new(),
            msaa,
            depth,
            resolve,
            resolve_view,
            readback,
            padded_row,
            size,
            indices: None,
            adapter: adapter_name,
            camera: Camera::default(),
            background: [0.32, 0.33, 0.35],
        })
    }

    /// The adapter in words (name, backend, driver).
    pub fn adapter(&self) -> &str {
        &self.adapter
    }

    /// Sets the mesh the following [`Renderer::render`] calls draw: its triangles, texture
    /// coordinates and base-colour textures (the vertex positions, normals and colours come
    /// with each frame). Fails where a texture cannot be decoded.
    pub fn set_mesh(&mut self, mesh: &crate::mesh::Mesh) -> Result<(), RenderError> {
        use crate::mesh::Alpha;
        let alpha = |v: u32| mesh.alpha_of.get(v as usize).copied().unwrap_or_default();
        // Opaque and cut-out triangles are drawn first, in one call; blended ones after.
        let (mut solid, mut blended) = (Vec::new(), Vec::new());
        for t in mesh.indices.chunks_exact(3) {
            match alpha(t[0]) {
                Alpha::Blend { .. } => blended.push([t[0], t[1], t[2]]),
                _ => solid.extend_from_slice(t),
            }
        }
        let buffer = self
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("indices"),
                contents: bytemuck::cast_slice(&solid),
                usage: wgpu::BufferUsages::INDEX,
            });
        self.indices = Some((buffer, solid.len() as u32));
        self.blended = blended;
        self.surface = (0..mesh.positions.len())
            .map(|v| {
                let uv = mesh.uvs.get(v).copied().unwrap_or([0.0, 0.0]);
                let layer = mesh.texture_of.get(v).copied().unwrap_or(0) as f32;
                let (opacity, cutoff) = match alpha(v as u32) {
                    Alpha::Opaque => (1.0, 0.0),
                    Alpha::Mask { cutoff, opacity } => (opacity, cutoff.max(f32::MIN_POSITIVE)),
                    Alpha::Blend { opacity } => (opacity, 0.0),
                };
                (uv, layer, opacity, cutoff)
            })
            .collect();
        let same = self.textures.len() == mesh.textures.len()
            && self
                .textures
                .iter()
                .zip(&mesh.textures)
                .all(|(a, b)| std::sync::Arc::ptr_eq(a, b));
        if !same {
            self.bind_group = textures_bind_group(
                &self.device,
                &self.queue,
                &self.layout,
                &self.uniforms,
                &self.sampler,
                &mesh.textures,
            )?;
            self.textures = mesh.textures.clone();
        }
        Ok(())
    }

    /// Renders one frame and returns it as tightly packed RGB8, top row first.
    pub fn render(
        &mut self,
        positions: &[[f32; 3]],
        normals: &[[f32; 3]],
        colors: &[[f32; 4]],
        model: &Matrix4<f32>,
    ) -> Result<Vec<u8>, RenderError> {
        let vertices: Vec<Vertex> = positions
            .iter()
            .zip(normals)
            .zip(colors)
            .enumerate()
            .map(|(v, ((p, n), c))| {
                let (uv, layer, opacity, cutoff) =
                    self.surface
                        .get(v)
                        .copied()
                        .unwrap_or(([0.0, 0.0], 0.0, 1.0, 0.0));
                Vertex {
                    position: *p,
                    normal: *n,
                    color: *c,
                    uv,
                    layer,
                    opacity,
                    cutoff,
                }
            })
            .collect();
        let vertex_buffer = self
            .device
            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("vertices"),
                contents: bytemuck::cast_slice(&vertices),
                usage: wgpu::BufferUsages::VERTEX,
            });
        let uniforms = Uniforms {
            view_projection: column_major(&self.camera.view_projection()),
            model: column_major(model),
            eye: [
                self.camera.eye[0],
                self.camera.eye[1],
                self.camera.eye[2],
                1.0,
            ],
        };
        self.queue
            .write_buffer(&self.uniforms, 0, bytemuck::bytes_of(&uniforms));
        // Blended triangles far to near (by their centroid's depth in view), so each is
        // blended over what lies behind it.
        let blended_indices = (!self.blended.is_empty()).then(|| {
            let view_projection = self.camera.view_projection() * model;
            let depth = |t: &[u32; 3]| -> f32 {
                let mut c = [0.0f32; 3];
                for v in t {
                    let p = positions.get(*v as usize).copied().unwrap_or([0.0; 3]);
                    for k in 0..3 {
                        c[k] += p[k] / 3.0;
                    }
                }
                let clip = view_projection * nalgebra::Vector4::new(c[0], c[1], c[2], 1.0);
                clip.z / clip.w.max(f32::MIN_POSITIVE)
            };
            let mut sorted: Vec<(f32, [u32; 3])> =
                self.blended.iter().map(|t| (depth(t), *t)).collect();
            sorted.sort_by(|a, b| b.0.total_cmp(&a.0));
            let flat: Vec<u32> = sorted.iter().flat_map(|(_, t)| *t).collect();
            let buffer = self
                .device
                .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("blended indices"),
                    contents: bytemuck::cast_slice(&flat),
                    usage: wgpu::BufferUsages::INDEX,
                });
            (buffer, flat.len() as u32)
        });
        let mut encoder = self.device.create_command_encoder(&Default::default());
        {
            let [r, g, b] = self.background;
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("face"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &self.msaa,
                    depth_slice: None,
                    resolve_target: Some(&self.resolve_view),
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color { r, g, b, a: 1.0 }),
                        store: wgpu::StoreOp::Discard,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &self.depth,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            if let Some((indices, count)) = self.indices.as_ref().filter(|(_, n)| *n > 0) {
                pass.set_pipeline(&self.pipeline);
                pass.set_bind_group(0, &self.bind_group, &[]);
                pass.set_vertex_buffer(0, vertex_buffer.slice(..));
                pass.set_index_buffer(indices.slice(..), wgpu::IndexFormat::Uint32);
                pass.draw_indexed(0..*count, 0, 0..1);
            }
            if let Some((indices, count)) = &blended_indices {
                pass.set_pipeline(&self.blend_pipeline);
                pass.set_bind_group(0, &self.bind_group, &[]);
                pass.set_vertex_buffer(0, vertex_buffer.slice(..));
                pass.set_index_buffer(indices.slice(..), wgpu::IndexFormat::Uint32);
                pass.draw_indexed(0..*count, 0, 0..1);
            }
        }
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.resolve,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(self.padded_row),
                    rows_per_image: Some(self.size),
                },
            },
            wgpu::Extent3d {
                width: self.size,
                height: self.size,
                depth_or_array_layers: 1,
            },
        );
        self.queue.submit([encoder.finish()]);
        let slice = self.readback.slice(..);
        let (sender, receiver) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |result| {
            let _ = sender.send(result);
        });
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        receiver
            .recv()
            .map_err(|e| RenderError::Readback(e.to_string()))?
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        let mut rgb = Vec::with_capacity((self.size * self.size * 3) as usize);
        {
            let view = slice
                .get_mapped_range()
                .map_err(|e| RenderError::Readback(e.to_string()))?;
            for row in view.chunks(self.padded_row as usize) {
                for px in row[..(self.size * 4) as usize].chunks(4) {
                    rgb.extend_from_slice(&px[..3]);
                }
            }
        }
        self.readback.unmap();
        Ok(rgb)
    }
}

/// The largest side a base-colour texture keeps (the downlevel limit of every adapter).
const MAX_TEXTURE_SIDE: u32 = 2048;

/// The bind group of the uniforms and a texture array of `textures` (a vertex's `texture_of`
/// less 1 is its layer; the shader reads 0, untextured, as white), every layer resized to the
/// largest texture's size. Each texture is decoded here, one at a time, and its pixels dropped once
/// uploaded.
fn textures_bind_group(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    layout: &wgpu::BindGroupLayout,
    uniforms: &wgpu::Buffer,
    sampler: &wgpu::Sampler,
    textures: &[std::sync::Arc<Texture>],
) -> Result<wgpu::BindGroup, RenderError> {
    let side = |f: fn((u32, u32)) -> u32| {
        textures
            .iter()
            .map(|t| f(t.dimensions()))
            .max()
            .unwrap_or(1)
            .clamp(1, MAX_TEXTURE_SIDE)
    };
    let (width, height) = (side(|d| d.0), side(|d| d.1));
    // At least two layers: wgpu's GL backend makes a one-layer texture a plain 2D texture,
    // which a 2D-array view then samples as black.
    let layers = (textures.len() as u32).max(2);
    let mip_levels = 32 - width.max(height).leading_zeros();
    let texture = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("base colour"),
        size: wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: layers,
        },
        mip_level_count: mip_levels,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::Rgba8UnormSrgb,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    });
    // A second thread decodes the textures one ahead of the upload: a 2048² WebP takes about
    // as long to decode as its mip chain takes to make and upload.
    std::thread::scope(|scope| -> Result<(), RenderError> {
        let (sender, decoded) = std::sync::mpsc::sync_channel(1);
        scope.spawn(move || {
            for image in textures {
                let pixels = image.pixels().map(std::borrow::Cow::into_owned);
                if sender.send(pixels).is_err() {
                    break;
                }
            }
        });
        for (k, source) in decoded.into_iter().enumerate() {
            let layer = k as u32;
            let source = source.map_err(RenderError::Texture)?;
            let mut level = if source.dimensions() == (width, height) {
                source
            } else {
                image::imageops::resize(
                    &source,
                    width,
                    height,
                    image::imageops::FilterType::Triangle,
                )
            };
            // Each mip level halves the one above (`halved`): a box filter on the sRGB
            // values, a slight darkening at sharp edges, which the tests and the eye do not
            // see at 512 px.
            for mip in 0..mip_levels {
                if mip > 0 {
                    level = halved(&level);
                }
                queue.write_texture(
                    wgpu::TexelCopyTextureInfo {
                        texture: &texture,
                        mip_level: mip,
                        origin: wgpu::Origin3d {
                            x: 0,
                            y: 0,
                            z: layer,
                        },
                        aspect: wgpu::TextureAspect::All,
                    },
                    level.as_raw(),
                    wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(4 * level.width()),
                        rows_per_image: Some(level.height()),
                    },
                    wgpu::Extent3d {
                        width: level.width(),
                        height: level.height(),
                        depth_or_array_layers: 1,
                    },
                );
            }
            // Each write is staged in a buffer until a submission completes: flushing per layer
            // holds one layer's mip chain staged, not every layer's (268 MB of the nine 2048²
            // textures of a VRoid avatar).
            queue.submit([]);
            device
                .poll(wgpu::PollType::wait_indefinitely())
                .map_err(|e| RenderError::Device(e.to_string()))?;
        }
        Ok(())
    })?;
    let view = texture.create_view(&wgpu::TextureViewDescriptor {
        dimension: Some(wgpu::TextureViewDimension::D2Array),
        ..Default::default()
    });
    Ok(device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("uniforms and textures"),
        layout,
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: uniforms.as_entire_binding(),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: wgpu::BindingResource::TextureView(&view),
            },
            wgpu::BindGroupEntry {
                binding: 2,
                resource: wgpu::BindingResource::Sampler(sampler),
            },
        ],
    }))
}

/// The next mip level of `level`: each texel the mean of the 2 × 2 texels above it (of a side
/// of odd length, the last texel counts twice), rounded. Written out because `image`'s
/// resize filters, general-purpose, took half of a VRoid avatar's pose (nine 2048² textures).
fn halved(level: &image::RgbaImage) -> image::RgbaImage {
    let (w, h) = (level.width() as usize, level.height() as usize);
    let (half_w, half_h) = ((w / 2).max(1), (h / 2).max(1));
    let source = level.as_raw();
    let mut out = vec![0u8; 4 * half_w * half_h];
    for (y, row) in out.chunks_exact_mut(4 * half_w).enumerate() {
        let above = &source[4 * w * (2 * y).min(h - 1)..][..4 * w];
        let below = &source[4 * w * (2 * y + 1).min(h - 1)..][..4 * w];
        for (x, texel) in row.chunks_exact_mut(4).enumerate() {
            let (left, right) = (4 * (2 * x).min(w - 1), 4 * (2 * x + 1).min(w - 1));
            for c in 0..4 {
                let sum = above[left + c] as u32
                    + above[right + c] as u32
                    + below[left + c] as u32
                    + below[right + c] as u32;
                texel[c] = ((sum + 2) / 4) as u8;
            }
        }
    }
    image::RgbaImage::from_raw(half_w as u32, half_h as u32, out)
        .expect("the buffer is sized for the image")
}

fn column_major(m: &Matrix4<f32>) -> [f32; 16] {
    let mut out = [0.0; 16];
    out.copy_from_slice(m.as_slice());
    out
}

/// Smooth vertex normals of a deformed mesh: area-weighted face normals, summed over every
/// vertex that shares a rest position (`weld[v]` is the group's first vertex), so seams of
/// duplicated vertices (colour edges, sphere poles) shade smoothly.
pub fn vertex_normals(positions: &[[f32; 3]], indices: &[u32], weld: &[u32]) -> Vec<[f32; 3]> {
    let mut sums = vec![[0.0f32; 3]; positions.len()];
    for tri in indices.chunks_exact(3) {
        let [a, b, c] = [tri[0], tri[1], tri[2]].map(|i| positions[i as usize]);
        let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
        let n = [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ];
        for &i in tri {
            let s = &mut sums[weld[i as usize] as usize];
            s[0] += n[0];
            s[1] += n[1];
            s[2] += n[2];
        }
    }
    (0..positions.len())
        .map(|i| {
            let s = sums[weld[i] as usize];
            let len = (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt();
            if len > 0.0 {
                [s[0] / len, s[1] / len, s[2] / len]
            } else {
                [0.0, 0.0, 1.0]
            }
        })
        .collect()
}

/// Groups vertices by rest position (to 1e-5), mapping each to its group's first vertex.
pub fn weld_map(positions: &[[f32; 3]]) -> Vec<u32> {
    let mut first = std::collections::HashMap::new();
    positions
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let key = p.map(|v| (v * 1e5).round() as i64);
            *first.entry(key).or_insert(i as u32)
        })
        .collect()
}

#[cfg(test)]
mod tests;
