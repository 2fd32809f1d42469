//! Picking a wgpu adapter and device for off-screen work, with explicit
//! backends so that no display server is ever probed.

use serde::{Deserialize, Serialize};

/// Which graphics API to use.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BackendChoice {
    /// The platform's native API: Vulkan (Linux, Windows; Mesa's lavapipe
    /// without a GPU), Metal (macOS), DX12 (Windows).
    #[default]
    Auto,
    /// Vulkan only.
    Vulkan,
    /// Metal only.
    Metal,
    /// DirectX 12 only.
    Dx12,
}

impl BackendChoice {
    fn backends(self) -> wgpu::Backends {
        match self {
            BackendChoice::Auto => {
                wgpu::Backends::VULKAN | wgpu::Backends::METAL | wgpu::Backends::DX12
            }
            BackendChoice::Vulkan => wgpu::Backends::VULKAN,
            BackendChoice::Metal => wgpu::Backends::METAL,
            BackendChoice::Dx12 => wgpu::Backends::DX12,
        }
    }
}

/// The adapter a renderer runs on, as reported to users and written beside benchmark figures.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct AdapterReport {
    /// Device name, e.g. "llvmpipe (LLVM 15.0.6, 256 bits)".
    pub name: String,
    /// Backend, e.g. "Vulkan".
    pub backend: String,
    /// Device type: DiscreteGpu, IntegratedGpu, Cpu, ...
    pub device_type: String,
    /// Driver name and version.
    pub driver: String,
}

impl std::fmt::Display for AdapterReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} ({}, {}, {})",
            self.name, self.backend, self.device_type, self.driver
        )
    }
}

/// Why no device could be opened.
#[derive(Debug, thiserror::Error)]
pub enum CreateRendererError {
    /// No adapter on the chosen backends.
    #[error(
        "no graphics adapter found on {backends:?}: {source}. Without a GPU install Mesa's software \
         Vulkan driver (Debian/Ubuntu: `sudo apt-get install -y mesa-vulkan-drivers`); with a GPU \
         install its Vulkan driver. Check with `vulkaninfo --summary`."
    )]
    NoAdapter {
        /// Backends searched.
        backends: wgpu::Backends,
        /// wgpu's reason.
        source: wgpu::RequestAdapterError,
    },
    /// The adapter refused a device.
    #[error("the adapter {adapter} refused a device: {source}")]
    Device {
        /// The adapter.
        adapter: String,
        /// wgpu's reason.
        source: wgpu::RequestDeviceError,
    },
}

/// An open device and its queue.
pub struct GpuContext {
    /// The device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// What it is.
    pub adapter: AdapterReport,
    /// Limits of the device.
    pub limits: wgpu::Limits,
}

impl GpuContext {
    /// Opens the best adapter on the chosen backends.
    pub fn new(choice: BackendChoice) -> Result<Self, CreateRendererError> {
        let backends = choice.backends();
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = backends;
        let instance = wgpu::Instance::new(desc);
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            apply_limit_buckets: false,
        }))
        .map_err(|source| CreateRendererError::NoAdapter { backends, source })?;
        let info = adapter.get_info();
        let report = AdapterReport {
            name: info.name.clone(),
            backend: format!("{:?}", info.backend),
            device_type: format!("{:?}", info.device_type),
            driver: format!("{} {}", info.driver, info.driver_info)
                .trim()
                .to_string(),
        };
        let limits = wgpu::Limits::default().using_resolution(adapter.limits());
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("wmnav"),
            required_features: wgpu::Features::empty(),
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|source| CreateRendererError::Device {
            adapter: report.to_string(),
            source,
        })?;
        tracing::info!(adapter = %report, "opened graphics device");
        Ok(GpuContext {
            device,
            queue,
            adapter: report,
            limits,
        })
    }
}
