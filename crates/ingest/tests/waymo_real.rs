#![allow(clippy::unwrap_used, clippy::expect_used)]
//! The real Waymo v1 TFRecord in ../shared/data/real/waymo: framing, CRCs, Frame decode,
//! and corrupted / truncated copies.

use std::path::PathBuf;

use geloc_ingest::formats::tfrecord::TfRecordReader;
use geloc_ingest::formats::waymo_proto::{self, CameraName};
use geloc_ingest::{ErrorKind, Limits};

fn real() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/real/waymo/pvps_data_one_frame.tfrecord")
}

#[test]
fn real_frame_decodes() {
    let frames = waymo_proto::read_frames(&real(), &Limits::default()).unwrap();
    assert_eq!(frames.len(), 1);
    let f = &frames[0];
    let ctx = f.context.as_ref().unwrap();
    assert_eq!(ctx.camera_calibrations.len(), 5);
    assert_eq!(f.images.len(), 5);
    let mut names: Vec<i32> = f.images.iter().map(|i| i.name.unwrap()).collect();
    names.sort();
    assert_eq!(names, vec![1, 2, 3, 4, 5]);
    for cal in &ctx.camera_calibrations {
        assert_eq!(cal.intrinsic.len(), 9, "intrinsic [f_u, f_v, c_u, c_v, k1, k2, p1, p2, k3]");
        let ext = cal.extrinsic.as_ref().unwrap().matrix().unwrap();
        assert_eq!(ext[3], [0.0, 0.0, 0.0, 1.0]);
        let (w, h) = (cal.width.unwrap(), cal.height.unwrap());
        let front = matches!(
            cal.name(),
            CameraName::Front | CameraName::FrontLeft | CameraName::FrontRight
        );
        // README: 1920x1280 front cameras, 1920x886 side cameras.
        assert_eq!((w, h), if front { (1920, 1280) } else { (1920, 886) });
        // Principal point inside the image, focal lengths positive.
        assert!(cal.intrinsic[0] > 0.0 && cal.intrinsic[1] > 0.0);
        assert!(cal.intrinsic[2] > 0.0 && cal.intrinsic[2] < f64::from(w));
        assert!(cal.intrinsic[3] > 0.0 && cal.intrinsic[3] < f64::from(h));
    }
    for img in &f.images {
        let jpeg = img.image.as_ref().unwrap();
        assert_eq!(&jpeg[..3], &[0xff, 0xd8, 0xff], "JPEG SOI marker");
        let pose = img.pose.as_ref().unwrap().matrix().unwrap();
        assert_eq!(pose[3], [0.0, 0.0, 0.0, 1.0]);
        // Rotation block orthonormal.
        for a in 0..3 {
            for b in 0..3 {
                let dot: f64 = (0..3).map(|k| pose[a][k] * pose[b][k]).sum();
                assert!((dot - f64::from(u8::from(a == b))).abs() < 1e-6);
            }
        }
        let (trig, done) =
            (img.camera_trigger_time.unwrap(), img.camera_readout_done_time.unwrap());
        assert!(done > trig && done - trig < 0.1);
        assert!(img.velocity.is_some() && img.pose_timestamp.is_some() && img.shutter.is_some());
    }
    assert!(f.pose.as_ref().unwrap().matrix().is_some());
    assert!(f.timestamp_micros.unwrap() > 1_000_000_000_000_000);
    // Laser calibrations: 5 lidars; TOP (1) with 64 non-uniform beam inclinations, the four
    // short-range lidars with a uniform [min, max] range; all with a 4x4 extrinsic.
    assert_eq!(ctx.laser_calibrations.len(), 5);
    let top = ctx.laser_calibrations.iter().find(|l| l.name == Some(1)).unwrap();
    assert_eq!(top.beam_inclinations.len(), 64);
    let b = &top.beam_inclinations;
    assert!(b.windows(2).all(|w| w[0] < w[1]) || b.windows(2).all(|w| w[0] > w[1]), "monotonic");
    let (lo, hi) = (top.beam_inclination_min.unwrap(), top.beam_inclination_max.unwrap());
    assert!(b.iter().all(|&x| x >= lo - 1e-6 && x <= hi + 1e-6), "inside [min, max]");
    for l in &ctx.laser_calibrations {
        assert!(l.extrinsic.as_ref().unwrap().matrix().is_some());
        let (lo, hi) = (l.beam_inclination_min.unwrap(), l.beam_inclination_max.unwrap());
        assert!(lo < hi && lo >= -std::f64::consts::FRAC_PI_2 && hi <= std::f64::consts::FRAC_PI_2);
    }
    // Every camera is rolling-shutter, read out left to right.
    assert!(ctx.camera_calibrations.iter().all(|c| c.rolling_shutter_direction
        == Some(waymo_proto::RollingShutterReadOutDirection::LeftToRight as i32)));
    // README: the lasers are present but carry no range images, so there is no depth.
    assert!(f.lasers.iter().all(|l| l
        .ri_return1
        .as_ref()
        .is_none_or(|r| r.range_image_compressed.as_ref().is_none_or(|b| b.is_empty()))));
}

#[test]
fn corrupted_copies_fail_cleanly() {
    let bytes = std::fs::read(real()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let l = Limits::default();

    // Flip one payload byte -> data CRC error naming the file and record 0.
    let mut bad = bytes.clone();
    bad[bytes.len() / 2] ^= 0x01;
    let p = dir.path().join("flipped.tfrecord");
    std::fs::write(&p, &bad).unwrap();
    let e = TfRecordReader::open(&p, &l).unwrap().next().unwrap().unwrap_err();
    assert!(matches!(e.kind, ErrorKind::Crc { index: 0, field: "data", .. }), "{e}");
    let msg = e.to_string();
    assert!(msg.contains("flipped.tfrecord") && msg.contains("record 0"), "{msg}");
    // read_frames reports the same error instead of decoding garbage.
    assert!(waymo_proto::read_frames(&p, &l).is_err());

    // Truncations at several points -> clean Truncated error, never a panic.
    for cut in [5, 12, 100, bytes.len() - 3] {
        let p = dir.path().join(format!("cut{cut}.tfrecord"));
        std::fs::write(&p, &bytes[..cut]).unwrap();
        let res: Vec<_> = TfRecordReader::open(&p, &l).unwrap().collect();
        assert_eq!(res.len(), 1);
        let e = res[0].as_ref().unwrap_err();
        assert!(matches!(e.kind, ErrorKind::Truncated { .. }), "cut {cut}: {e}");
    }

    // A record larger than the limit is refused.
    let small = Limits { max_record_bytes: 1000, ..l };
    let e = TfRecordReader::open(&real(), &small).unwrap().next().unwrap().unwrap_err();
    assert!(matches!(e.kind, ErrorKind::TooLarge { .. }), "{e}");
}
