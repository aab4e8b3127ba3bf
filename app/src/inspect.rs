//! What the pointer is over: the pixel under the cursor in the image view, its depth in metres and
//! the 3D point it unprojects to (camera frame, OpenCV optical axes), or why there is none; the
//! cloud point under the cursor in the 3D view (picked by [`crate::pick`]) with the pixel it
//! projects to and its depth; and
//! whether the arrow's endpoints sit on valid depth (an arrow whose start has no depth cannot be
//! lifted to 3D where it points).

use lilac_core::camera::PinholeCamera;
use lilac_core::scene::DepthMap;
use lilac_core::visual_prompt::Arrow;

/// The depth at pixel `px` (nearest pixel), metres; `None` off the map or on an invalid reading.
pub fn depth_at_m(depth: &DepthMap, px: [f64; 2]) -> Option<f64> {
    let (x, y) = (px[0].round(), px[1].round());
    if !x.is_finite() || !y.is_finite() {
        return None;
    }
    depth.get(x as i64, y as i64).map(f64::from)
}

/// One line for the status bar: `pixel (x, y) · depth d m · camera (X, Y, Z) m`, or `no depth`.
pub fn hover_readout(depth: Option<&DepthMap>, camera: &PinholeCamera, px: [f64; 2]) -> String {
    let pixel = format!("pixel ({:.1}, {:.1})", px[0], px[1]);
    let Some(depth) = depth else {
        return format!("{pixel} · this episode has no depth");
    };
    match depth_at_m(depth, px) {
        Some(d_m) => {
            let p = camera.unproject(px, d_m);
            format!(
                "{pixel} · depth {d_m:.3} m · camera ({:.3}, {:.3}, {:.3}) m",
                p[0], p[1], p[2]
            )
        }
        None => format!("{pixel} · no depth here"),
    }
}

/// One line for the status bar about cloud point `p` (camera frame, metres):
/// `cloud point (X, Y, Z) m · pixel (x, y) · depth d m`.
pub fn cloud_point_readout(camera: &PinholeCamera, p: [f32; 3]) -> String {
    let q = [p[0] as f64, p[1] as f64, p[2] as f64];
    let pixel = match camera.project(q) {
        Some(px) => format!("pixel ({:.1}, {:.1})", px[0], px[1]),
        None => "behind the camera".into(),
    };
    format!(
        "cloud point ({:.3}, {:.3}, {:.3}) m · {pixel} · depth {:.3} m",
        q[0], q[1], q[2], q[2]
    )
}

/// Warnings for arrow endpoints on invalid depth (empty when both are fine or there is no depth).
pub fn arrow_depth_warnings(depth: Option<&DepthMap>, arrow: Option<&Arrow>) -> Vec<String> {
    let (Some(depth), Some(a)) = (depth, arrow) else {
        return Vec::new();
    };
    [("start", a.start), ("end", a.end)]
        .into_iter()
        .filter(|(_, p)| depth_at_m(depth, *p).is_none())
        .map(|(name, p)| {
            format!(
                "the arrow's {name} ({:.0}, {:.0}) is on invalid depth",
                p[0], p[1]
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn depth() -> DepthMap {
        // 4×2, one invalid reading (0) at (1, 0).
        DepthMap {
            width: 4,
            height: 2,
            depth_m: vec![1.0, 0.0, 1.0, 1.0, 2.0, 2.0, 2.0, 2.0],
        }
    }

    #[test]
    fn the_readout_gives_depth_and_the_unprojected_point() {
        let cam = PinholeCamera::centred(4, 2, 2.0);
        let text = hover_readout(Some(&depth()), &cam, [3.0, 1.0]);
        let p = cam.unproject([3.0, 1.0], 2.0);
        assert!(text.contains("depth 2.000 m"), "{text}");
        assert!(
            text.contains(&format!("({:.3}, {:.3}, {:.3}) m", p[0], p[1], p[2])),
            "{text}"
        );
        assert!(hover_readout(Some(&depth()), &cam, [1.2, 0.1]).ends_with("no depth here"));
        assert!(hover_readout(Some(&depth()), &cam, [9.0, 0.0]).ends_with("no depth here"));
        assert!(hover_readout(None, &cam, [1.0, 1.0]).ends_with("has no depth"));
    }

    #[test]
    fn the_cloud_readout_gives_the_pixel_the_point_came_from() {
        let cam = PinholeCamera::centred(4, 2, 2.0);
        let p = cam.unproject([3.0, 1.0], 2.0);
        let text = cloud_point_readout(&cam, [p[0] as f32, p[1] as f32, p[2] as f32]);
        assert!(text.contains("pixel (3.0, 1.0)"), "{text}");
        assert!(text.ends_with("depth 2.000 m"), "{text}");
        assert!(cloud_point_readout(&cam, [0.0, 0.0, -1.0]).contains("behind the camera"));
    }

    #[test]
    fn endpoints_on_invalid_depth_are_named() {
        let a = Arrow::new([1.0, 0.0], [3.0, 1.0]);
        let w = arrow_depth_warnings(Some(&depth()), Some(&a));
        assert_eq!(w.len(), 1);
        assert!(w[0].contains("start"), "{w:?}");
        assert!(arrow_depth_warnings(None, Some(&a)).is_empty());
        let ok = Arrow::new([0.0, 0.0], [3.0, 1.0]);
        assert!(arrow_depth_warnings(Some(&depth()), Some(&ok)).is_empty());
    }
}
