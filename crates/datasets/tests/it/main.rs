//! Integration tests of datasets on the real files (the folder named by DSREACH_DATA_DIR, which
//! .ci/run points at ../shared/data, or the cache; skipped without them unless
//! DSREACH_REQUIRE_DATA=1), of the download path against a loopback HTTP server, and
//! (`bad_input`) of forged and malformed files.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use datasets::{
    load_clfd, load_lasa, parse_clfd, parse_lasa, test_data, Checksum, Dataset, Error, Source,
    CLFD_TASKS, LASA_SHAPES,
};
use std::io::{BufRead, BufReader, Write};
use std::net::TcpListener;
use std::path::PathBuf;

/// The real files: the data folder or the cache, never a download (`datasets::test_data`).
fn local() -> Source {
    test_data::source()
}

/// A real file's bytes, or `None` when the data is missing (skipped with one line, unless
/// DSREACH_REQUIRE_DATA=1, which fails).
fn real(dataset: Dataset, file: &str) -> Option<Vec<u8>> {
    test_data::or_skip(local().fetch(dataset, file))
        .unwrap()
        .map(|(bytes, _)| bytes)
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dsreach-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn every_lasa_shape_reads_in_si_units() {
    let source = local();
    for name in LASA_SHAPES {
        let Some(shape) = test_data::or_skip(load_lasa(name, &source)).unwrap() else {
            return;
        };
        assert_eq!(shape.provenance.checksum, Checksum::Verified, "{name}");
        assert!(!shape.provenance.downloaded);
        assert!(shape.dt > 0.0);
        assert!(!shape.demonstrations.is_empty(), "{name}");
        for d in &shape.demonstrations {
            let n = d.times.len();
            assert!(n >= 100 && d.positions.len() == n && d.velocities.len() == n);
            // Metres: LASA spans tens of millimetres.
            let extent = d.positions.iter().map(|p| p.norm()).fold(0.0, f64::max);
            assert!(extent > 1e-3 && extent < 0.2, "{name}: extent {extent} m");
            // Every demonstration ends at the attractor (0, 0) with zero velocity.
            assert!(
                d.positions[n - 1].norm() < 1e-9 && d.velocities[n - 1].norm() < 1e-9,
                "{name}"
            );
            // Stored velocities agree with central differences of the positions (RMS within 5% of
            // the RMS speed; the dataset's velocities come from its own smoothing).
            let (mut err2, mut speed2) = (0.0, 0.0);
            for i in 1..n - 1 {
                let fd =
                    (d.positions[i + 1] - d.positions[i - 1]) / (d.times[i + 1] - d.times[i - 1]);
                err2 += (fd - d.velocities[i]).norm_squared();
                speed2 += d.velocities[i].norm_squared();
            }
            assert!(
                err2 < 0.05f64.powi(2) * speed2,
                "{name}: velocity RMS mismatch {}",
                (err2 / speed2).sqrt()
            );
        }
    }
    assert_eq!(
        load_lasa("JShape", &source).unwrap().demonstrations.len(),
        7
    );
}

#[test]
fn every_clfd_task_reads_as_unit_quaternions_in_metres() {
    let source = local();
    for task in CLFD_TASKS {
        let Some((demos, provenance)) = test_data::or_skip(load_clfd(task, &source)).unwrap()
        else {
            return;
        };
        assert_eq!(provenance.checksum, Checksum::Verified);
        assert_eq!(demos.len(), 9);
        for d in &demos {
            assert_eq!(d.positions.len(), 1000);
            assert!(
                d.positions.iter().all(|p| p.norm() < 1.5),
                "{task}: positions in metres"
            );
            assert!(d
                .orientations
                .iter()
                .all(|q| (q.quaternion().norm() - 1.0).abs() < 1e-9));
            // As poses: one per sample, the same position and rotation.
            let poses = d.poses();
            assert_eq!(poses.len(), 1000);
            for ((pose, p), q) in poses.iter().zip(&d.positions).zip(&d.orientations) {
                assert_eq!(pose.translation.vector, *p);
                assert_eq!(pose.rotation, *q);
            }
        }
    }
}

#[test]
fn unknown_names_and_corrupt_files_are_typed_errors() {
    let source = local();
    assert!(matches!(
        load_lasa("Spiral", &source),
        Err(Error::UnknownName { .. })
    ));
    assert!(matches!(
        load_clfd("juggling", &source),
        Err(Error::UnknownName { .. })
    ));
    let Some(real) = real(Dataset::Lasa, "JShape.mat") else {
        return;
    };
    for bad in [
        &b"not a mat file at all"[..],
        &real[..real.len() / 2],
        &real[..200],
        &[][..],
    ] {
        assert!(matches!(
            parse_lasa(bad, "bad.mat"),
            Err(Error::Corrupt { .. })
        ));
    }
    let Some(npy) = self::real(Dataset::Clfd, "pouring.npy") else {
        return;
    };
    for bad in [&b"\x93NUMPY garbage"[..], &npy[..npy.len() / 3], &[][..]] {
        assert!(matches!(
            parse_clfd(bad, "bad.npy"),
            Err(Error::Corrupt { .. })
        ));
    }
}

/// A loopback HTTP server answering GET /<name> from `files` (name -> bytes), `requests` times.
fn serve(
    files: Vec<(String, Vec<u8>)>,
    requests: usize,
) -> (String, std::thread::JoinHandle<usize>) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("http://{}/", listener.local_addr().unwrap());
    let handle = std::thread::spawn(move || {
        let mut served = 0;
        for stream in listener.incoming().take(requests) {
            let mut stream = stream.unwrap();
            let mut line = String::new();
            let mut reader = BufReader::new(stream.try_clone().unwrap());
            reader.read_line(&mut line).unwrap();
            loop {
                let mut header = String::new();
                if reader.read_line(&mut header).unwrap() == 0 || header == "\r\n" {
                    break;
                }
            }
            let path = line
                .split_whitespace()
                .nth(1)
                .unwrap_or("/")
                .trim_start_matches('/')
                .to_string();
            match files.iter().find(|(n, _)| *n == path) {
                Some((_, body)) => {
                    write!(
                        stream,
                        "HTTP/1.1 200 OK\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
                        body.len()
                    )
                    .unwrap();
                    stream.write_all(body).unwrap();
                    served += 1;
                }
                None => write!(
                    stream,
                    "HTTP/1.1 404 Not Found\r\nContent-Length: 0\r\nConnection: close\r\n\r\n"
                )
                .unwrap(),
            }
        }
        served
    });
    (url, handle)
}

#[test]
fn first_use_download_from_a_loopback_server_then_the_cache() {
    let Some(angle) = real(Dataset::Lasa, "Angle.mat") else {
        return;
    };
    let (url, server) = serve(vec![("Angle.mat".into(), angle.clone())], 1);
    let cache = temp("cache");
    let source = Source {
        data_dir: None,
        cache_dir: cache.clone(),
        lasa_url: Some(url.clone()),
        clfd_url: None,
        allow_download: true,
    };
    let shape = load_lasa("Angle", &source).unwrap();
    assert!(shape.provenance.downloaded);
    assert_eq!(shape.provenance.checksum, Checksum::Verified);
    assert_eq!(std::fs::read(cache.join("lasa/Angle.mat")).unwrap(), angle);
    assert_eq!(server.join().unwrap(), 1);
    // The server is gone: the second load comes from the cache.
    let again = load_lasa("Angle", &source).unwrap();
    assert!(!again.provenance.downloaded);
    assert_eq!(again.demonstrations, shape.demonstrations);

    // A download that differs from the known copy is flagged, naming the file.
    let mut altered = angle.clone();
    let last = altered.len() - 1;
    altered[last] ^= 0xff;
    let (url, server) = serve(vec![("Angle.mat".into(), altered)], 1);
    let other = Source {
        cache_dir: temp("cache2"),
        lasa_url: Some(url),
        ..source.clone()
    };
    let (_, provenance) = other.fetch(Dataset::Lasa, "Angle.mat").unwrap();
    assert!(matches!(provenance.checksum, Checksum::Mismatch { .. }));
    server.join().unwrap();

    // Offline (nothing listening) with nothing cached: a clear error naming the file and the fix.
    let closed = TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!("http://{}/", closed.local_addr().unwrap());
    drop(closed);
    let offline = Source {
        cache_dir: temp("cache3"),
        lasa_url: Some(url),
        ..source
    };
    let err = load_lasa("CShape", &offline).unwrap_err();
    let text = err.to_string();
    assert!(matches!(err, Error::Unavailable { .. }));
    assert!(
        text.contains("CShape.mat") && text.contains("DSREACH_DATA_DIR"),
        "{text}"
    );
}
mod bad_input;
mod lpvds;
