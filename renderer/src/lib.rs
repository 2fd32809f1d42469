//! Off-screen wgpu renderer: first-person views, goal images and top-down maps (issue 3; not built yet).
