//! The neutral layout writer: files decode back to the rendered values.

#![allow(clippy::unwrap_used, clippy::expect_used, missing_docs)]

use std::fs;

use geloc_core::DepthMap;
use geloc_synth::neutral::{self, depth_to_mm, FrameRecord, SceneRecord};
use geloc_synth::{Rig, Scene, SceneSpec};

fn decode_png(bytes: &[u8]) -> (png::OutputInfo, Vec<u8>) {
    let mut reader = png::Decoder::new(bytes).read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    (info, buf)
}

#[test]
fn written_files_decode_to_the_frame() {
    let dir = tempfile::tempdir().unwrap();
    let scene = Scene::generate(&SceneSpec::new(Rig::Drive, 5, 80, 60, 2)).unwrap();
    neutral::create_layout(dir.path()).unwrap();
    let mut records = Vec::new();
    for i in 0..scene.len() {
        let frame = scene.render_frame(i).unwrap();
        let rec = neutral::write_frame(dir.path(), &frame).unwrap();

        let (info, rgb) = decode_png(&fs::read(dir.path().join(&rec.files.rgb)).unwrap());
        assert_eq!((info.width, info.height, info.color_type), (80, 60, png::ColorType::Rgb));
        assert_eq!(rgb, frame.rgb);

        let (info, raw) = decode_png(&fs::read(dir.path().join(&rec.files.depth_mm_png)).unwrap());
        assert_eq!(
            (info.bit_depth, info.color_type),
            (png::BitDepth::Sixteen, png::ColorType::Grayscale)
        );
        let mm: Vec<u16> = raw.chunks_exact(2).map(|b| u16::from_be_bytes([b[0], b[1]])).collect();
        let expected = depth_to_mm(&frame.depth);
        assert_eq!(mm, expected.data);
        assert_eq!(rec.depth.mm_overflow, expected.overflow);

        let exr = neutral::read_depth_exr(&dir.path().join(&rec.files.depth_exr)).unwrap();
        assert_eq!(exr, frame.depth, "EXR depth differs from the render");

        let json: FrameRecord = serde_json::from_slice(
            &fs::read(dir.path().join(format!("cameras/{}.json", rec.name))).unwrap(),
        )
        .unwrap();
        // serde_json's default parser may be 1 ulp off the shortest round-trip text it writes
        // (Python's float() is exact); everything else must match exactly.
        let close = |a: f64, b: f64| (a - b).abs() <= 4.0 * f64::EPSILON * a.abs().max(1.0);
        assert_eq!(
            (json.index, &json.name, &json.camera, &json.files, json.depth),
            (rec.index, &rec.name, &rec.camera, &rec.files, rec.depth)
        );
        let m = frame.world_from_cam.matrix4();
        for r in 0..4 {
            for c in 0..4 {
                assert!(close(json.world_from_cam[r][c], m[(r, c)]), "pose ({r}, {c})");
                assert_eq!(rec.world_from_cam[r][c], m[(r, c)]);
            }
        }
        let k = frame.intrinsics.matrix();
        for r in 0..3 {
            for c in 0..3 {
                assert!(close(json.k[r][c], k[(r, c)]), "K ({r}, {c})");
            }
        }
        assert!(
            close(json.intrinsics.fx, frame.intrinsics.fx)
                && json.intrinsics.cx == frame.intrinsics.cx
        );
        records.push(rec);
    }
    let scene_rec = neutral::write_scene_json(dir.path(), &scene, &records).unwrap();
    let parsed: SceneRecord =
        serde_json::from_slice(&fs::read(dir.path().join("scene.json")).unwrap()).unwrap();
    assert_eq!(parsed, scene_rec);
    assert_eq!(parsed.frames.len(), 5);
    assert_eq!(parsed.frames[3].camera, "side_left");
}

#[test]
fn millimetre_quantisation_counts_unrepresentable_depths() {
    let (d, _) = DepthMap::from_f32(5, 1, vec![0.0, 1.2344, 65.535, 65.5356, 0.0004]).unwrap();
    let mm = depth_to_mm(&d);
    assert_eq!(mm.data, vec![0, 1234, 65535, 0, 0]);
    assert_eq!((mm.overflow, mm.underflow), (1, 1));
}
