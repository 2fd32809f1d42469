// wmnav scene shader: extruded scene geometry with procedural materials,
// directional + ambient light, and a sky gradient behind everything.

struct View {
    view_proj: mat4x4<f32>,
    inv_view_proj: mat4x4<f32>,
    eye: vec4<f32>,
};

struct Globals {
    // xyz: direction the light comes from (normalised); w: sun intensity.
    sun: vec4<f32>,
    // x: ambient; y: 1 when the sky is drawn (outdoor).
    params: vec4<f32>,
    sky_zenith: vec4<f32>,
    sky_horizon: vec4<f32>,
    // The clear colour seen where nothing is drawn indoors.
    void_colour: vec4<f32>,
};

struct Material {
    colour: vec4<f32>,
    secondary: vec4<f32>,
    // x: pattern (0 solid, 1 checker, 2 stripes, 3 bricks, 4 noise); y: scale in metres.
    params: vec4<f32>,
};

@group(0) @binding(0) var<uniform> view: View;
@group(1) @binding(0) var<uniform> globals: Globals;
@group(1) @binding(1) var<storage, read> materials: array<Material>;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
    @location(3) material: u32,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal: vec3<f32>,
    @location(1) uv: vec2<f32>,
    @location(2) @interpolate(flat) material: u32,
};

@vertex
fn vs_scene(v: VertexIn) -> VertexOut {
    var out: VertexOut;
    out.clip = view.view_proj * vec4<f32>(v.position, 1.0);
    out.normal = v.normal;
    out.uv = v.uv;
    out.material = v.material;
    return out;
}

fn hash2(p: vec2<f32>) -> f32 {
    let q = fract(p * vec2<f32>(0.1031, 0.1030));
    let r = q + dot(q, q.yx + 33.33);
    return fract((r.x + r.y) * r.x);
}

fn value_noise(p: vec2<f32>) -> f32 {
    let i = floor(p);
    let f = fract(p);
    let u = f * f * (3.0 - 2.0 * f);
    let a = hash2(i);
    let b = hash2(i + vec2<f32>(1.0, 0.0));
    let c = hash2(i + vec2<f32>(0.0, 1.0));
    let d = hash2(i + vec2<f32>(1.0, 1.0));
    return mix(mix(a, b, u.x), mix(c, d, u.x), u.y);
}

fn pattern_colour(m: Material, uv: vec2<f32>) -> vec3<f32> {
    let kind = u32(m.params.x + 0.5);
    let s = max(m.params.y, 1e-3);
    let p = uv / s;
    var t = 0.0;
    if kind == 1u {
        // Checker.
        let c = floor(p.x) + floor(p.y);
        t = select(0.0, 1.0, c - 2.0 * floor(c / 2.0) > 0.5);
    } else if kind == 2u {
        // Stripes across u.
        t = select(0.0, 1.0, fract(p.x) > 0.5);
    } else if kind == 3u {
        // Running-bond bricks, twice as long as high, mortar in the secondary colour.
        let row = floor(p.y);
        let shift = select(0.0, 0.5, row - 2.0 * floor(row / 2.0) > 0.5);
        let bx = fract(p.x * 0.5 + shift);
        let by = fract(p.y);
        t = select(0.0, 1.0, by < 0.1 || bx < 0.05);
    } else if kind == 4u {
        t = value_noise(p) * 0.7 + value_noise(p * 2.7 + 17.0) * 0.3;
    }
    return mix(m.colour.rgb, m.secondary.rgb, t);
}

@fragment
fn fs_scene(in: VertexOut) -> @location(0) vec4<f32> {
    let m = materials[in.material];
    let base = pattern_colour(m, in.uv);
    let n = normalize(in.normal);
    let diffuse = max(dot(n, globals.sun.xyz), 0.0) * globals.sun.w;
    let light = globals.params.x + diffuse;
    return vec4<f32>(clamp(base * light, vec3<f32>(0.0), vec3<f32>(1.0)), 1.0);
}

struct SkyOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) ndc: vec2<f32>,
};

// One triangle covering the viewport at the far plane; drawn after the scene
// with depth test LessEqual, so it fills only what the scene left empty.
@vertex
fn vs_sky(@builtin(vertex_index) i: u32) -> SkyOut {
    let x = f32(i32(i & 1u) * 4 - 1);
    let y = f32(i32(i >> 1u) * 4 - 1);
    var out: SkyOut;
    out.clip = vec4<f32>(x, y, 1.0, 1.0);
    out.ndc = vec2<f32>(x, y);
    return out;
}

@fragment
fn fs_sky(in: SkyOut) -> @location(0) vec4<f32> {
    if globals.params.y < 0.5 {
        return vec4<f32>(globals.void_colour.rgb, 1.0);
    }
    let far = view.inv_view_proj * vec4<f32>(in.ndc, 1.0, 1.0);
    let dir = normalize(far.xyz / far.w - view.eye.xyz);
    let up = clamp(dir.z, 0.0, 1.0);
    let t = pow(up, 0.6);
    return vec4<f32>(mix(globals.sky_horizon.rgb, globals.sky_zenith.rgb, t), 1.0);
}
