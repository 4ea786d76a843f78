//! The log readers on the LIBERO fixtures: MCAP and JSON Lines copies of one episode read the
//! same records; records survive a JSON round trip; truncated or corrupted files end with an
//! error that gives a byte offset and the frames read so far, and never panic.

use evwm_logs::log::{collect, read_episode, Episode, Format, LogReader};
use evwm_tests::shared;
use evwm_verify::state::{Frame, Scene};
use std::path::PathBuf;

fn logs() -> Vec<PathBuf> {
    let root = shared().join("fixtures").join("libero-logs");
    let mut out = Vec::new();
    for task in std::fs::read_dir(root).unwrap() {
        for f in std::fs::read_dir(task.unwrap().path()).unwrap() {
            out.push(f.unwrap().path());
        }
    }
    out.sort();
    out
}

fn read_bytes(bytes: Vec<u8>) -> Result<Episode, Box<evwm_logs::log::PartialRead>> {
    // An empty input is an error from the start ("the log is empty").
    let reader = LogReader::new(std::io::Cursor::new(bytes)).map_err(|error| {
        Box::new(evwm_logs::log::PartialRead {
            error,
            episode: Episode::default(),
        })
    })?;
    collect(reader)
}

#[test]
fn mcap_and_jsonl_copies_agree() {
    let mut pairs = 0;
    for p in logs()
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e == "jsonl"))
    {
        let j = read_episode(p).unwrap();
        let m = read_episode(p.with_extension("mcap")).unwrap();
        assert_eq!(j.scene, m.scene, "{}", p.display());
        assert_eq!(j.frames.len(), m.frames.len(), "{}", p.display());
        assert_eq!(j.frames, m.frames, "{}", p.display());
        assert!(LogReader::open(p).unwrap().format() == Format::JsonLines);
        assert!(LogReader::open(p.with_extension("mcap")).unwrap().format() == Format::Mcap);
        pairs += 1;
    }
    assert!(pairs > 0);
}

#[test]
fn records_round_trip_through_json() {
    for p in logs()
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e == "jsonl"))
    {
        let ep = read_episode(p).unwrap();
        let scene = ep.scene.unwrap();
        let text = serde_json::to_string(&scene).unwrap();
        assert_eq!(serde_json::from_str::<Scene>(&text).unwrap(), scene);
        for f in &ep.frames {
            let text = serde_json::to_string(f).unwrap();
            assert_eq!(&serde_json::from_str::<Frame>(&text).unwrap(), f);
        }
    }
    // Absent contacts and facts stay absent (unknown), empty ones stay empty (none).
    let f: Frame = serde_json::from_str(r#"{"type":"frame","t":0.5}"#).unwrap();
    assert!(f.contacts.is_none() && f.facts.is_none());
    assert_eq!(
        serde_json::to_string(&f).unwrap(),
        r#"{"type":"frame","t":0.5}"#
    );
    let f: Frame = serde_json::from_str(
        r#"{"type":"frame","t":0,"contacts":[],"facts":[],"labels":{"a":null,"b":true,"c":2}}"#,
    )
    .unwrap();
    assert_eq!(f.contacts, Some(vec![]));
    assert_eq!(f.facts, Some(vec![]));
    assert!(serde_json::from_str::<Frame>(r#"{"type":"scene","t":0}"#).is_err());
}

#[test]
fn truncated_mcap_reports_offset_and_partial_frames() {
    let path = logs()
        .into_iter()
        .find(|p| p.extension().is_some_and(|e| e == "mcap"))
        .unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let full = read_bytes(bytes.clone()).unwrap();
    let step = (bytes.len() / 211).max(1);
    // From the first cut past the magic bytes (a cut inside them is not recognised as MCAP).
    let mut cut = step.max(8);
    while cut < bytes.len() {
        match read_bytes(bytes[..cut].to_vec()) {
            Ok(ep) => panic!(
                "a file cut at {cut} of {} bytes read cleanly ({} frames)",
                bytes.len(),
                ep.frames.len()
            ),
            Err(e) => {
                assert!(
                    e.error.offset <= cut as u64,
                    "offset {} past the cut {cut}",
                    e.error.offset
                );
                assert_eq!(e.error.frames_read, e.episode.frames.len());
                assert_eq!(
                    &full.frames[..e.episode.frames.len()],
                    &e.episode.frames[..],
                    "frames before the cut are intact"
                );
                assert!(!e.error.to_string().is_empty());
            }
        }
        cut += step;
    }
}

#[test]
fn corrupted_mcap_never_panics() {
    let path = logs()
        .into_iter()
        .find(|p| p.extension().is_some_and(|e| e == "mcap"))
        .unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let mut x: u64 = 0x1234_5678_9ABC_DEF1;
    for _ in 0..300 {
        let mut b = bytes.clone();
        for _ in 0..4 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let i = (x % b.len() as u64) as usize;
            b[i] ^= (x >> 32) as u8 | 1;
        }
        // Either outcome is fine; what matters is that it returns.
        let _ = read_bytes(b);
    }
}

#[test]
fn truncated_jsonl_reports_the_bad_line() {
    let path = logs()
        .into_iter()
        .find(|p| p.extension().is_some_and(|e| e == "jsonl"))
        .unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let full = read_bytes(bytes.clone()).unwrap();
    // Cut in the middle of the fourth line.
    let starts: Vec<usize> = std::iter::once(0)
        .chain(
            bytes
                .iter()
                .enumerate()
                .filter(|(_, &c)| c == b'\n')
                .map(|(i, _)| i + 1),
        )
        .collect();
    let cut = (starts[3] + starts[4]) / 2;
    let e = read_bytes(bytes[..cut].to_vec()).unwrap_err();
    assert_eq!(e.error.offset, starts[3] as u64);
    assert_eq!(e.error.frames_read, 2);
    assert_eq!(e.episode.frames, full.frames[..2].to_vec());
    assert!(e.episode.scene.is_some());
    // Garbage that is not JSON at all.
    let e = read_bytes(b"\x00\x01not json\n".to_vec()).unwrap_err();
    assert_eq!(e.error.offset, 0);
    assert_eq!(e.error.frames_read, 0);
    // Empty input is an error: it is neither format, whatever the file is called.
    let e = read_bytes(Vec::new()).unwrap_err();
    assert_eq!((e.error.offset, e.error.frames_read), (0, 0));
    assert!(e.error.message.contains("empty"), "{}", e.error.message);
    assert_eq!(e.episode, Episode::default());
}

/// Other tools write lz4 or uncompressed chunks: rewrite a fixture episode that way and read it.
#[test]
fn lz4_and_uncompressed_mcap_read_the_same() {
    let path = logs()
        .into_iter()
        .find(|p| p.extension().is_some_and(|e| e == "mcap"))
        .unwrap();
    let original = read_episode(&path).unwrap();
    for compression in [Some(mcap::Compression::Lz4), None] {
        let mut buf = std::io::Cursor::new(Vec::new());
        {
            let mut w = mcap::WriteOptions::new()
                .compression(compression)
                .create(&mut buf)
                .unwrap();
            let meta = Default::default();
            let scene_schema = w.add_schema("evwm.scene/1", "jsonschema", b"{}").unwrap();
            let frame_schema = w.add_schema("evwm.frame/1", "jsonschema", b"{}").unwrap();
            let scene_ch = w
                .add_channel(scene_schema, "/evwm/scene", "json", &meta)
                .unwrap();
            let frame_ch = w
                .add_channel(frame_schema, "/evwm/frame", "json", &meta)
                .unwrap();
            let header = |channel_id, sequence, t: f64| mcap::records::MessageHeader {
                channel_id,
                sequence,
                log_time: (t * 1e9) as u64,
                publish_time: (t * 1e9) as u64,
            };
            let scene = serde_json::to_vec(original.scene.as_ref().unwrap()).unwrap();
            w.write_to_known_channel(&header(scene_ch, 0, 0.0), &scene)
                .unwrap();
            for (i, f) in original.frames.iter().enumerate() {
                w.write_to_known_channel(
                    &header(frame_ch, i as u32 + 1, f.t),
                    &serde_json::to_vec(f).unwrap(),
                )
                .unwrap();
            }
            w.finish().unwrap();
        }
        let back = read_bytes(buf.into_inner()).unwrap();
        assert_eq!(back, original, "{compression:?}");
    }
}
