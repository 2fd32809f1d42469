//! The renderer: a scene uploaded once, batches of views drawn into the
//! layers of one off-screen texture in a single submission with a single readback.

use bytemuck::{Pod, Zeroable};
use glam::Mat4;
use serde::{Deserialize, Serialize};
use wgpu::util::DeviceExt;
use wmnav_scenes::{Bounds, Episode, Scene, SceneKind};

use crate::camera::{top_down_view_proj, CameraConfig};
use crate::gpu::{AdapterReport, BackendChoice, CreateRendererError, GpuContext};
use crate::image::RgbImage;
use crate::mesh::{SceneMesh, Vertex};
use crate::topdown::TopDownMap;
use wmnav_scenes::Pose2;

/// Renderer settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RendererConfig {
    /// Graphics API.
    pub backend: BackendChoice,
    /// Views drawn per submission (layers of one texture, one readback). Batching
    /// is what makes software rendering fast: one readback per view costs
    /// about ten times more than the drawing itself on lavapipe.
    pub max_views_per_submission: u32,
    /// Tiles (fastest) or layers (batch-invariant to the bit).
    pub layout: BatchLayout,
}

impl Default for RendererConfig {
    fn default() -> Self {
        RendererConfig {
            backend: BackendChoice::Auto,
            max_views_per_submission: 64,
            layout: BatchLayout::Tiles,
        }
    }
}

impl RendererConfig {
    /// The default settings with one layer per view (`BatchLayout::Layers`),
    /// so a view is the same bits alone or in any batch: what the closed
    /// loop renders with (an episode's result must not depend on its batch).
    pub fn batch_invariant() -> Self {
        RendererConfig {
            layout: BatchLayout::Layers,
            ..RendererConfig::default()
        }
    }
}

/// Why a render failed.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// Nothing to draw yet.
    #[error("no scene uploaded: call Renderer::upload_scene first")]
    NoScene,
    /// The image size cannot be drawn on this device.
    #[error("image size {width} x {height} is not supported: each side must be 1 to {max} pixels")]
    Size {
        /// Requested width.
        width: u32,
        /// Requested height.
        height: u32,
        /// Device limit.
        max: u32,
    },
    /// Reading the pixels back failed.
    #[error("reading the rendered pixels back failed: {0}")]
    Readback(String),
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct ViewUniform {
    view_proj: [[f32; 4]; 4],
    inv_view_proj: [[f32; 4]; 4],
    eye: [f32; 4],
}

impl ViewUniform {
    fn new(view_proj: Mat4, eye: glam::Vec3) -> Self {
        ViewUniform {
            view_proj: view_proj.to_cols_array_2d(),
            inv_view_proj: view_proj.inverse().to_cols_array_2d(),
            eye: [eye.x, eye.y, eye.z, 1.0],
        }
    }
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Globals {
    sun: [f32; 4],
    params: [f32; 4],
    sky_zenith: [f32; 4],
    sky_horizon: [f32; 4],
    void_colour: [f32; 4],
}

struct GpuScene {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    ceiling_start: u32,
    index_count: u32,
    bind_group: wgpu::BindGroup,
    bounds: Bounds,
    top: f32,
    triangles: usize,
}

/// How a batch of views is laid out in the off-screen texture.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BatchLayout {
    /// All views are tiles of one layer, drawn in one render pass with a
    /// viewport each: the fastest on software rasterisers. A view may differ
    /// from the same view rendered alone at a few pixels on pattern and
    /// geometry edges, because the viewport offset changes float rounding.
    #[default]
    Tiles,
    /// One layer and one render pass per view, all at the same viewport: a
    /// view is bit-identical whether rendered alone or in any batch, at some
    /// cost in speed (see docs/benchmarks.md).
    Layers,
}

/// An off-screen colour target holding `capacity` views, a depth buffer the
/// size of one layer, and the readback buffer of the whole texture.
struct Target {
    tile_w: u32,
    tile_h: u32,
    cols: u32,
    per_layer: u32,
    capacity: u32,
    padded_row: u32,
    color: wgpu::Texture,
    layer_views: Vec<wgpu::TextureView>,
    depth_view: wgpu::TextureView,
    readback: wgpu::Buffer,
}

const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

impl Target {
    /// `cols x rows` tiles of `tile_w x tile_h` per layer, `layers` layers,
    /// holding at most `capacity` views.
    fn new(
        device: &wgpu::Device,
        tile_w: u32,
        tile_h: u32,
        (cols, rows, layers): (u32, u32, u32),
        capacity: u32,
    ) -> Self {
        let (width, height) = (cols * tile_w, rows * tile_h);
        let color = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("wmnav colour"),
            size: wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: layers,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: COLOR_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let depth = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("wmnav depth"),
            size: wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: DEPTH_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            view_formats: &[],
        });
        let layer_views = (0..layers)
            .map(|i| {
                color.create_view(&wgpu::TextureViewDescriptor {
                    dimension: Some(wgpu::TextureViewDimension::D2),
                    base_array_layer: i,
                    array_layer_count: Some(1),
                    ..Default::default()
                })
            })
            .collect();
        let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let padded_row = (width * 4).div_ceil(align) * align;
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("wmnav readback"),
            size: padded_row as u64 * height as u64 * layers as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        Target {
            tile_w,
            tile_h,
            cols,
            per_layer: cols * rows,
            capacity: capacity.min(cols * rows * layers),
            padded_row,
            layer_views,
            depth_view: depth.create_view(&Default::default()),
            color,
            readback,
        }
    }

    fn height(&self) -> u32 {
        self.per_layer.div_ceil(self.cols) * self.tile_h
    }

    fn capacity(&self) -> u32 {
        self.capacity
    }

    /// Layer and pixel origin of view `i`.
    fn slot(&self, i: u32) -> (u32, u32, u32) {
        let k = i % self.per_layer;
        (
            i / self.per_layer,
            (k % self.cols) * self.tile_w,
            (k / self.cols) * self.tile_h,
        )
    }

    /// View `i` out of the mapped readback bytes.
    fn view_image(&self, bytes: &[u8], i: u32) -> RgbImage {
        let (layer, x0, y0) = self.slot(i);
        let (w, h) = (self.tile_w as usize, self.tile_h as usize);
        let row = self.padded_row as usize;
        let base =
            layer as usize * row * self.height() as usize + y0 as usize * row + x0 as usize * 4;
        let mut img = RgbImage::new(self.tile_w, self.tile_h, [0, 0, 0]);
        for y in 0..h {
            let src = &bytes[base + y * row..base + y * row + w * 4];
            let dst = &mut img.data[y * w * 3..(y + 1) * w * 3];
            for (d, s) in dst.chunks_exact_mut(3).zip(src.chunks_exact(4)) {
                d.copy_from_slice(&s[..3]);
            }
        }
        img
    }
}

/// The off-screen renderer of one device; scenes are uploaded once and drawn many times.
pub struct Renderer {
    gpu: GpuContext,
    config: RendererConfig,
    scene_pipeline: wgpu::RenderPipeline,
    sky_pipeline: wgpu::RenderPipeline,
    scene_layout: wgpu::BindGroupLayout,
    view_buffer: wgpu::Buffer,
    view_bind_group: wgpu::BindGroup,
    view_stride: u64,
    view_capacity: u32,
    scene: Option<GpuScene>,
    batch_target: Option<Target>,
}

impl Renderer {
    /// Opens a device and builds the pipelines.
    pub fn new(config: RendererConfig) -> Result<Self, CreateRendererError> {
        let gpu = GpuContext::new(config.backend)?;
        let device = &gpu.device;
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("wmnav shader"),
            source: wgpu::ShaderSource::Wgsl(include_str!("shader.wgsl").into()),
        });
        let view_size = std::mem::size_of::<ViewUniform>() as u64;
        let view_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("wmnav view"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: true,
                    min_binding_size: wgpu::BufferSize::new(view_size),
                },
                count: None,
            }],
        });
        let scene_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("wmnav scene"),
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
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Storage { read_only: true },
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
            ],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("wmnav layout"),
            bind_group_layouts: &[Some(&view_layout), Some(&scene_layout)],
            immediate_size: 0,
        });
        let vertex_layout = wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<Vertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x2, 3 => Uint32],
        };
        let target = [Some(wgpu::ColorTargetState {
            format: COLOR_FORMAT,
            blend: None,
            write_mask: wgpu::ColorWrites::ALL,
        })];
        let pipeline = |label: &str,
                        vs: &str,
                        fs: &str,
                        buffers: &[Option<wgpu::VertexBufferLayout>],
                        depth: wgpu::DepthStencilState| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &shader,
                    entry_point: Some(vs),
                    compilation_options: Default::default(),
                    buffers,
                },
                primitive: wgpu::PrimitiveState {
                    topology: wgpu::PrimitiveTopology::TriangleList,
                    cull_mode: None,
                    ..Default::default()
                },
                depth_stencil: Some(depth),
                multisample: wgpu::MultisampleState::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some(fs),
                    compilation_options: Default::default(),
                    targets: &target,
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let scene_pipeline = pipeline(
            "wmnav scene",
            "vs_scene",
            "fs_scene",
            &[Some(vertex_layout)],
            wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Less),
                stencil: Default::default(),
                bias: Default::default(),
            },
        );
        let sky_pipeline = pipeline(
            "wmnav sky",
            "vs_sky",
            "fs_sky",
            &[],
            wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(false),
                depth_compare: Some(wgpu::CompareFunction::LessEqual),
                stencil: Default::default(),
                bias: Default::default(),
            },
        );
        let align = gpu.limits.min_uniform_buffer_offset_alignment as u64;
        let view_stride = view_size.div_ceil(align) * align;
        let view_capacity = config.max_views_per_submission.max(1);
        let view_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("wmnav views"),
            size: view_stride * view_capacity as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let view_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("wmnav views"),
            layout: &view_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &view_buffer,
                    offset: 0,
                    size: wgpu::BufferSize::new(view_size),
                }),
            }],
        });
        Ok(Renderer {
            gpu,
            config,
            scene_pipeline,
            sky_pipeline,
            scene_layout,
            view_buffer,
            view_bind_group,
            view_stride,
            view_capacity,
            scene: None,
            batch_target: None,
        })
    }

    /// The adapter in use.
    pub fn adapter(&self) -> &AdapterReport {
        &self.gpu.adapter
    }

    /// Triangles of the uploaded scene.
    pub fn scene_triangles(&self) -> usize {
        self.scene.as_ref().map_or(0, |s| s.triangles)
    }

    /// Uploads a scene's geometry, materials and lights, replacing any previous scene.
    pub fn upload_scene(&mut self, scene: &Scene) {
        let mesh = SceneMesh::build(scene);
        let device = &self.gpu.device;
        let vertices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("wmnav vertices"),
            contents: bytemuck::cast_slice(&mesh.vertices),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let indices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("wmnav indices"),
            contents: bytemuck::cast_slice(&mesh.indices),
            usage: wgpu::BufferUsages::INDEX,
        });
        let l = &scene.lighting;
        let d = l.sun_direction;
        let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt().max(1e-9);
        let c = |c: wmnav_scenes::Colour| {
            let [r, g, b] = c.to_f32();
            [r, g, b, 1.0]
        };
        let globals = Globals {
            sun: [
                (d[0] / n) as f32,
                (d[1] / n) as f32,
                (d[2] / n) as f32,
                l.sun_intensity as f32,
            ],
            params: [
                l.ambient as f32,
                if scene.kind == SceneKind::Outdoor {
                    1.0
                } else {
                    0.0
                },
                0.0,
                0.0,
            ],
            sky_zenith: c(l.sky_zenith),
            sky_horizon: c(l.sky_horizon),
            void_colour: [0.1, 0.1, 0.1, 1.0],
        };
        let globals = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("wmnav globals"),
            contents: bytemuck::bytes_of(&globals),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let materials = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("wmnav materials"),
            contents: bytemuck::cast_slice(&mesh.materials),
            usage: wgpu::BufferUsages::STORAGE,
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("wmnav scene"),
            layout: &self.scene_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: globals.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: materials.as_entire_binding(),
                },
            ],
        });
        self.scene = Some(GpuScene {
            vertices,
            indices,
            ceiling_start: mesh.ceiling.start,
            index_count: mesh.indices.len() as u32,
            bind_group,
            bounds: scene.bounds,
            top: mesh.top,
            triangles: mesh.triangles(),
        });
    }

    fn check_size(&self, width: u32, height: u32) -> Result<(), RenderError> {
        let max = self.gpu.limits.max_texture_dimension_2d;
        if width == 0 || height == 0 || width > max || height > max {
            return Err(RenderError::Size { width, height, max });
        }
        Ok(())
    }

    /// Renders the camera's view from each body pose, batched into as few
    /// submissions as the batch size allows. Images come back in pose order;
    /// each view is drawn into its own layer with the same viewport, so a view
    /// is identical whether rendered alone or in a batch.
    pub fn render_views(
        &mut self,
        poses: &[Pose2],
        camera: &CameraConfig,
    ) -> Result<Vec<RgbImage>, RenderError> {
        if self.scene.is_none() {
            return Err(RenderError::NoScene);
        }
        let (w, h) = (camera.width, camera.height);
        self.check_size(w, h)?;
        let max = self.gpu.limits.max_texture_dimension_2d;
        let per = self.view_capacity;
        let (cols, rows, layers) = match self.config.layout {
            BatchLayout::Tiles => {
                let cols = per.min(max / w).max(1);
                let rows = per.div_ceil(cols).min(max / h).max(1);
                (cols, rows, 1)
            }
            BatchLayout::Layers => (
                1,
                1,
                per.min(self.gpu.limits.max_texture_array_layers).max(1),
            ),
        };
        if !matches!(&self.batch_target, Some(t) if t.tile_w == w && t.tile_h == h) {
            self.batch_target = Some(Target::new(
                &self.gpu.device,
                w,
                h,
                (cols, rows, layers),
                per,
            ));
        }
        let target = self.batch_target.as_ref().expect("allocated above");
        let mut out = Vec::with_capacity(poses.len());
        for chunk in poses.chunks(target.capacity() as usize) {
            let views: Vec<ViewUniform> = chunk
                .iter()
                .map(|p| ViewUniform::new(camera.view_proj(p), camera.eye(p)))
                .collect();
            let bytes = self.draw(target, &views, true)?;
            out.extend((0..chunk.len() as u32).map(|i| target.view_image(&bytes, i)));
        }
        Ok(out)
    }

    /// Renders one view.
    pub fn render_view(
        &mut self,
        pose: Pose2,
        camera: &CameraConfig,
    ) -> Result<RgbImage, RenderError> {
        Ok(self.render_views(&[pose], camera)?.remove(0))
    }

    /// The goal image of an episode: the robot's camera at the goal pose.
    pub fn render_goal(
        &mut self,
        episode: &Episode,
        camera: &CameraConfig,
    ) -> Result<RgbImage, RenderError> {
        self.render_view(Pose2::view_of(&episode.goal), camera)
    }

    /// A top-down orthographic map of the uploaded scene (no ceiling), with
    /// `pixels_per_metre` resolution, for reports to draw on.
    pub fn render_map(&mut self, pixels_per_metre: f64) -> Result<TopDownMap, RenderError> {
        let scene = self.scene.as_ref().ok_or(RenderError::NoScene)?;
        let b = scene.bounds;
        let w = (b.width() * pixels_per_metre).round().max(1.0) as u32;
        let h = (b.depth() * pixels_per_metre).round().max(1.0) as u32;
        self.check_size(w, h)?;
        let vp = top_down_view_proj(b.min, b.max, scene.top.max(1.0) + 1.0);
        let eye = glam::Vec3::new(
            ((b.min[0] + b.max[0]) / 2.0) as f32,
            ((b.min[1] + b.max[1]) / 2.0) as f32,
            100.0,
        );
        let target = Target::new(&self.gpu.device, w, h, (1, 1, 1), 1);
        let bytes = self.draw(&target, &[ViewUniform::new(vp, eye)], false)?;
        Ok(TopDownMap::new(target.view_image(&bytes, 0), b.min, b.max))
    }

    /// Draws view `i` into its slot of `target` (one render pass per layer, one
    /// submission), copies the used layers back and returns the mapped bytes.
    fn draw(
        &self,
        target: &Target,
        views: &[ViewUniform],
        first_person: bool,
    ) -> Result<Vec<u8>, RenderError> {
        let scene = self.scene.as_ref().ok_or(RenderError::NoScene)?;
        let device = &self.gpu.device;
        let queue = &self.gpu.queue;
        let n = views.len() as u32;
        debug_assert!(n <= target.capacity() && n <= self.view_capacity);
        let mut uniforms = vec![0u8; self.view_stride as usize * views.len()];
        for (i, v) in views.iter().enumerate() {
            let off = i * self.view_stride as usize;
            uniforms[off..off + std::mem::size_of::<ViewUniform>()]
                .copy_from_slice(bytemuck::bytes_of(v));
        }
        queue.write_buffer(&self.view_buffer, 0, &uniforms);
        let end = if first_person {
            scene.index_count
        } else {
            scene.ceiling_start
        };
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("wmnav frame"),
        });
        let used_layers = n.div_ceil(target.per_layer);
        for layer in 0..used_layers {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("wmnav views"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &target.layer_views[layer as usize],
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color {
                            r: 0.1,
                            g: 0.1,
                            b: 0.1,
                            a: 1.0,
                        }),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &target.depth_view,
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
            let views_here = (layer * target.per_layer)..(n.min((layer + 1) * target.per_layer));
            pass.set_pipeline(&self.scene_pipeline);
            pass.set_bind_group(1, &scene.bind_group, &[]);
            pass.set_vertex_buffer(0, scene.vertices.slice(..));
            pass.set_index_buffer(scene.indices.slice(..), wgpu::IndexFormat::Uint32);
            for i in views_here.clone() {
                self.bind_view(&mut pass, target, i);
                pass.draw_indexed(0..end, 0, 0..1);
            }
            if first_person {
                pass.set_pipeline(&self.sky_pipeline);
                for i in views_here {
                    self.bind_view(&mut pass, target, i);
                    pass.draw(0..3, 0..1);
                }
            }
        }
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &target.color,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &target.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(target.padded_row),
                    rows_per_image: Some(target.height()),
                },
            },
            wgpu::Extent3d {
                width: target.cols * target.tile_w,
                height: target.height(),
                depth_or_array_layers: used_layers,
            },
        );
        queue.submit([encoder.finish()]);
        let bytes = target.padded_row as u64 * target.height() as u64 * used_layers as u64;
        let slice = target.readback.slice(..bytes);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        device
            .poll(wgpu::PollType::Wait {
                submission_index: None,
                timeout: None,
            })
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        rx.recv()
            .map_err(|e| RenderError::Readback(e.to_string()))?
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        let data = slice
            .get_mapped_range()
            .map_err(|e| RenderError::Readback(e.to_string()))?
            .to_vec();
        target.readback.unmap();
        Ok(data)
    }

    /// Points the pass at view `i`: its tile's viewport and scissor, and its uniform.
    fn bind_view(&self, pass: &mut wgpu::RenderPass<'_>, target: &Target, i: u32) {
        let (_, x, y) = target.slot(i);
        pass.set_viewport(
            x as f32,
            y as f32,
            target.tile_w as f32,
            target.tile_h as f32,
            0.0,
            1.0,
        );
        pass.set_scissor_rect(x, y, target.tile_w, target.tile_h);
        pass.set_bind_group(
            0,
            &self.view_bind_group,
            &[(i as u64 * self.view_stride) as u32],
        );
    }

    /// Settings.
    pub fn config(&self) -> &RendererConfig {
        &self.config
    }
}
