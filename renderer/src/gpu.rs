//! Adapter and device selection: Vulkan (Mesa's lavapipe on a machine without a GPU) or GL,
//! forced with `NEKTON_BACKEND=vulkan|gl`.

use std::sync::{Arc, Mutex};

use crate::RenderError;

/// Environment variable that forces a backend: `vulkan` or `gl`.
pub const BACKEND_ENV: &str = "NEKTON_BACKEND";

/// The backends to try for a `NEKTON_BACKEND` value (`None`: unset).
pub fn backends_from_env(value: Option<&str>) -> Result<wgpu::Backends, RenderError> {
    match value.map(str::trim) {
        None | Some("") => Ok(wgpu::Backends::VULKAN | wgpu::Backends::GL),
        Some(v) if v.eq_ignore_ascii_case("vulkan") => Ok(wgpu::Backends::VULKAN),
        Some(v) if v.eq_ignore_ascii_case("gl") => Ok(wgpu::Backends::GL),
        Some(v) => Err(RenderError::BadBackend(v.to_owned())),
    }
}

/// A device, its queue, and the first validation error it reported (wgpu reports them
/// asynchronously; the renderer turns them into [`RenderError::Gpu`]).
pub(crate) struct Gpu {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub adapter_name: String,
    pub errors: Arc<Mutex<Option<String>>>,
}

impl Gpu {
    /// Opens the adapter the environment selects.
    pub fn new() -> Result<Self, RenderError> {
        let env = std::env::var(BACKEND_ENV).ok();
        let backends = backends_from_env(env.as_deref())?;
        // One backend at a time, Vulkan first: GL (EGL) is only initialised when needed.
        let adapter = [wgpu::Backends::VULKAN, wgpu::Backends::GL]
            .into_iter()
            .filter(|b| backends.contains(*b))
            .find_map(request_adapter)
            .ok_or_else(|| RenderError::NoAdapter {
                backends: format!("{backends:?}"),
            })?;
        let info = adapter.get_info();
        let adapter_name = format!("{} ({:?})", info.name, info.backend);
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("nekton-renderer"),
            required_features: wgpu::Features::empty(),
            required_limits: wgpu::Limits {
                max_texture_dimension_2d: limits.max_texture_dimension_2d,
                ..wgpu::Limits::downlevel_defaults()
            },
            ..Default::default()
        }))
        .map_err(|e| RenderError::Device {
            adapter: adapter_name.clone(),
            message: e.to_string(),
        })?;
        let errors: Arc<Mutex<Option<String>>> = Arc::default();
        let sink = Arc::clone(&errors);
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut slot) = sink.lock() {
                slot.get_or_insert_with(|| e.to_string().replace('\n', " "));
            }
        }));
        Ok(Self {
            device,
            queue,
            adapter_name,
            errors,
        })
    }

    /// The first error the device reported, if any (then the renderer is unusable).
    pub fn check(&self) -> Result<(), RenderError> {
        match self.errors.lock() {
            Ok(slot) => match slot.as_ref() {
                Some(e) => Err(RenderError::Gpu(e.clone())),
                None => Ok(()),
            },
            Err(_) => Err(RenderError::Gpu("error handler poisoned".to_owned())),
        }
    }

    /// The largest 2-D texture side the device accepts.
    pub fn max_texture_side(&self) -> u32 {
        self.device.limits().max_texture_dimension_2d
    }
}

/// The preferred adapter of one backend, if it has any.
fn request_adapter(backend: wgpu::Backends) -> Option<wgpu::Adapter> {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = backend;
    let instance = wgpu::Instance::new(desc);
    let options = wgpu::RequestAdapterOptions {
        power_preference: wgpu::PowerPreference::HighPerformance,
        force_fallback_adapter: false,
        compatible_surface: None,
        apply_limit_buckets: false,
    };
    pollster::block_on(instance.request_adapter(&options)).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backend_names_parse() {
        assert_eq!(
            backends_from_env(Some("vulkan")).ok(),
            Some(wgpu::Backends::VULKAN)
        );
        assert_eq!(backends_from_env(Some("GL")).ok(), Some(wgpu::Backends::GL));
        assert!(backends_from_env(None).is_ok_and(|b| b.contains(wgpu::Backends::VULKAN)));
        let e = backends_from_env(Some("metal")).expect_err("unknown backend");
        assert!(e.to_string().contains("vulkan or gl"), "{e}");
    }

    #[test]
    fn missing_adapter_message_is_one_line_and_says_what_to_install() {
        let e = RenderError::NoAdapter {
            backends: "VULKAN".to_owned(),
        };
        let msg = e.to_string();
        assert!(
            !msg.contains('\n') && msg.contains("mesa-vulkan-drivers"),
            "{msg}"
        );
    }
}
