//! Choosing the GPU backend and the device limits.
//!
//! - **Backend.** WebGPU where the browser has it, WebGL2 otherwise (wgpu's detection); on the
//!   web, `?renderer=webgl` or `?renderer=webgpu` forces one ([`RendererChoice::from_query`]).
//! - **Limits.** egui-wgpu asks every device for 8192-px textures, so a WebGL2 device that caps
//!   textures at 2048 or 4096 px would not start at all. The app asks for the adapter's own
//!   texture limit instead (at most 8192, [`device_limits`]); the image view then shrinks images
//!   to `max_texture_side` for display (see [`crate::image_view::display_image`]).

use crate::kiosk::UrlQuery;

/// Which GPU backend to use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum RendererChoice {
    /// WebGPU where it works, WebGL2 otherwise (natively: the platform's default).
    #[default]
    Auto,
    WebGl,
    WebGpu,
}

impl RendererChoice {
    /// `renderer=webgl|webgpu|auto` from a URL query (absent: auto); an unknown value is an error
    /// naming the accepted ones.
    pub fn from_query(query: &UrlQuery) -> Result<Self, String> {
        match query.get("renderer") {
            None | Some("auto") => Ok(Self::Auto),
            Some("webgl") | Some("webgl2") | Some("gl") => Ok(Self::WebGl),
            Some("webgpu") => Ok(Self::WebGpu),
            Some(other) => Err(format!(
                "unknown renderer {other:?} in the URL (use renderer=webgl or renderer=webgpu)"
            )),
        }
    }

    /// The wgpu backends this choice allows.
    pub fn backends(self) -> wgpu::Backends {
        match self {
            Self::Auto => wgpu::Backends::all(),
            Self::WebGl => wgpu::Backends::GL,
            Self::WebGpu => wgpu::Backends::BROWSER_WEBGPU,
        }
    }
}

/// egui-wgpu's largest texture (it sizes the depth buffer for 4k+ screens).
pub const PREFERRED_MAX_TEXTURE_PX: u32 = 8192;

/// The limits to ask a device for: wgpu's defaults for the backend (WebGL2's downlevel defaults
/// on GL), with the largest 2D texture the adapter supports, at most [`PREFERRED_MAX_TEXTURE_PX`].
pub fn device_limits(backend: wgpu::Backend, adapter_limits: &wgpu::Limits) -> wgpu::Limits {
    let base = if backend == wgpu::Backend::Gl {
        wgpu::Limits::downlevel_webgl2_defaults()
    } else {
        wgpu::Limits::default()
    };
    let max_tex = adapter_limits
        .max_texture_dimension_2d
        .min(PREFERRED_MAX_TEXTURE_PX);
    wgpu::Limits {
        max_texture_dimension_2d: max_tex,
        // The base's 1D limit must not exceed what the adapter has either.
        max_texture_dimension_1d: base
            .max_texture_dimension_1d
            .min(adapter_limits.max_texture_dimension_1d),
        ..base
    }
}

/// The wgpu setup for `choice`, with [`device_limits`].
pub fn wgpu_configuration(choice: RendererChoice) -> egui_wgpu::WgpuConfiguration {
    let mut config = egui_wgpu::WgpuConfiguration::default();
    if let egui_wgpu::WgpuSetup::CreateNew(create) = &mut config.wgpu_setup {
        if choice != RendererChoice::Auto {
            create.instance_descriptor.backends = choice.backends();
        }
        create.device_descriptor =
            std::sync::Arc::new(|adapter: &wgpu::Adapter| wgpu::DeviceDescriptor {
                label: Some("LILAC Studio device"),
                required_limits: device_limits(adapter.get_info().backend, &adapter.limits()),
                ..Default::default()
            });
    }
    config
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn texture_limit_follows_the_adapter_up_to_8192() {
        let small = wgpu::Limits {
            max_texture_dimension_2d: 2048,
            ..wgpu::Limits::downlevel_webgl2_defaults()
        };
        let l = device_limits(wgpu::Backend::Gl, &small);
        assert_eq!(l.max_texture_dimension_2d, 2048);
        assert!(l.max_texture_dimension_1d <= small.max_texture_dimension_1d);
        let big = wgpu::Limits {
            max_texture_dimension_2d: 16384,
            ..wgpu::Limits::default()
        };
        let l = device_limits(wgpu::Backend::Vulkan, &big);
        assert_eq!(l.max_texture_dimension_2d, 8192);
    }

    #[test]
    fn renderer_from_the_url() {
        let q = |s| RendererChoice::from_query(&UrlQuery::parse(s));
        assert_eq!(q(""), Ok(RendererChoice::Auto));
        assert_eq!(q("?renderer=webgl"), Ok(RendererChoice::WebGl));
        assert_eq!(q("?kiosk&renderer=webgpu"), Ok(RendererChoice::WebGpu));
        assert!(q("?renderer=vulkan").is_err());
        assert_eq!(RendererChoice::WebGl.backends(), wgpu::Backends::GL);
    }
}
