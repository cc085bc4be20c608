use std::path::Path;

use nalgebra::{Point3, Vector3};
use proptest::prelude::*;

use super::*;

fn ring6() -> Rig {
    builtin_rig("ring6").unwrap()
}

fn cam() -> Camera {
    ring6().cameras()[0].clone()
}

/// A stronger lens than the built-in one, still monotonic over the image.
fn wide_intrinsics() -> Intrinsics {
    Intrinsics {
        width_px: 1640,
        height_px: 1232,
        fx: 1000.0,
        fy: 1002.0,
        cx: 821.3,
        cy: 613.9,
        distortion: [-0.28, 0.09, 0.001, -0.0015, -0.012],
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    /// pixel -> ray -> pixel over the whole image, for the built-in lens and a
    /// strongly barrel-distorted one.
    #[test]
    fn pixel_ray_pixel_round_trip(u in -0.5f64..1639.5, v in -0.5f64..1231.5, wide in any::<bool>()) {
        let camera = if wide {
            Camera::new("w", wide_intrinsics(), *cam().world_from_camera())
        } else {
            cam()
        };
        let px = DistortedPx { x: u, y: v };
        let ray = camera.ray_in_world(px).unwrap();
        for t in [0.5, 3.0, 20.0] {
            let back = camera.project_point(&ray.at(t)).unwrap();
            prop_assert!((back.x - u).abs() < 1e-6 && (back.y - v).abs() < 1e-6,
                "({u}, {v}) -> t={t} -> ({}, {})", back.x, back.y);
        }
    }

    /// A world point projects to a pixel whose ray passes through the point.
    #[test]
    fn point_lies_on_its_pixels_ray(x in -1.0f64..2.0, y in -1.0f64..2.0, z in 0.0f64..2.2) {
        let camera = cam();
        let p = Point3::new(x, y, z);
        if let Some(px) = camera.project_point(&p)
            && camera.intrinsics.contains(px) {
                let ray = camera.ray_in_world(px).unwrap();
                prop_assert!(ray.distance_to(&p) < 1e-9);
            }
    }

    /// Our distortion (used by the Newton step) is opencv-ros-camera's.
    #[test]
    fn distortion_matches_opencv_ros_camera(x in -0.8f64..0.8, y in -0.6f64..0.6) {
        let i = wide_intrinsics();
        let ours = i.distort(UndistortedNormalized { x, y });
        let ros = i.to_ros();
        let und = opencv_ros_camera::UndistortedPixels {
            data: OMatrix::<f64, nalgebra::U1, nalgebra::U2>::new(i.fx * x + i.cx, i.fy * y + i.cy),
        };
        let theirs = ros.distort(&und);
        prop_assert!((ours.x - theirs.data[(0, 0)]).abs() < 1e-9);
        prop_assert!((ours.y - theirs.data[(0, 1)]).abs() < 1e-9);
    }
}

#[test]
fn undistortion_converges_over_the_whole_image() {
    for intrinsics in [cam().intrinsics, wide_intrinsics()] {
        let mut worst = 0.0f64;
        let (w, h) = (
            f64::from(intrinsics.width_px),
            f64::from(intrinsics.height_px),
        );
        let steps = 200;
        for i in 0..=steps {
            for j in 0..=steps {
                let px = DistortedPx {
                    x: -0.5 + w * f64::from(i) / f64::from(steps),
                    y: -0.5 + h * f64::from(j) / f64::from(steps),
                };
                let n = intrinsics.undistort(px).unwrap();
                let back = intrinsics.distort(n);
                worst = worst.max((back.x - px.x).hypot(back.y - px.y));
            }
        }
        assert!(worst < 1e-9, "worst residual {worst} px");
    }
}

#[test]
fn opencv_fixed_point_with_five_steps_is_not_enough() {
    // Why we do not use opencv-ros-camera's default undistort: at an image
    // corner of the wide lens it is off by far more than 1e-6 px.
    let i = wide_intrinsics();
    let corner = DistortedPx { x: 0.0, y: 0.0 };
    let ros = i.to_ros();
    let d = cam_geom::Pixels::new(OMatrix::<f64, nalgebra::U1, nalgebra::U2>::new(
        corner.x, corner.y,
    ));
    let und = ros.undistort(&d);
    let theirs = UndistortedNormalized {
        x: (und.data[(0, 0)] - i.cx) / i.fx,
        y: (und.data[(0, 1)] - i.cy) / i.fy,
    };
    let back = i.distort(theirs);
    assert!((back.x - corner.x).hypot(back.y - corner.y) > 1e-3);
}

#[test]
fn camera_axes_follow_opencv_convention() {
    // A camera on the -X side looking along +X: image right is world -Y,
    // image down is world -Z.
    let c = Camera::looking_at(
        "c",
        cam().intrinsics,
        Point3::new(-3.0, 0.0, 1.0),
        Point3::new(0.0, 0.0, 1.0),
        0.0,
    )
    .unwrap();
    let r = c.world_from_camera().rotation;
    assert!((r * Vector3::x() - -Vector3::y()).norm() < 1e-12);
    assert!((r * Vector3::y() - -Vector3::z()).norm() < 1e-12);
    assert!((r * Vector3::z() - Vector3::x()).norm() < 1e-12);
    // A point above the optical axis appears above the principal point.
    let px = c.project_point(&Point3::new(0.0, 0.0, 1.5)).unwrap();
    assert!(px.y < c.intrinsics.cy);
    // A point to the camera's right (world -Y) appears right of it.
    let px = c.project_point(&Point3::new(0.0, -0.5, 1.0)).unwrap();
    assert!(px.x > c.intrinsics.cx);
    // Behind the camera: no projection.
    assert!(c.project_point(&Point3::new(-4.0, 0.0, 1.0)).is_none());
}

#[test]
fn roll_rotates_about_the_optical_axis() {
    let i = cam().intrinsics;
    let a = Camera::looking_at("a", i, Point3::new(-3.0, 0.0, 1.0), Point3::origin(), 0.0).unwrap();
    let b = Camera::looking_at("b", i, Point3::new(-3.0, 0.0, 1.0), Point3::origin(), 0.3).unwrap();
    let za = a.world_from_camera().rotation * Vector3::z();
    let zb = b.world_from_camera().rotation * Vector3::z();
    assert!((za - zb).norm() < 1e-12);
    let xa = a.world_from_camera().rotation * Vector3::x();
    let xb = b.world_from_camera().rotation * Vector3::x();
    assert!((xa.dot(&xb) - 0.3f64.cos()).abs() < 1e-12);
}

#[test]
fn looking_straight_down_is_defined() {
    let c = Camera::looking_at(
        "d",
        cam().intrinsics,
        Point3::new(0.0, 0.0, 3.0),
        Point3::origin(),
        0.0,
    )
    .unwrap();
    let px = c.project_point(&Point3::origin()).unwrap();
    assert!((px.x - c.intrinsics.cx).abs() < 1e-9 && (px.y - c.intrinsics.cy).abs() < 1e-9);
}

#[test]
fn builtin_rigs_see_the_studio_centre() {
    for name in BUILTIN_RIGS {
        let rig = builtin_rig(name).unwrap();
        assert_eq!(rig.cameras().len(), name[4..].parse::<usize>().unwrap());
        for c in rig.cameras() {
            assert!((c.centre_m().z - 2.2).abs() < 1e-12);
            let centre = Point3::new(STUDIO_CENTRE_M[0], STUDIO_CENTRE_M[1], 1.0);
            let px = c.project_point(&centre).unwrap();
            assert!((px.x - c.intrinsics.cx).abs() < 1e-6, "{name} {}", c.name);
        }
    }
}

#[test]
fn rig_toml_round_trip() {
    let rig = ring6();
    let text = rig.to_toml();
    let back = Rig::from_toml_str("t.toml", &text).unwrap();
    assert_eq!(back.specs(), rig.specs());
}

fn minimal_camera(extra: &str) -> String {
    format!(
        "[[camera]]\nname = \"a\"\nwidth = 640\nheight = 480\nfx = 500.0\nfy = 500.0\ncx = 320.0\ncy = 240.0\n\
         distortion = [0.0, 0.0, 0.0, 0.0, 0.0]\nposition = [0.0, -3000.0, 2000.0]\nlook_at = [0.0, 0.0, 1000.0]\n{extra}"
    )
}

#[test]
fn rig_errors_name_the_key() {
    assert!(Rig::from_toml_str("r.toml", &minimal_camera("roll_deg = 5.0\n")).is_ok());
    let cases = [
        (minimal_camera("colour = 1\n"), "colour"),
        (minimal_camera("").replace("fx = 500.0", "fx = 0.0"), "`fx`"),
        (
            minimal_camera("").replace("width = 640", "width = 0"),
            "`width`",
        ),
        (
            minimal_camera("").replace("cx = 320.0", "cx = 900.0"),
            "`cx`",
        ),
        (
            minimal_camera("").replace(
                "look_at = [0.0, 0.0, 1000.0]",
                "look_at = [0.0, -3000.0, 2000.0]",
            ),
            "`look_at`",
        ),
        (
            minimal_camera("").replace(
                "distortion = [0.0, 0.0, 0.0, 0.0, 0.0]",
                "distortion = [0.0, 0.0]",
            ),
            "distortion",
        ),
        (minimal_camera("").replace("fy = 500.0\n", ""), "fy"),
        (
            format!("{}{}", minimal_camera(""), minimal_camera("")),
            "same name",
        ),
        (String::new(), "camera"),
    ];
    for (text, needle) in cases {
        let err = Rig::from_toml_str("r.toml", &text).unwrap_err().to_string();
        assert!(err.contains(needle), "{err:?} should mention {needle:?}");
        assert!(err.contains("r.toml"), "{err:?} should name the file");
        assert!(!err.contains('\n'), "one line: {err:?}");
    }
    for bad in [
        "builtin:ring2",
        "builtin:ring33",
        "builtin:square6",
        "builtin:ring",
    ] {
        let err = Rig::load(bad).unwrap_err().to_string();
        assert!(err.contains("builtin:ring6") && err.contains(bad), "{err}");
    }
    assert_eq!(Rig::load("builtin:ring16").unwrap().cameras().len(), 16);
    let err = Rig::load("/nonexistent/rig.toml").unwrap_err().to_string();
    assert!(err.starts_with("rig /nonexistent/rig.toml: "), "{err}");
}

#[test]
fn camera_info_round_trip_and_errors() {
    let i = cam().intrinsics;
    let text = camera_info_yaml("cam1", &i);
    let (name, back) = parse_camera_info(Path::new("c.yaml"), &text).unwrap();
    assert_eq!(name, "cam1");
    assert_eq!(back, i);
    // The same text is read by opencv-ros-camera's own reader.
    let theirs = opencv_ros_camera::from_ros_yaml::<f64, _>(text.as_bytes()).unwrap();
    assert_eq!(theirs.intrinsics.fx(), i.fx);
    assert_eq!(theirs.width, 1640);
    let bad = text.replace("plumb_bob", "equidistant");
    let err = parse_camera_info(Path::new("c.yaml"), &bad)
        .unwrap_err()
        .to_string();
    assert!(err.contains("distortion_model"), "{err}");
    let err = parse_camera_info(Path::new("c.yaml"), "image_width: [")
        .unwrap_err()
        .to_string();
    assert!(err.starts_with("c.yaml: not camera_info YAML"), "{err}");
}

#[test]
fn pose_file_round_trip() {
    let c = cam();
    let pose = PoseFile::new(c.world_from_camera(), 0.12, "11x8", 121.0);
    let dir = std::env::temp_dir().join(format!("mimikry-pose-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("pose.toml");
    pose.write(&path).unwrap();
    let back = PoseFile::read(&path).unwrap();
    let iso = back.world_from_camera().unwrap();
    assert!((iso.translation.vector - c.world_from_camera().translation.vector).norm() < 1e-12);
    assert!(iso.rotation.angle_to(&c.world_from_camera().rotation) < 1e-12);
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains("camera_centre_mm"));
    assert!(text.contains("rotation_world_from_camera"));
    std::fs::remove_dir_all(&dir).unwrap();
}
