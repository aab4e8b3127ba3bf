//! Loaders of loose RGB-D files, intrinsics, episodes and sessions: bad inputs give clear errors naming
//! the file and the problem; good inputs decode to the right numbers. All files are generated here in a
//! temporary folder.

use std::path::{Path, PathBuf};

use lilac_core::camera::PinholeCamera;
use lilac_core::format::LoadedEpisode;
use lilac_core::geometry;
use lilac_core::scene::{self, DepthEncoding, Intrinsics, SceneError};
use lilac_core::session::{
    self, EditKind, Session, SessionError, SessionFile, SESSION_SCHEMA_VERSION,
};
use lilac_core::visual_prompt::{Arrow, PromptErrorLabel};

/// A fresh, empty temporary folder for one test.
fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lilac-loaders-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Asserts that `err`'s message contains every part.
fn assert_mentions(err: &dyn std::fmt::Display, parts: &[&str]) {
    let msg = err.to_string();
    for p in parts {
        assert!(
            msg.contains(p),
            "error message {msg:?} should mention {p:?}"
        );
    }
}

fn write_rgb(path: &Path, w: u32, h: u32) {
    let img =
        image::RgbImage::from_fn(w, h, |x, y| image::Rgb([(x * 10) as u8, (y * 10) as u8, 7]));
    img.save(path).unwrap();
}

fn write_depth16(path: &Path, w: u32, h: u32, raw: impl Fn(u32, u32) -> u16) {
    let img = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_fn(w, h, |x, y| {
        image::Luma([raw(x, y)])
    });
    img.save(path).unwrap();
}

fn pgm_bytes(w: u32, h: u32, maxval: u32, samples: &[u16]) -> Vec<u8> {
    let mut b = format!("P5\n# NYU raw disparity\n{w} {h}\n{maxval}\n").into_bytes();
    for s in samples {
        b.extend_from_slice(&s.to_le_bytes());
    }
    b
}

fn p(path: &Path) -> String {
    path.display().to_string()
}

fn png16() -> DepthEncoding {
    DepthEncoding::Png16 { scale: 0.001 }
}

// ---------------------------------------------------------------------------------------------
// Bad inputs
// ---------------------------------------------------------------------------------------------

#[test]
fn missing_colour_file() {
    let dir = temp_dir("missing");
    let rgb = dir.join("nope.png");
    let err = scene::load_loose(&rgb, None, None).unwrap_err();
    assert!(matches!(err, SceneError::Io { .. }));
    assert_mentions(&err, &[&p(&rgb), "cannot read"]);
}

#[test]
fn missing_depth_file() {
    let dir = temp_dir("missing-depth");
    let rgb = dir.join("c.png");
    write_rgb(&rgb, 4, 3);
    let depth = dir.join("d.png");
    let err = scene::load_loose(&rgb, Some((&depth, png16())), None).unwrap_err();
    assert_mentions(&err, &[&p(&depth), "cannot read"]);
}

#[test]
fn not_an_image() {
    let dir = temp_dir("not-image");
    let rgb = dir.join("notes.png");
    std::fs::write(&rgb, b"these are my notes, not a picture").unwrap();
    let err = scene::load_loose(&rgb, None, None).unwrap_err();
    assert_mentions(&err, &[&p(&rgb), "not a readable image"]);
}

#[test]
fn empty_colour_file() {
    let dir = temp_dir("empty");
    let rgb = dir.join("empty.png");
    std::fs::write(&rgb, b"").unwrap();
    let err = scene::load_loose(&rgb, None, None).unwrap_err();
    assert_mentions(&err, &[&p(&rgb), "empty"]);
}

#[test]
fn truncated_png() {
    let dir = temp_dir("truncated");
    let full = dir.join("full.png");
    write_rgb(&full, 64, 48);
    let bytes = std::fs::read(&full).unwrap();
    let rgb = dir.join("cut.png");
    std::fs::write(&rgb, &bytes[..bytes.len() / 2]).unwrap();
    let err = scene::load_loose(&rgb, None, None).unwrap_err();
    assert!(matches!(err, SceneError::Decode { .. }), "{err}");
    assert_mentions(&err, &[&p(&rgb), "not a readable image"]);

    // A truncated depth PNG, too.
    let d_full = dir.join("d_full.png");
    write_depth16(&d_full, 64, 48, |x, y| (x * y) as u16 + 1);
    let bytes = std::fs::read(&d_full).unwrap();
    let depth = dir.join("d_cut.png");
    std::fs::write(&depth, &bytes[..bytes.len() - 30]).unwrap();
    let err = scene::load_loose(&full, Some((&depth, png16())), None).unwrap_err();
    assert_mentions(&err, &[&p(&depth)]);
}

#[test]
fn colour_depth_size_mismatch() {
    let dir = temp_dir("mismatch");
    let rgb = dir.join("c.png");
    let depth = dir.join("d.png");
    write_rgb(&rgb, 8, 6);
    write_depth16(&depth, 4, 3, |_, _| 1000);
    let err = scene::load_loose(&rgb, Some((&depth, png16())), None).unwrap_err();
    assert_mentions(&err, &[&p(&rgb), &p(&depth), "8x6", "4x3", "aligned"]);
}

#[test]
fn eight_bit_depth() {
    let dir = temp_dir("depth8");
    let rgb = dir.join("c.png");
    let depth = dir.join("d8.png");
    write_rgb(&rgb, 4, 3);
    image::GrayImage::from_fn(4, 3, |_, _| image::Luma([100u8]))
        .save(&depth)
        .unwrap();
    let err = scene::load_loose(&rgb, Some((&depth, png16())), None).unwrap_err();
    assert_mentions(&err, &[&p(&depth), "8-bit", "16-bit"]);
}

#[test]
fn rgb_image_given_as_depth() {
    let dir = temp_dir("rgb-as-depth");
    let rgb = dir.join("c.png");
    write_rgb(&rgb, 4, 3);
    let err = scene::load_loose(&rgb, Some((&rgb, png16())), None).unwrap_err();
    assert_mentions(&err, &[&p(&rgb), "colour image", "not a depth map"]);

    // A JPEG given as depth names its format.
    let jpg = dir.join("c.jpg");
    image::RgbImage::from_pixel(4, 3, image::Rgb([1, 2, 3]))
        .save(&jpg)
        .unwrap();
    let err = scene::load_loose(&rgb, Some((&jpg, png16())), None).unwrap_err();
    assert_mentions(&err, &[&p(&jpg), "Jpeg", "16-bit greyscale PNG"]);
}

#[test]
fn depth_given_as_colour() {
    let dir = temp_dir("depth-as-rgb");
    let depth = dir.join("d.png");
    write_depth16(&depth, 4, 3, |_, _| 1000);
    let err = scene::load_loose(&depth, None, None).unwrap_err();
    assert_mentions(&err, &[&p(&depth), "depth map", "not a colour image"]);
}

#[test]
fn bad_intrinsics_values() {
    for (text, expect) in [
        ("0,525,319.5,239.5", "fx must be a finite positive"),
        ("525,-1,319.5,239.5", "fy must be a finite positive"),
        ("NaN,525,319.5,239.5", "fx must be a finite positive"),
        ("525,525,-3,239.5", "cx must be a finite non-negative"),
        ("525,525,319.5,inf", "cy must be a finite non-negative"),
        ("525,525,319.5", "expected 4 comma-separated numbers"),
        (
            "525,525,319.5,239.5,1",
            "expected 4 comma-separated numbers",
        ),
        ("525,525,abc,239.5", "cx \"abc\" is not a number"),
        (
            "525;525;319.5;239.5",
            "neither fx,fy,cx,cy nor an existing JSON file",
        ),
    ] {
        let err = Intrinsics::parse_arg(text).unwrap_err();
        assert_mentions(&err, &["intrinsics", expect]);
    }
}

#[test]
fn intrinsics_wrong_for_image() {
    let dir = temp_dir("intr-image");
    let rgb = dir.join("c.png");
    write_rgb(&rgb, 40, 30);
    // Principal point outside the image: values given in the wrong order.
    let err = scene::load_loose(
        &rgb,
        None,
        Some(Intrinsics::parse_values("31.5,23.5,100,100").unwrap()),
    )
    .unwrap_err();
    assert_mentions(&err, &["principal point", "outside the 40x30 image"]);
    // A JSON file written for another image size.
    let json = dir.join("cam.json");
    std::fs::write(
        &json,
        r#"{"width": 640, "height": 480, "fx": 525, "fy": 525, "cx": 19.5, "cy": 14.5}"#,
    )
    .unwrap();
    let err =
        scene::load_loose(&rgb, None, Some(Intrinsics::read_json(&json).unwrap())).unwrap_err();
    assert_mentions(&err, &[&p(&json), "640x480", "40x30"]);
}

#[test]
fn bad_intrinsics_json() {
    let dir = temp_dir("intr-json");
    for (name, text, expect) in [
        (
            "missing.json",
            r#"{"fx": 525, "cx": 319.5, "cy": 239.5}"#,
            "missing fy",
        ),
        ("broken.json", r#"{"fx": 525, "fy": "#, "not valid JSON"),
        (
            "string.json",
            r#"{"fx": "525", "fy": 525, "cx": 1, "cy": 1}"#,
            "fx must be a number",
        ),
        (
            "zero.json",
            r#"{"camera": {"fx": 0, "fy": 525, "cx": 1, "cy": 1}}"#,
            "fx must be a finite positive",
        ),
        (
            "half.json",
            r#"{"width": 640, "fx": 5, "fy": 5, "cx": 1, "cy": 1}"#,
            "both width and height",
        ),
        (
            "array.json",
            r#"[525, 525, 319.5, 239.5]"#,
            "expected a JSON object",
        ),
    ] {
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        let err = Intrinsics::parse_arg(&p(&path)).unwrap_err();
        assert_mentions(&err, &[&p(&path), expect]);
    }
    let absent = dir.join("absent.json");
    assert_mentions(
        &Intrinsics::parse_arg(&p(&absent)).unwrap_err(),
        &[&p(&absent), "cannot read"],
    );
}

#[test]
fn truncated_pgm() {
    let dir = temp_dir("pgm-trunc");
    let path = dir.join("d.pgm");
    let mut bytes = pgm_bytes(4, 3, 65535, &[900; 12]);
    bytes.truncate(bytes.len() - 5);
    std::fs::write(&path, &bytes).unwrap();
    let err = DepthEncoding::NyuDisparity.load(&path).unwrap_err();
    assert_mentions(&err, &[&p(&path), "truncated PGM", "need 24 bytes"]);

    // A header cut off before maxval.
    std::fs::write(&path, b"P5\n4 3\n").unwrap();
    let err = DepthEncoding::NyuDisparity.load(&path).unwrap_err();
    assert_mentions(&err, &[&p(&path), "maxval"]);
}

#[test]
fn wrong_pgm_maxval_and_magic() {
    let dir = temp_dir("pgm-maxval");
    let path = dir.join("d.pgm");
    std::fs::write(&path, pgm_bytes(4, 3, 255, &[9; 12])).unwrap();
    let err = DepthEncoding::NyuDisparity.load(&path).unwrap_err();
    assert_mentions(&err, &[&p(&path), "maxval is 255", "65535"]);

    let png = dir.join("d.png");
    write_depth16(&png, 4, 3, |_, _| 1);
    let err = DepthEncoding::NyuDisparity.load(&png).unwrap_err();
    assert_mentions(&err, &[&p(&png), "PNG file", "P5 PGM"]);

    // A PGM given as png16 depth gets a hint towards the nyu format.
    let err = png16().load(&path).unwrap_err();
    assert_mentions(&err, &[&p(&path), "PGM", "nyu"]);
}

#[test]
fn empty_pgm() {
    let dir = temp_dir("pgm-empty");
    let path = dir.join("d.pgm");
    std::fs::write(&path, pgm_bytes(0, 0, 65535, &[])).unwrap();
    let err = DepthEncoding::NyuDisparity.load(&path).unwrap_err();
    assert_mentions(&err, &[&p(&path), "empty"]);
}

#[test]
fn bad_depth_scale_and_format() {
    for scale in [0.0, -0.001, f64::NAN] {
        let err = DepthEncoding::from_name("png16", Some(scale)).unwrap_err();
        assert_mentions(&err, &["depth scale must be a finite positive"]);
    }
    let err = DepthEncoding::from_name("exr", None).unwrap_err();
    assert_mentions(
        &err,
        &["unknown depth format", "exr", "png16, tum, sun, nyu"],
    );
    let err = DepthEncoding::from_name("sun", Some(0.001)).unwrap_err();
    assert_mentions(&err, &["depth scale only applies to png16/tum"]);
    // A bad scale is refused before any file is read.
    let dir = temp_dir("bad-scale");
    let err = scene::load_loose(
        &dir.join("x.png"),
        Some((&dir.join("d.png"), DepthEncoding::Png16 { scale: 0.0 })),
        None,
    )
    .unwrap_err();
    assert_mentions(&err, &["depth scale"]);
}

#[test]
fn episode_with_bad_depth_names_the_file() {
    let dir = temp_dir("episode-bad");
    write_rgb(&dir.join("rgb.png"), 4, 3);
    image::GrayImage::from_fn(4, 3, |_, _| image::Luma([5u8]))
        .save(dir.join("depth.png"))
        .unwrap();
    write_episode_json(&dir, 4, 3);
    let err = LoadedEpisode::load(&dir).unwrap_err();
    assert_mentions(&err, &[&p(&dir.join("depth.png")), "8-bit"]);
}

#[test]
fn malformed_and_unreadable_sessions() {
    let dir = temp_dir("session-bad");
    let path = dir.join("s.json");
    std::fs::write(&path, "{ not json").unwrap();
    let err = Session::load(&path).unwrap_err();
    assert!(matches!(err, SessionError::Malformed { .. }));
    assert_mentions(&err, &[&p(&path), "not a valid session file"]);

    std::fs::write(
        &path,
        r#"{"created": "x", "modified": "y", "episodes": []}"#,
    )
    .unwrap();
    assert_mentions(
        &Session::load(&path).unwrap_err(),
        &[&p(&path), "no schema_version"],
    );

    let a = r#"{"set_path": "s", "episode_id": "e", "mllm_arrow": null, "edited_arrow": null,
        "original_instruction": "", "edited_instruction": "", "created": "", "modified": ""}"#;
    std::fs::write(
        &path,
        format!(
            r#"{{"schema_version": 1, "created": "", "modified": "", "episodes": [{a}, {a}]}}"#
        ),
    )
    .unwrap();
    assert_mentions(
        &Session::load(&path).unwrap_err(),
        &[&p(&path), "appears twice"],
    );

    // A folder is not a readable session file, and SessionFile refuses to save over it.
    let folder = dir.join("folder.json");
    std::fs::create_dir_all(&folder).unwrap();
    assert_mentions(
        &Session::load(&folder).unwrap_err(),
        &[&p(&folder), "cannot read session"],
    );
    let mut f = SessionFile::open(&folder);
    assert!(f.is_read_only());
    assert_mentions(&f.save().unwrap_err(), &[&p(&folder), "refusing to save"]);
}

// ---------------------------------------------------------------------------------------------
// Good paths
// ---------------------------------------------------------------------------------------------

#[test]
fn png16_round_trip() {
    let dir = temp_dir("png16");
    let path = dir.join("d.png");
    let raw = |x: u32, y: u32| (x * 1000 + y * 7) as u16;
    write_depth16(&path, 5, 4, raw);
    let d = png16().load(&path).unwrap();
    assert_eq!((d.width, d.height), (5, 4));
    for y in 0..4 {
        for x in 0..5 {
            let expect = raw(x, y) as f64 * 0.001;
            let got = d.depth_m[(y * 5 + x) as usize] as f64;
            assert!((got - expect).abs() < 1e-6, "({x},{y}): {got} vs {expect}");
        }
    }
    // (0,0) has raw 0 = no reading.
    assert_eq!(d.get(0, 0), None);
    assert_eq!(d.valid_count(), 19);
    // TUM scale: raw / 5000.
    let tum = DepthEncoding::from_name("tum", None)
        .unwrap()
        .load(&path)
        .unwrap();
    assert!((tum.depth_m[1] as f64 - 1000.0 / 5000.0).abs() < 1e-6);
}

#[test]
#[allow(clippy::manual_rotate)] // the SUN RGB-D formula is written out on purpose
fn sun_rotation() {
    assert_eq!(scene::sun_raw_to_mm(1234u16.rotate_left(3)), 1234);
    // The documented formula, written out.
    for raw in [0u16, 1, 7, 8, 0x1234, 0xFFFF, 0x8001] {
        assert_eq!(scene::sun_raw_to_mm(raw), (raw >> 3) | (raw << 13));
    }
    let dir = temp_dir("sun");
    let path = dir.join("d.png");
    let mm = [0u16, 500, 1234, 8000];
    write_depth16(&path, 4, 1, |x, _| mm[x as usize].rotate_left(3));
    let d = DepthEncoding::SunRgbd.load(&path).unwrap();
    let got: Vec<f32> = d.depth_m.clone();
    assert_eq!(got, vec![0.0, 0.5, 1.234, 8.0]);
}

#[test]
fn nyu_little_endian_decoding() {
    let dir = temp_dir("nyu");
    let path = dir.join("d.pgm");
    // 800 = 0x0320: little-endian bytes 20 03 (big-endian reading would give 0x2003 = 8195, invalid).
    let samples = [800u16, 2047, 1000, 1100, 1092, 0];
    std::fs::write(&path, pgm_bytes(3, 2, 65535, &samples)).unwrap();
    let d = DepthEncoding::NyuDisparity.load(&path).unwrap();
    assert_eq!((d.width, d.height), (3, 2));
    let expect = |raw: f64| (351.3 / (1092.5 - raw)) as f32;
    assert_eq!(d.depth_m[0], expect(800.0)); // 1.2010 m
    assert_eq!(d.depth_m[1], 0.0); // 2047 = invalid
    assert_eq!(d.depth_m[2], expect(1000.0)); // 3.7978 m
    assert_eq!(d.depth_m[3], 0.0); // negative depth
    assert_eq!(d.depth_m[4], 0.0); // 702.6 m: absurd
    assert_eq!(d.depth_m[5], expect(0.0)); // 0.3216 m
    assert!((d.depth_m[0] - 1.20103).abs() < 1e-4);
    assert_eq!(d.valid_count(), 3);
}

#[test]
fn intrinsics_parsing() {
    let i = Intrinsics::parse_arg(" 525, 526 ,319.5,239.5").unwrap();
    assert_eq!(
        (i.fx, i.fy, i.cx, i.cy, i.size),
        (525.0, 526.0, 319.5, 239.5, None)
    );
    let cam = i.camera_for(640, 480).unwrap();
    assert_eq!(
        cam,
        PinholeCamera {
            width: 640,
            height: 480,
            fx: 525.0,
            fy: 526.0,
            cx: 319.5,
            cy: 239.5
        }
    );

    let dir = temp_dir("intr-good");
    let flat = dir.join("flat.json");
    std::fs::write(
        &flat,
        r#"{"fx": 100, "fy": 101.5, "cx": 31.5, "cy": 23.5, "width": 64, "height": 48}"#,
    )
    .unwrap();
    let i = Intrinsics::parse_arg(&p(&flat)).unwrap();
    assert_eq!(i.size, Some([64, 48]));
    assert_eq!(i.camera_for(64, 48).unwrap().fy, 101.5);

    // A whole episode.json: its "camera" object is used.
    let ep = dir.join("episode.json");
    std::fs::write(
        &ep,
        r#"{"format": "robot-flow-episode", "camera": {"width": 8, "height": 6, "fx": 7, "fy": 7, "cx": 3.5, "cy": 2.5}}"#,
    )
    .unwrap();
    let cam = Intrinsics::parse_arg(&p(&ep))
        .unwrap()
        .camera_for(8, 6)
        .unwrap();
    assert_eq!((cam.fx, cam.cx, cam.cy), (7.0, 3.5, 2.5));

    // A PinholeCamera converts and keeps its size.
    let back: Intrinsics = cam.into();
    assert_eq!(back.camera_for(8, 6).unwrap(), cam);
}

#[test]
fn unprojection_of_a_known_plane() {
    let dir = temp_dir("plane");
    let rgb = dir.join("c.png");
    let depth = dir.join("d.png");
    write_rgb(&rgb, 4, 3);
    // A fronto-parallel plane at z = 2 m, except pixel (3, 2) which has no reading.
    write_depth16(&depth, 4, 3, |x, y| if (x, y) == (3, 2) { 0 } else { 2000 });
    let intr = Intrinsics::parse_values("2,2,0,0").unwrap();
    let s = scene::load_loose(&rgb, Some((&depth, png16())), Some(intr)).unwrap();
    assert_eq!(s.name, "c");
    let cloud = geometry::unproject(s.depth.as_ref().unwrap(), &s.rgb, &s.camera);
    assert_eq!(cloud.len(), 11);
    // By hand: X = x z / fx = x, Y = y. Sum of x over the 11 pixels = 3 rows * (0+1+2+3) - 3 = 15;
    // sum of y = 4 * (0+1+2) - 2 = 10.
    let c = cloud.centroid().unwrap();
    assert!((c[0] - 15.0 / 11.0).abs() < 1e-6, "{c:?}");
    assert!((c[1] - 10.0 / 11.0).abs() < 1e-6, "{c:?}");
    assert!((c[2] - 2.0).abs() < 1e-6, "{c:?}");
    // The colour of pixel (1, 2) travels with its point.
    let i = cloud
        .positions_in_camera
        .iter()
        .position(|q| q[0] == 1.0 && q[1] == 2.0)
        .unwrap();
    assert_eq!(cloud.colors[i], [10, 20, 7]);
    let st = s.depth.as_ref().unwrap().stats().unwrap();
    assert_eq!((st.valid_count, st.pixel_count), (11, 12));
    assert!((st.median_m - 2.0).abs() < 1e-6);
}

#[test]
fn default_camera_is_60_degrees() {
    let dir = temp_dir("default-cam");
    let rgb = dir.join("c.png");
    write_rgb(&rgb, 64, 48);
    let s = scene::load_loose(&rgb, None, None).unwrap();
    assert!(s.depth.is_none());
    let expect_f = 32.0 / (30.0f64).to_radians().tan();
    assert!((s.camera.fx - expect_f).abs() < 1e-9 && s.camera.fy == s.camera.fx);
    assert_eq!((s.camera.cx, s.camera.cy), (31.5, 23.5));
    // The left image edge (x = -0.5) is 30 degrees off axis.
    let half_fov = ((s.camera.cx + 0.5) / s.camera.fx).atan().to_degrees();
    assert!((half_fov - 30.0).abs() < 1e-9);
}

fn write_episode_json(dir: &Path, w: u32, h: u32) {
    let json = format!(
        r#"{{
  "format": "robot-flow-episode", "version": 1, "id": "tiny-0001", "source": "test",
  "instruction": "push the block left", "image": "rgb.png", "depth": "depth.png", "depth_scale": 0.0005,
  "camera": {{"width": {w}, "height": {h}, "fx": 4.0, "fy": 4.0, "cx": 1.5, "cy": 1.0}},
  "tracks": [[[1.0, 1.0], [2.0, 1.0]], [[0.5, 1.0], [1.5, 1.0]]],
  "visual_prompt": {{"start": [1.5, 1.0], "end": [0.5, 1.0], "source": "test"}},
  "visual_prompt_error": "ok"
}}"#
    );
    std::fs::write(dir.join("episode.json"), json).unwrap();
}

#[test]
fn episode_loading() {
    let dir = temp_dir("episode");
    write_rgb(&dir.join("rgb.png"), 4, 3);
    write_depth16(&dir.join("depth.png"), 4, 3, |x, _| 2000 + x as u16 * 100);
    write_episode_json(&dir, 4, 3);
    let ep = LoadedEpisode::load(&dir).unwrap();
    assert_eq!(ep.episode.id, "tiny-0001");
    assert_eq!(ep.episode.horizon(), 2);
    assert_eq!(
        ep.episode.mllm_arrow(),
        Some(Arrow::new([1.5, 1.0], [0.5, 1.0]))
    );
    assert_eq!(ep.scene.camera.fx, 4.0);
    let d = ep.scene.depth.as_ref().unwrap();
    // raw 2300 x 0.0005 = 1.15 m at x = 3.
    assert!((d.get(3, 0).unwrap() - 1.15).abs() < 1e-6);
    let cloud = geometry::unproject(d, &ep.scene.rgb, &ep.scene.camera);
    assert_eq!(cloud.len(), 12);

    // A camera that disagrees with the image is refused, naming episode.json.
    write_episode_json(&dir, 5, 3);
    let err = LoadedEpisode::load(&dir).unwrap_err();
    assert_mentions(&err, &[&p(&dir.join("episode.json")), "5x3", "4x3"]);
}

#[test]
fn session_round_trip_and_atomic_save() {
    let dir = temp_dir("session");
    let path = dir.join("sessions").join("nested").join("me.json");
    let mut s = Session::new();
    let mllm = Arrow::new([10.0, 20.0], [30.0, 40.0]);
    {
        let e = s.episode_or_insert(
            "/data/set-a",
            "synth-000001",
            Some(mllm),
            "move the red block",
        );
        e.edit_arrow(
            EditKind::MoveEnd,
            Some(Arrow::new([10.0, 20.0], [50.0, 45.0])),
        );
        e.edit_instruction("move the red block right");
        e.set_notes("arrow too short");
        e.set_error_label(Some(PromptErrorLabel::OverlyShort));
    }
    s.episode_or_insert("/data/set-a", "synth-000002", None, "open the drawer");
    // Same id in another set is a separate entry.
    s.episode_or_insert("/data/set-b", "synth-000001", None, "x");
    assert_eq!(s.episodes.len(), 3);
    s.save_atomic(&path).unwrap();

    let back = Session::load(&path).unwrap();
    assert_eq!(back, s);
    let e = back.episode("/data/set-a", "synth-000001").unwrap();
    assert_eq!(e.history.len(), 2);
    assert_eq!(e.history[0].before, Some(mllm));
    assert_eq!(e.error_label, Some(PromptErrorLabel::OverlyShort));
    assert!(back.episode("/data/set-b", "synth-000002").is_none());

    // Nothing but the session file is left in its folder (no .tmp).
    let names: Vec<String> = std::fs::read_dir(path.parent().unwrap())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, vec!["me.json".to_string()]);

    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains("\"schema_version\": 2"), "{text}");
    assert!(text.contains("\"overly_short\""), "{text}");

    // The string form for local storage round-trips too.
    let again =
        Session::from_json_str(&s.to_json_string(), Path::new("localStorage:lilac-session"))
            .unwrap();
    assert_eq!(again, s);

    // Timestamps are RFC 3339 UTC: YYYY-MM-DDTHH:MM:SS.mmmZ.
    let ts = &e.history[0].timestamp;
    let b = ts.as_bytes();
    assert_eq!(ts.len(), 24, "{ts}");
    assert!(
        ts.ends_with('Z')
            && b[4] == b'-'
            && b[7] == b'-'
            && b[10] == b'T'
            && b[13] == b':'
            && b[19] == b'.'
    );
    assert!(ts.as_str() >= "2024-01-01", "{ts}");
    assert_eq!(
        session::format_rfc3339_utc(1_700_000_000, 0),
        "2023-11-14T22:13:20.000Z"
    );

    // SessionFile: open the saved file, edit, save again.
    let mut f = SessionFile::open(&path);
    assert!(!f.is_read_only());
    f.session_mut()
        .episode_mut("/data/set-a", "synth-000002")
        .unwrap()
        .set_notes("checked");
    f.save().unwrap();
    assert_eq!(
        Session::load(&path)
            .unwrap()
            .episode("/data/set-a", "synth-000002")
            .unwrap()
            .notes,
        "checked"
    );

    // A new file path starts empty and saves.
    let fresh = dir.join("fresh.json");
    let mut f = SessionFile::open(&fresh);
    assert!(f.session().episodes.is_empty() && !f.is_read_only());
    f.save().unwrap();
    assert!(Session::load(&fresh).is_ok());
}

#[test]
fn newer_schema_refused_and_file_untouched() {
    let dir = temp_dir("session-newer");
    let path = dir.join("future.json");
    let text = r#"{"schema_version": 3, "created": "2030-01-01T00:00:00.000Z", "modified": "2030-01-01T00:00:00.000Z",
        "episodes": [], "something_new": {"a": 1}}"#;
    std::fs::write(&path, text).unwrap();

    let err = Session::load(&path).unwrap_err();
    assert!(
        matches!(err, SessionError::NewerSchema { found: 3, .. }),
        "{err}"
    );
    assert_mentions(
        &err,
        &[
            &p(&path),
            "schema_version 3",
            &format!("({SESSION_SCHEMA_VERSION})"),
        ],
    );

    let mut f = SessionFile::open(&path);
    assert!(f.is_read_only());
    assert!(f.load_error().is_some());
    f.session_mut()
        .episode_or_insert("set", "ep", None, "instruction");
    let err = f.save().unwrap_err();
    assert!(matches!(err, SessionError::SaveRefused { .. }));
    assert_mentions(&err, &[&p(&path), "refusing to save", "newer"]);
    assert_eq!(
        std::fs::read_to_string(&path).unwrap(),
        text,
        "the unreadable file must be left untouched"
    );
    assert!(!dir.join("future.json.tmp").exists());

    // Saving under another name works and makes that the session's file.
    let other = dir.join("mine.json");
    f.save_as(&other).unwrap();
    assert_eq!(f.path(), other.as_path());
    assert!(!f.is_read_only());
    assert_eq!(Session::load(&other).unwrap().episodes.len(), 1);
    // save_as will not replace the unreadable file either.
    assert_mentions(
        &f.save_as(&path).unwrap_err(),
        &[&p(&path), "refusing to save"],
    );
    assert_eq!(std::fs::read_to_string(&path).unwrap(), text);
}
