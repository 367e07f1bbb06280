//! GPU device creation shared by the window and the headless (offscreen) paths.
//!
//! The renderer never owns a surface, so both paths only differ in how the
//! adapter is chosen: headless takes whatever the environment offers (on CI
//! machines without a GPU that is a software rasteriser: Vulkan lavapipe or GL
//! llvmpipe), the window path asks for an adapter that can present to the
//! caller's surface.

/// What to install when no adapter exists; shared by the error message and docs.
const INSTALL_HINT: &str = "install a software adapter: \
`apt-get install -y --no-install-recommends mesa-vulkan-drivers libvulkan1` (Vulkan lavapipe) \
or `apt-get install -y libegl1 libegl-mesa0 libgl1-mesa-dri` (GL llvmpipe); \
WGPU_BACKEND=vulkan|gl forces one backend";

/// Everything needed to talk to one GPU device.
pub struct GpuContext {
    /// The instance the adapter came from (kept so surfaces can be created later).
    pub instance: wgpu::Instance,
    /// The chosen physical (or software) adapter.
    pub adapter: wgpu::Adapter,
    /// Logical device used to create all resources.
    pub device: wgpu::Device,
    /// Submission queue of `device`.
    pub queue: wgpu::Queue,
}

/// Errors from creating the device or reading results back from it.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    /// No adapter at all: typical for a container without a GPU or Mesa
    /// drivers. Carries wgpu's account of which backends were tried.
    #[error("no graphics adapter found ({0}); {INSTALL_HINT}")]
    NoAdapter(#[source] wgpu::RequestAdapterError),
    /// An adapter exists but refused to create a device.
    #[error("could not create a GPU device: {0}")]
    RequestDevice(#[source] wgpu::RequestDeviceError),
    /// Mapping or reading a readback buffer failed.
    #[error("GPU readback failed: {0}")]
    Readback(String),
    /// A validation or out-of-memory error was reported by an error scope.
    #[error("GPU error while rendering: {0}")]
    Device(String),
}

impl GpuContext {
    /// Headless device (no surface), instance from env (WGPU_BACKEND respected)
    /// via `InstanceDescriptor::new_without_display_handle_from_env()`.
    ///
    /// `WGPU_ADAPTER_NAME` and `WGPU_POWER_PREF` are honoured as well, through
    /// wgpu's own environment helper.
    pub fn headless() -> Result<Self, GpuError> {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = pollster::block_on(wgpu::util::initialize_adapter_from_env_or_default(
            &instance, None,
        ))
        .map_err(GpuError::NoAdapter)?;
        log::info!("headless adapter: {}", describe_adapter(&adapter));
        Self::from_adapter(instance, adapter)
    }

    /// For a window: the caller passes an instance it created with a display
    /// handle plus the surface; picks an adapter compatible with the surface.
    pub fn for_surface(
        instance: wgpu::Instance,
        surface: &wgpu::Surface<'_>,
    ) -> Result<Self, GpuError> {
        let adapter = pollster::block_on(wgpu::util::initialize_adapter_from_env_or_default(
            &instance,
            Some(surface),
        ))
        .map_err(GpuError::NoAdapter)?;
        log::info!("window adapter: {}", describe_adapter(&adapter));
        Self::from_adapter(instance, adapter)
    }

    /// One-line description, e.g. "Vulkan: llvmpipe (Cpu)".
    pub fn describe(&self) -> String {
        describe_adapter(&self.adapter)
    }

    fn from_adapter(instance: wgpu::Instance, adapter: wgpu::Adapter) -> Result<Self, GpuError> {
        // Ask for everything the adapter offers: software adapters report
        // generous limits, and the simulation side may want large storage
        // buffers; the defaults would needlessly cap them.
        let desc = wgpu::DeviceDescriptor {
            label: Some("drape device"),
            required_limits: adapter.limits(),
            ..Default::default()
        };
        let (device, queue) =
            pollster::block_on(adapter.request_device(&desc)).map_err(GpuError::RequestDevice)?;
        Ok(Self {
            instance,
            adapter,
            device,
            queue,
        })
    }
}

fn describe_adapter(adapter: &wgpu::Adapter) -> String {
    let info = adapter.get_info();
    format!("{:?}: {} ({:?})", info.backend, info.name, info.device_type)
}
