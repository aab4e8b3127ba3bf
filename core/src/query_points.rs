//! Query points inside a target box, on valid depth: what the app gives the flow model after the
//! user moves or resizes the box.
//!
//! The method: every pixel whose centre lies inside the box (pixel `(x, y)` has its centre at
//! `[x, y]`, the convention of the tracks) and, when there is a depth map, whose depth reading is
//! valid, is a candidate. From the candidates, `n` points are chosen by farthest-point sampling:
//! the first is the candidate nearest the box centre, each next one the candidate farthest from
//! those already chosen (ties go to the first candidate in row-major order). The points spread
//! over the valid part of the box whatever its shape (a box half off the table keeps its points on
//! the object), and the result depends on nothing but the box, `n` and the depth map, so it is the
//! same on every run and platform. Large boxes are thinned to at most [`MAX_CANDIDATES`]
//! candidates by a fixed row-major stride first, which keeps the cost bounded (n × candidates).
//!
//! A box with fewer valid candidates than `n` is an error ([`QueryPointError::TooFewValid`]), never
//! a panic or repeated points: the caller says so and keeps its previous points.

use crate::scene::DepthMap;

/// Candidates kept at most before farthest-point sampling (a fixed stride thins the rest).
pub const MAX_CANDIDATES: usize = 16_384;

/// Why no query points could be placed in a box.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum QueryPointError {
    #[error("the number of query points must be at least 1")]
    NoPoints,
    #[error("the box [{0:.1}, {1:.1}, {2:.1}, {3:.1}] is not a finite box with min < max")]
    BadBox(f64, f64, f64, f64),
    #[error("the box covers no pixel of the {0}x{1} image")]
    OutsideImage(u32, u32),
    #[error(
        "the box holds {valid} pixels with valid depth, fewer than the {needed} query points the model takes"
    )]
    TooFewValid { valid: usize, needed: usize },
}

/// `n` query points inside `bbox` (`[x_min, y_min, x_max, y_max]`, pixels) of an image of
/// `image_size` (`[width, height]`), each on a pixel with valid depth when `depth` is given, chosen
/// as the module docs describe.
pub fn resample_in_box(
    bbox: [f64; 4],
    n: usize,
    image_size: [u32; 2],
    depth: Option<&DepthMap>,
) -> Result<Vec<[f64; 2]>, QueryPointError> {
    if n == 0 {
        return Err(QueryPointError::NoPoints);
    }
    let [x0, y0, x1, y1] = bbox;
    if !bbox.iter().all(|v| v.is_finite()) || x1 <= x0 || y1 <= y0 {
        return Err(QueryPointError::BadBox(x0, y0, x1, y1));
    }
    let (w, h) = (image_size[0] as i64, image_size[1] as i64);
    // Pixel centres inside the box and inside the image.
    let xs = (x0.ceil().max(0.0) as i64, (x1.floor() as i64).min(w - 1));
    let ys = (y0.ceil().max(0.0) as i64, (y1.floor() as i64).min(h - 1));
    if xs.0 > xs.1 || ys.0 > ys.1 {
        return Err(QueryPointError::OutsideImage(image_size[0], image_size[1]));
    }
    let valid = |x: i64, y: i64| depth.is_none_or(|d| d.get(x, y).is_some());
    let mut candidates: Vec<[f64; 2]> = Vec::new();
    for y in ys.0..=ys.1 {
        for x in xs.0..=xs.1 {
            if valid(x, y) {
                candidates.push([x as f64, y as f64]);
            }
        }
    }
    if candidates.len() < n {
        return Err(QueryPointError::TooFewValid {
            valid: candidates.len(),
            needed: n,
        });
    }
    if candidates.len() > MAX_CANDIDATES {
        let stride = candidates.len().div_ceil(MAX_CANDIDATES);
        candidates = candidates.into_iter().step_by(stride).collect();
    }
    Ok(farthest_points(
        &candidates,
        n,
        [(x0 + x1) / 2.0, (y0 + y1) / 2.0],
    ))
}

fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}

/// Farthest-point sampling of `n ≤ candidates.len()` points, starting at the one nearest `seed`.
fn farthest_points(candidates: &[[f64; 2]], n: usize, seed: [f64; 2]) -> Vec<[f64; 2]> {
    let argmax = |v: &[f64]| {
        let mut best = 0;
        for (i, d) in v.iter().enumerate() {
            if *d > v[best] {
                best = i;
            }
        }
        best
    };
    let to_seed: Vec<f64> = candidates.iter().map(|c| -dist2(*c, seed)).collect();
    let mut chosen = Vec::with_capacity(n);
    let mut next = argmax(&to_seed);
    let mut nearest = vec![f64::INFINITY; candidates.len()];
    while chosen.len() < n {
        let p = candidates[next];
        chosen.push(p);
        for (d, c) in nearest.iter_mut().zip(candidates) {
            *d = d.min(dist2(*c, p));
        }
        next = argmax(&nearest);
    }
    chosen
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 40×30, valid (1.5 m) except a hole: columns 10..20 of rows 5..25 read 0.
    fn depth_with_hole() -> DepthMap {
        let (w, h) = (40u32, 30u32);
        let mut depth_m = vec![1.5f32; (w * h) as usize];
        for y in 5..25 {
            for x in 10..20 {
                depth_m[y * w as usize + x] = 0.0;
            }
        }
        DepthMap {
            width: w,
            height: h,
            depth_m,
        }
    }

    #[test]
    fn resampled_points_lie_in_the_box_on_valid_depth() {
        let depth = depth_with_hole();
        let bbox = [6.3, 3.6, 27.2, 22.9];
        let pts = resample_in_box(bbox, 32, [40, 30], Some(&depth)).expect("enough valid depth");
        assert_eq!(pts.len(), 32);
        for p in &pts {
            assert!(
                (bbox[0]..=bbox[2]).contains(&p[0]) && (bbox[1]..=bbox[3]).contains(&p[1]),
                "{p:?} outside the box"
            );
            assert!(
                depth.get(p[0] as i64, p[1] as i64).is_some(),
                "{p:?} on invalid depth"
            );
        }
        // Distinct points, spread over the box: some left of the hole, some right of it.
        let mut sorted = pts.clone();
        sorted.sort_by(|a, b| a.partial_cmp(b).expect("finite"));
        sorted.dedup();
        assert_eq!(sorted.len(), 32, "repeated points");
        assert!(pts.iter().any(|p| p[0] < 10.0) && pts.iter().any(|p| p[0] >= 20.0));
        // Deterministic.
        assert_eq!(
            resample_in_box(bbox, 32, [40, 30], Some(&depth)).as_ref(),
            Ok(&pts)
        );
    }

    #[test]
    fn a_box_with_too_few_valid_pixels_is_an_error() {
        let depth = depth_with_hole();
        // Inside the hole but for one column (x = 20) of 6 valid pixels.
        let r = resample_in_box([11.0, 8.0, 20.0, 13.0], 8, [40, 30], Some(&depth));
        assert_eq!(
            r,
            Err(QueryPointError::TooFewValid {
                valid: 6,
                needed: 8
            })
        );
        // All inside the hole.
        assert!(matches!(
            resample_in_box([11.0, 8.0, 18.0, 13.0], 1, [40, 30], Some(&depth)),
            Err(QueryPointError::TooFewValid { valid: 0, .. })
        ));
        assert!(matches!(
            resample_in_box([50.0, 8.0, 60.0, 13.0], 4, [40, 30], Some(&depth)),
            Err(QueryPointError::OutsideImage(40, 30))
        ));
        assert!(matches!(
            resample_in_box([5.0, 8.0, 5.0, f64::NAN], 4, [40, 30], Some(&depth)),
            Err(QueryPointError::BadBox(..))
        ));
        assert_eq!(
            resample_in_box([0.0, 0.0, 10.0, 10.0], 0, [40, 30], None),
            Err(QueryPointError::NoPoints)
        );
    }

    #[test]
    fn without_depth_every_pixel_in_the_box_counts_and_big_boxes_are_thinned() {
        let pts = resample_in_box([-0.5, -0.5, 639.5, 479.5], 32, [640, 480], None)
            .expect("a whole-image box");
        assert_eq!(pts.len(), 32);
        assert!(pts
            .iter()
            .all(|p| (0.0..=639.0).contains(&p[0]) && (0.0..=479.0).contains(&p[1])));
        // The first point is the candidate nearest the centre; the second is a far corner.
        assert!(dist2(pts[0], [319.5, 239.5]) < 4.0, "{:?}", pts[0]);
        assert!(dist2(pts[1], pts[0]) > 300.0f64.powi(2), "{:?}", pts[1]);
    }
}
