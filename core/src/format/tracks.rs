//! Flow tracks `tracks[t][n] = [x, y]` (pixels of the image, H steps × N points, step 0 first):
//! the one shape check every reader applies ([`check_tracks`], used for `episode.json`) and the one
//! reader of a flow file `{"tracks": H x N x [x, y]}` ([`read_flow_json`]), e.g. a flow predicted
//! elsewhere and handed to `lilac trajectory --flow`.

use std::path::{Path, PathBuf};

/// What is wrong with a tracks array.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TracksError {
    #[error("tracks[{step}] has {points} points but tracks[0] has {expected}: tracks must be H x N x [x, y]")]
    Ragged {
        step: usize,
        points: usize,
        expected: usize,
    },
    #[error("tracks[{step}] holds a non-finite point {point:?}")]
    NonFinite { step: usize, point: [f64; 2] },
    #[error("tracks[{step}] holds the point {point:?}, beyond the ±{max} px limit of any image")]
    OutOfRange {
        step: usize,
        point: [f64; 2],
        max: f64,
    },
    #[error("tracks are empty")]
    Empty,
}

/// Checks that `tracks` is H × N × `[x, y]` with finite coordinates. Empty tracks (H = 0, or N = 0
/// at every step) pass: episodes without tracks are valid; [`read_flow_json`] rejects them.
pub fn check_tracks(tracks: &[Vec<[f64; 2]>]) -> Result<(), TracksError> {
    let expected = tracks.first().map_or(0, |s| s.len());
    for (step, points) in tracks.iter().enumerate() {
        if points.len() != expected {
            return Err(TracksError::Ragged {
                step,
                points: points.len(),
                expected,
            });
        }
        if let Some(p) = points
            .iter()
            .find(|p| !(p[0].is_finite() && p[1].is_finite()))
        {
            return Err(TracksError::NonFinite { step, point: *p });
        }
        if let Some(p) = points
            .iter()
            .find(|p| !(crate::limits::pixel_ok(p[0]) && crate::limits::pixel_ok(p[1])))
        {
            return Err(TracksError::OutOfRange {
                step,
                point: *p,
                max: crate::limits::MAX_ABS_PIXEL,
            });
        }
    }
    Ok(())
}

/// Why a flow file could not be read; each variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum FlowFileError {
    #[error("{path}: cannot read")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: expected {{\"tracks\": H x N x [x, y]}}")]
    Json {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    #[error("{path}: {source}")]
    Tracks {
        path: PathBuf,
        #[source]
        source: TracksError,
    },
}

/// Parses flow JSON text `{"tracks": H x N x [x, y]}` (other fields are ignored) and checks it
/// with [`check_tracks`]; at least one step of at least one point. `path` is only used in messages.
pub fn flow_from_json_str(text: &str, path: &Path) -> Result<crate::flow::Tracks, FlowFileError> {
    #[derive(serde::Deserialize)]
    struct FlowFile {
        tracks: crate::flow::Tracks,
    }
    let f: FlowFile = serde_json::from_str(text).map_err(|source| FlowFileError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    let tracks_err = |source| FlowFileError::Tracks {
        path: path.to_path_buf(),
        source,
    };
    if f.tracks.first().is_none_or(|s| s.is_empty()) {
        return Err(tracks_err(TracksError::Empty));
    }
    check_tracks(&f.tracks).map_err(tracks_err)?;
    Ok(f.tracks)
}

/// Reads a flow file `{"tracks": H x N x [x, y]}` (see [`flow_from_json_str`]).
pub fn read_flow_json(path: &Path) -> Result<crate::flow::Tracks, FlowFileError> {
    let text = crate::limits::read_text(path).map_err(|source| FlowFileError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    flow_from_json_str(&text, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepts_h_by_n_and_empty_tracks() {
        assert_eq!(check_tracks(&[]), Ok(()));
        assert_eq!(check_tracks(&[vec![[1.0, 2.0]], vec![[3.0, 4.0]]]), Ok(()));
    }

    #[test]
    fn names_the_ragged_or_non_finite_step() {
        let ragged = [
            vec![[0.0, 0.0]; 3],
            vec![[0.0, 0.0]; 3],
            vec![[0.0, 0.0]; 2],
        ];
        let e = check_tracks(&ragged).unwrap_err();
        assert_eq!(
            e,
            TracksError::Ragged {
                step: 2,
                points: 2,
                expected: 3
            }
        );
        assert!(e.to_string().contains("tracks[2]") && e.to_string().contains("H x N"));
        let nan = [vec![[0.0, 0.0]], vec![[f64::NAN, 1.0]]];
        assert!(matches!(
            check_tracks(&nan),
            Err(TracksError::NonFinite { step: 1, .. })
        ));
    }

    #[test]
    fn flow_files_need_points_and_the_tracks_field() {
        let p = Path::new("flow.json");
        let t = flow_from_json_str(r#"{"tracks": [[[1, 2]], [[3, 4.5]]], "other": 1}"#, p).unwrap();
        assert_eq!(t, vec![vec![[1.0, 2.0]], vec![[3.0, 4.5]]]);
        for empty in [r#"{"tracks": []}"#, r#"{"tracks": [[]]}"#] {
            let e = flow_from_json_str(empty, p).unwrap_err();
            assert!(matches!(
                e,
                FlowFileError::Tracks {
                    source: TracksError::Empty,
                    ..
                }
            ));
            assert!(e.to_string().starts_with("flow.json: tracks are empty"));
        }
        let e = flow_from_json_str(r#"{"track": 1}"#, p).unwrap_err();
        assert!(matches!(e, FlowFileError::Json { .. }), "{e}");
        let e = flow_from_json_str(r#"{"tracks": [[[1, 2]], []]}"#, p).unwrap_err();
        assert!(matches!(
            e,
            FlowFileError::Tracks {
                source: TracksError::Ragged { step: 1, .. },
                ..
            }
        ));
        let e = read_flow_json(Path::new("/nonexistent/flow.json")).unwrap_err();
        assert!(matches!(e, FlowFileError::Io { .. }));
    }
}
