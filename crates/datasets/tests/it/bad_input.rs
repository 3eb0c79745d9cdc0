//! Bad input to the readers and the source: every case is a typed error whose message is one
//! clean line naming the file (or folder) and the defect, never a panic, a huge allocation or a
//! silent skip. Files are forged here with a small MAT level-5 and NPY writer; the same writer
//! makes valid files, which must read back exactly (so the writer is checked too).

use datasets::{parse_clfd, parse_lasa, Dataset, Error, Source, MAX_FILE_BYTES};
use proptest::prelude::*;
use std::path::PathBuf;

/// A writer of MAT level-5 files, little- or big-endian.
#[derive(Clone, Copy)]
struct Mat {
    big: bool,
}

const MI_INT8: u32 = 1;
const MI_INT32: u32 = 5;
const MI_UINT32: u32 = 6;
const MI_DOUBLE: u32 = 9;
const MI_MATRIX: u32 = 14;
const MI_COMPRESSED: u32 = 15;

impl Mat {
    fn u32(self, v: u32) -> [u8; 4] {
        if self.big {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        }
    }

    /// A data element: the small form for 1 to 4 bytes of non-matrix data, else the normal form
    /// padded to 8 bytes.
    fn element(self, data_type: u32, data: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        if data_type != MI_MATRIX && !data.is_empty() && data.len() <= 4 {
            out.extend(self.u32(((data.len() as u32) << 16) | data_type));
            out.extend(data);
            out.resize(8, 0);
            return out;
        }
        out.extend(self.u32(data_type));
        out.extend(self.u32(data.len() as u32));
        out.extend(data);
        out.resize(out.len().div_ceil(8) * 8, 0);
        out
    }

    fn f64s(self, values: &[f64]) -> Vec<u8> {
        values
            .iter()
            .flat_map(|v| {
                if self.big {
                    v.to_be_bytes()
                } else {
                    v.to_le_bytes()
                }
            })
            .collect()
    }

    fn i32s(self, values: &[i32]) -> Vec<u8> {
        values.iter().flat_map(|&v| self.u32(v as u32)).collect()
    }

    fn matrix(self, class: u32, complex: bool, dims: &[i32], name: &str, body: &[u8]) -> Vec<u8> {
        let mut data = self.element(
            MI_UINT32,
            &[
                self.u32(class | if complex { 0x0800 } else { 0 }),
                self.u32(0),
            ]
            .concat(),
        );
        data.extend(self.element(MI_INT32, &self.i32s(dims)));
        data.extend(self.element(MI_INT8, name.as_bytes()));
        data.extend(body);
        self.element(MI_MATRIX, &data)
    }

    fn double(self, name: &str, dims: &[i32], values: &[f64]) -> Vec<u8> {
        self.matrix(
            6,
            false,
            dims,
            name,
            &self.element(MI_DOUBLE, &self.f64s(values)),
        )
    }

    fn cell(self, name: &str, dims: &[i32], cells: &[Vec<u8>]) -> Vec<u8> {
        self.matrix(1, false, dims, name, &cells.concat())
    }

    fn structure(self, name: &str, fields: &[&str], values: &[Vec<u8>]) -> Vec<u8> {
        let mut body = self.element(MI_INT32, &self.i32s(&[32]));
        let names: Vec<u8> = fields
            .iter()
            .flat_map(|f| {
                let mut b = f.as_bytes().to_vec();
                b.resize(32, 0);
                b
            })
            .collect();
        body.extend(self.element(MI_INT8, &names));
        body.extend(values.concat());
        self.matrix(2, false, &[1, 1], name, &body)
    }

    fn compressed(self, element: &[u8]) -> Vec<u8> {
        let z = miniz_oxide::deflate::compress_to_vec_zlib(element, 6);
        [
            self.u32(MI_COMPRESSED).to_vec(),
            self.u32(z.len() as u32).to_vec(),
            z,
        ]
        .concat()
    }

    fn file(self, elements: &[Vec<u8>]) -> Vec<u8> {
        let mut out = b"MATLAB 5.0 MAT-file, written by the dsreach tests".to_vec();
        out.resize(116, b' ');
        out.extend([0u8; 8]);
        if self.big {
            out.extend([0x01, 0x00]);
            out.extend(b"MI");
        } else {
            out.extend([0x00, 0x01]);
            out.extend(b"IM");
        }
        out.extend(elements.concat());
        out
    }
}

/// One demonstration's fields as LASA stores them (mm, mm/s, s).
#[derive(Clone, Debug)]
struct Demo {
    pos: Vec<f64>,
    vel: Vec<f64>,
    t: Vec<f64>,
}

fn demo(n: usize) -> Demo {
    Demo {
        pos: (0..2 * n).map(|i| 10.0 - i as f64).collect(),
        vel: (0..2 * n).map(|i| -(i as f64)).collect(),
        t: (0..n).map(|i| 0.1 * i as f64).collect(),
    }
}

fn demo_struct(m: Mat, d: &Demo) -> Vec<u8> {
    let columns = |v: &[f64], rows: usize| (v.len() / rows) as i32;
    m.structure(
        "",
        &["pos", "t", "vel"],
        &[
            m.double("", &[2, columns(&d.pos, 2)], &d.pos),
            m.double("", &[1, columns(&d.t, 1)], &d.t),
            m.double("", &[2, columns(&d.vel, 2)], &d.vel),
        ],
    )
}

/// A LASA-like file: `demos` (1 x k cell of structs) and `dt`, compressed as LASA is or not.
fn lasa(m: Mat, demos: &[Demo], dt: f64, compress: bool) -> Vec<u8> {
    let cells: Vec<Vec<u8>> = demos.iter().map(|d| demo_struct(m, d)).collect();
    let variables = [
        m.double("dt", &[1, 1], &[dt]),
        m.cell("demos", &[1, demos.len() as i32], &cells),
    ];
    if compress {
        m.file(
            &variables
                .iter()
                .map(|v| m.compressed(v))
                .collect::<Vec<_>>(),
        )
    } else {
        m.file(&variables)
    }
}

const LE: Mat = Mat { big: false };

/// The message is one line, without escape codes, and names the file.
fn assert_clean(err: &Error, file: &str) {
    let text = err.to_string();
    assert!(
        !text.contains('\n') && !text.contains('\x1b') && text.contains(file),
        "not one clean line naming {file}: {text:?}"
    );
}

/// The reason of a `Corrupt` error, after checking the message is clean.
fn corrupt_reason(result: Result<impl std::fmt::Debug, Error>, file: &str) -> String {
    let err = match result {
        Ok(value) => panic!("{file}: expected Corrupt, read {value:?}"),
        Err(e) => e,
    };
    assert_clean(&err, file);
    match err {
        Error::Corrupt { reason, .. } => reason,
        other => panic!("{file}: expected Corrupt, found {other:?}"),
    }
}

#[test]
fn forged_lasa_files_read_back_exactly() {
    let demos = [demo(3), demo(5)];
    for (m, compress) in [
        (LE, true),
        (LE, false),
        (Mat { big: true }, true),
        (Mat { big: true }, false),
    ] {
        let (read, dt) = parse_lasa(&lasa(m, &demos, 0.25, compress), "forged.mat").unwrap();
        assert_eq!(dt, 0.25);
        assert_eq!(read.len(), 2);
        for (r, d) in read.iter().zip(&demos) {
            assert_eq!(r.times, d.t);
            for (i, p) in r.positions.iter().enumerate() {
                assert_eq!(p.x, d.pos[2 * i] * 1e-3);
                assert_eq!(p.y, d.pos[2 * i + 1] * 1e-3);
                assert_eq!(r.velocities[i].y, d.vel[2 * i + 1] * 1e-3);
            }
        }
    }
}

#[test]
fn malformed_lasa_files_are_corrupt_with_one_line_naming_the_defect() {
    // The cases cut from the real file run only where it is available (datasets::test_data).
    let real = datasets::test_data::or_skip(
        datasets::test_data::source().fetch(Dataset::Lasa, "JShape.mat"),
    )
    .unwrap()
    .map(|(bytes, _)| bytes);
    let m = LE;
    let ok = demo(4);
    let with = |d: Demo| lasa(m, &[d], 0.1, false);
    let nan_t = Demo {
        t: vec![0.0, f64::NAN, 0.2, 0.3],
        ..ok.clone()
    };
    let flat_t = Demo {
        t: vec![0.0, 0.1, 0.1, 0.3],
        ..ok.clone()
    };
    let short_vel = Demo {
        vel: vec![0.0; 6],
        ..ok.clone()
    };
    let inf_pos = Demo {
        pos: [vec![f64::INFINITY], vec![0.0; 7]].concat(),
        ..ok.clone()
    };
    let only = |variables: &[Vec<u8>]| m.file(variables);
    let missing_field = m.cell(
        "demos",
        &[1, 1],
        &[m.structure(
            "",
            &["pos", "t"],
            &[m.double("", &[2, 4], &ok.pos), m.double("", &[1, 4], &ok.t)],
        )],
    );
    let dt = m.double("dt", &[1, 1], &[0.1]);
    let cells = [demo_struct(m, &ok)];
    let mut hdf5 = vec![0u8; 600];
    hdf5[512..516].copy_from_slice(b"\x89HDF");
    let mut version = with(ok.clone());
    version[124] = 0x00;
    version[125] = 0x02;
    let mut bad_zlib = m.compressed(&dt);
    let last = bad_zlib.len() - 1;
    bad_zlib[last] ^= 0xff;
    // 65 MiB of zeros compress to about 65 kB.
    let bomb = m.compressed(&vec![0u8; datasets::MAX_DECOMPRESSED_BYTES + 1024]);
    let huge_cells = m.matrix(1, false, &[1, i32::MAX], "demos", &[]);
    let overflow = m.matrix(1, false, &[i32::MAX, i32::MAX, i32::MAX], "demos", &[]);
    let negative = m.matrix(6, false, &[1, -3], "dt", &[]);
    let short_data = m.matrix(
        6,
        false,
        &[1, 2],
        "dt",
        &m.element(MI_DOUBLE, &m.f64s(&[1.0])),
    );
    let small_too_big = {
        let mut e = m.element(MI_MATRIX, &[]);
        e[..4].copy_from_slice(&m.u32((9 << 16) | MI_INT8));
        e
    };
    let past_end = [m.u32(MI_MATRIX), m.u32(1 << 30)].concat();
    let complex_dt = m.matrix(
        6,
        true,
        &[1, 1],
        "dt",
        &m.element(MI_DOUBLE, &m.f64s(&[0.1])),
    );
    let char_pos = m.cell(
        "demos",
        &[1, 1],
        &[m.structure(
            "",
            &["pos", "t", "vel"],
            &[
                m.matrix(4, false, &[2, 4], "", &m.element(4, &[0u8; 16])),
                m.double("", &[1, 4], &ok.t),
                m.double("", &[2, 4], &ok.vel),
            ],
        )],
    );
    let mut cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("empty file", vec![], "shorter than the 128-byte MAT header"),
        (
            "text",
            b"not a mat file at all".to_vec(),
            "shorter than the 128-byte",
        ),
        ("HDF5 (v7.3)", hdf5, "HDF5"),
        ("wrong version", version, "MAT version 0x0200"),
        (
            "no dt",
            only(&[m.cell("demos", &[1, 1], &cells)]),
            "no variable `dt` (the file holds: demos)",
        ),
        (
            "dt zero",
            lasa(m, std::slice::from_ref(&ok), 0.0, false),
            "`dt` is 0",
        ),
        (
            "dt negative",
            lasa(m, std::slice::from_ref(&ok), -0.5, true),
            "`dt` is -0.5",
        ),
        (
            "dt NaN",
            lasa(m, std::slice::from_ref(&ok), f64::NAN, false),
            "`dt` is NaN",
        ),
        (
            "dt two values",
            only(&[
                m.double("dt", &[1, 2], &[0.1, 0.2]),
                m.cell("demos", &[1, 1], &cells),
            ]),
            "`dt` has 2 values",
        ),
        (
            "dt complex",
            only(&[complex_dt, m.cell("demos", &[1, 1], &cells)]),
            "`dt` is complex",
        ),
        (
            "demos numeric",
            only(&[dt.clone(), m.double("demos", &[1, 1], &[1.0])]),
            "`demos` is a numeric array, expected a cell array",
        ),
        (
            "demos of numbers",
            only(&[
                dt.clone(),
                m.cell("demos", &[1, 1], &[m.double("", &[1, 1], &[1.0])]),
            ]),
            "demonstration 0 is a numeric array, expected a struct",
        ),
        (
            "demos empty",
            only(&[dt.clone(), m.cell("demos", &[1, 0], &[])]),
            "`demos` holds no demonstration",
        ),
        (
            "no vel field",
            only(&[dt.clone(), missing_field]),
            "demonstration 0 has no field `vel`",
        ),
        (
            "pos as char",
            only(&[dt.clone(), char_pos]),
            "`pos` is a char array",
        ),
        (
            "t NaN",
            with(nan_t),
            "demonstration 0: `t`: value 1 is not finite (NaN)",
        ),
        (
            "pos infinite",
            with(inf_pos),
            "demonstration 0: `pos`: value 0 is not finite (inf)",
        ),
        (
            "t not increasing",
            with(flat_t),
            "`t` does not increase at sample 2",
        ),
        (
            "vel too short",
            with(short_vel),
            "`vel` 3 (expected the same n",
        ),
        ("bad zlib", only(&[bad_zlib]), "is not valid zlib data"),
        (
            "decompression bomb",
            only(&[bomb]),
            "decompresses to more than the limit",
        ),
        (
            "2^31 cells in no bytes",
            only(&[dt.clone(), huge_cells]),
            "declares 2147483647 cells in 0 bytes",
        ),
        ("dimensions overflow", only(&[overflow]), "overflow"),
        (
            "negative dimension",
            only(&[negative]),
            "dimension 1 is negative (-3)",
        ),
        (
            "data shorter than dims",
            only(&[short_data, m.cell("demos", &[1, 1], &cells)]),
            "8 bytes of data for 2 values",
        ),
        (
            "small element over 4 bytes",
            only(&[small_too_big]),
            "declares 9 bytes (at most 4)",
        ),
        (
            "element past the end",
            only(&[past_end]),
            "declares 1073741824 bytes, only 0 follow",
        ),
        (
            "top-level double",
            only(&[m.element(MI_DOUBLE, &m.f64s(&[1.0]))]),
            "has data type 9, expected a matrix",
        ),
        (
            "compressed non-matrix",
            only(&[m.compressed(&m.element(MI_DOUBLE, &m.f64s(&[1.0])))]),
            "holds data type 9",
        ),
    ];
    if let Some(real) = &real {
        cases.extend([
            (
                "header only (128 bytes)",
                real[..128].to_vec(),
                "no variable `demos` (the file holds: nothing)",
            ),
            (
                "real file without demos",
                real[..179].to_vec(),
                "no variable `demos` (the file holds: dt)",
            ),
            (
                "real file cut at 200 bytes",
                real[..200].to_vec(),
                "declares 344522 bytes, only 13 follow",
            ),
            (
                "real file cut in half",
                real[..real.len() / 2].to_vec(),
                "only",
            ),
        ]);
    }
    for (name, bytes, expected) in cases {
        let file = format!("{}.mat", name.replace(' ', "_"));
        let reason = corrupt_reason(parse_lasa(&bytes, &file), &file);
        assert!(
            reason.contains(expected),
            "{name}: {reason:?} lacks {expected:?}"
        );
    }
    // Over the size limit: refused before parsing.
    let big = vec![0u8; MAX_FILE_BYTES + 1];
    let err = parse_lasa(&big, "big.mat").unwrap_err();
    assert!(matches!(err, Error::TooLarge { bytes, .. } if bytes == MAX_FILE_BYTES as u64 + 1));
    assert_clean(&err, "big.mat");
}

/// An NPY file with the given header dict and data.
fn npy(dict: &str, data: &[u8]) -> Vec<u8> {
    let mut h = dict.to_string();
    while !(10 + h.len() + 1).is_multiple_of(64) {
        h.push(' ');
    }
    h.push('\n');
    let mut b = b"\x93NUMPY\x01\x00".to_vec();
    b.extend((h.len() as u16).to_le_bytes());
    b.extend(h.as_bytes());
    b.extend(data);
    b
}

fn c_order(shape: &str) -> String {
    format!("{{'descr': '<f8', 'fortran_order': False, 'shape': {shape}, }}")
}

/// `steps` CLFD rows (position cm, identity-ish unit quaternion) as little-endian bytes.
fn rows(steps: usize) -> Vec<f64> {
    (0..steps)
        .flat_map(|s| {
            let a = 0.1 * s as f64;
            [20.0 + s as f64, 30.0, 40.0, a.cos(), a.sin(), 0.0, 0.0]
        })
        .collect()
}

fn le(values: &[f64]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

#[test]
fn forged_clfd_files_read_back_exactly_in_either_order_and_byte_order() {
    // Two demonstrations of three steps.
    let values: Vec<f64> = [rows(3), rows(3).iter().map(|v| v * 0.5).collect()].concat();
    let values: Vec<f64> = values
        .chunks(7)
        .flat_map(|r| {
            let mut r = r.to_vec();
            let n = (r[3] * r[3] + r[4] * r[4]).sqrt();
            r[3] /= n;
            r[4] /= n;
            r
        })
        .collect();
    let c = parse_clfd(&npy(&c_order("(2, 3, 7)"), &le(&values)), "c.npy").unwrap();
    assert_eq!(c.len(), 2);
    assert_eq!(c[1].positions[2].x, values[7 * 5] * 1e-2);
    // The same array stored in Fortran order (first index fastest) and big-endian.
    let mut fortran = vec![0.0; values.len()];
    for d in 0..2 {
        for s in 0..3 {
            for k in 0..7 {
                fortran[d + 2 * (s + 3 * k)] = values[(d * 3 + s) * 7 + k];
            }
        }
    }
    let f = npy(
        "{'descr': '<f8', 'fortran_order': True, 'shape': (2, 3, 7), }",
        &le(&fortran),
    );
    assert_eq!(parse_clfd(&f, "f.npy").unwrap(), c);
    let be: Vec<u8> = values.iter().flat_map(|v| v.to_be_bytes()).collect();
    let b = npy(
        "{'descr': '>f8', 'fortran_order': False, 'shape': (2, 3, 7), }",
        &be,
    );
    assert_eq!(parse_clfd(&b, "b.npy").unwrap(), c);
}

#[test]
fn malformed_clfd_files_are_corrupt_and_no_header_is_trusted() {
    let one = le(&rows(1));
    let mut nan = rows(2);
    nan[8] = f64::NAN;
    let mut off_sphere = rows(2);
    off_sphere[10] = 2.0;
    let mut v4 = npy(&c_order("(1, 1, 7)"), &one);
    v4[6] = 4;
    let mut cut = npy(&c_order("(1, 1, 7)"), &one);
    cut[8] = 0xff;
    cut[9] = 0x7f;
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("empty", vec![], "no NPY magic"),
        (
            "garbage",
            b"\x93NUMPY garbage".to_vec(),
            "format version 32, expected 1, 2 or 3",
        ),
        ("version 4", v4, "format version 4"),
        (
            "header past the end",
            cut,
            "the header declares 32767 bytes",
        ),
        ("not a dict", npy("[1, 2]", &one), "not a dict literal"),
        (
            "unknown key",
            npy(
                "{'descr': '<f8', 'fortran_order': False, 'shape': (1, 1, 7), 'x': 1}",
                &one,
            ),
            "unknown key 'x'",
        ),
        (
            "missing shape",
            npy("{'descr': '<f8', 'fortran_order': False}", &one),
            "are all required",
        ),
        (
            "float32",
            npy(
                "{'descr': '<f4', 'fortran_order': False, 'shape': (1, 1, 7), }",
                &one,
            ),
            "data type '<f4'",
        ),
        (
            "structured",
            npy(
                "{'descr': [('a', '<f8')], 'fortran_order': False, 'shape': (1, 1, 7), }",
                &one,
            ),
            "structured types",
        ),
        (
            "shape (2^62, 4, 7)",
            npy(&c_order("(4611686018427387904, 4, 7)"), &one),
            "shape [4611686018427387904, 4, 7] does not match the 56 bytes",
        ),
        (
            "shape (2^32, 2^32, 7)",
            npy(&c_order("(4294967296, 4294967296, 7)"), &one),
            "shape [4294967296, 4294967296, 7] does not match",
        ),
        (
            "shape over 64 bits",
            npy(&c_order("(99999999999999999999, 1, 7)"), &one),
            "does not fit in 64 bits",
        ),
        (
            "one value short",
            npy(&c_order("(1, 1, 7)"), &one[..48]),
            "does not match the 48 bytes",
        ),
        (
            "one value extra",
            npy(&c_order("(1, 1, 6)"), &one),
            "does not match the 56 bytes",
        ),
        (
            "2-D shape",
            npy(&c_order("(1, 7)"), &one),
            "expected (demos, steps, 7)",
        ),
        (
            "zero demos",
            npy(&c_order("(0, 5, 7)"), &[]),
            "expected (demos, steps, 7) with demos, steps >= 1",
        ),
        (
            "NaN",
            npy(&c_order("(1, 2, 7)"), &le(&nan)),
            "demo 0, step 1: py is not finite (NaN)",
        ),
        (
            "quaternion off the sphere",
            npy(&c_order("(1, 2, 7)"), &le(&off_sphere)),
            "quaternion norm",
        ),
    ];
    for (name, bytes, expected) in cases {
        let file = format!("{}.npy", name.replace(' ', "_"));
        let reason = corrupt_reason(parse_clfd(&bytes, &file), &file);
        assert!(
            reason.contains(expected),
            "{name}: {reason:?} lacks {expected:?}"
        );
    }
    let big = vec![0u8; MAX_FILE_BYTES + 1];
    let err = parse_clfd(&big, "big.npy").unwrap_err();
    assert!(matches!(err, Error::TooLarge { .. }));
    assert_clean(&err, "big.npy");
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dsreach-bad-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn a_data_folder_that_is_a_file_or_missing_is_an_error_naming_it() {
    let dir = temp("datadir");
    let file = dir.join("not-a-folder");
    std::fs::write(&file, b"x").unwrap();
    let missing = dir.join("missing");
    for (path, problem) in [
        (&file, "is a file, not a folder"),
        (&missing, "does not exist"),
    ] {
        let source = Source {
            data_dir: Some(path.clone()),
            cache_dir: dir.join("cache"),
            lasa_url: None,
            clfd_url: None,
            allow_download: false,
        };
        for dataset in [Dataset::Lasa, Dataset::Clfd] {
            let err = source.fetch(dataset, "JShape.mat").unwrap_err();
            assert!(
                matches!(&err, Error::DataDirNotAFolder { path: p, problem: q } if p == path && *q == problem),
                "{err:?}"
            );
            assert_clean(&err, &path.display().to_string());
        }
        assert!(source.check_data_dir().is_err());
    }
    // A real folder passes the check (a missing subfolder falls through to the cache).
    let source = Source {
        data_dir: Some(dir.clone()),
        cache_dir: dir.join("cache"),
        lasa_url: None,
        clfd_url: None,
        allow_download: false,
    };
    source.check_data_dir().unwrap();
    assert!(matches!(
        source.fetch(Dataset::Lasa, "JShape.mat"),
        Err(Error::Unavailable { .. })
    ));
    // A local file over the size limit is refused before it is read (a sparse file).
    std::fs::create_dir_all(dir.join("lasa")).unwrap();
    let big = dir.join("lasa/JShape.mat");
    std::fs::File::create(&big)
        .unwrap()
        .set_len(MAX_FILE_BYTES as u64 + 1)
        .unwrap();
    let err = source.fetch(Dataset::Lasa, "JShape.mat").unwrap_err();
    assert!(
        matches!(&err, Error::TooLarge { path, .. } if *path == big),
        "{err:?}"
    );
    assert_clean(&err, &big.display().to_string());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Finite, huge, tiny, NaN and infinite numbers.
fn any_number() -> impl Strategy<Value = f64> {
    prop_oneof![
        -1e3..1e3f64,
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(f64::MAX),
        Just(-f64::MAX),
        Just(f64::MIN_POSITIVE),
        Just(5e-324),
        Just(0.0),
        Just(-0.0),
        any::<f64>(),
    ]
}

/// What a successful LASA read guarantees.
fn check_lasa(
    result: Result<(Vec<datasets::Demonstration>, f64), Error>,
) -> Result<(), TestCaseError> {
    match result {
        Ok((demos, dt)) => {
            prop_assert!(dt.is_finite() && dt > 0.0);
            prop_assert!(!demos.is_empty());
            for d in &demos {
                let n = d.times.len();
                prop_assert!(n >= 2 && d.positions.len() == n && d.velocities.len() == n);
                prop_assert!(d.times.windows(2).all(|w| w[1] > w[0]));
                prop_assert!(d.times.iter().all(|t| t.is_finite()));
                prop_assert!(d
                    .positions
                    .iter()
                    .chain(&d.velocities)
                    .all(|p| p.iter().all(|c| c.is_finite())));
            }
        }
        Err(e @ Error::Corrupt { .. }) => {
            let text = e.to_string();
            prop_assert!(!text.contains('\n') && text.contains("p.mat"), "{}", text);
        }
        Err(e) => prop_assert!(false, "unexpected error {e:?}"),
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Arbitrary bytes, with or without a valid header in front.
    #[test]
    fn lasa_reader_never_panics_on_arbitrary_bytes(
        tail in proptest::collection::vec(any::<u8>(), 0..600),
        with_header in any::<bool>(),
    ) {
        let bytes = if with_header { [LE.file(&[]), tail].concat() } else { tail };
        check_lasa(parse_lasa(&bytes, "p.mat"))?;
    }

    /// A valid forged file with bytes overwritten, or cut short, anywhere.
    #[test]
    fn lasa_reader_never_panics_on_mutated_files(
        edits in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..6),
        cut in any::<prop::sample::Index>(),
        compress in any::<bool>(),
        truncate in any::<bool>(),
    ) {
        let mut bytes = lasa(LE, &[demo(3), demo(4)], 0.1, compress);
        for (at, b) in edits {
            let i = at.index(bytes.len());
            bytes[i] = b;
        }
        if truncate {
            bytes.truncate(cut.index(bytes.len()));
        }
        check_lasa(parse_lasa(&bytes, "p.mat"))?;
    }

    /// Random values (huge, tiny, NaN, infinite) in every field: a read with the documented
    /// guarantees, or Corrupt.
    #[test]
    fn lasa_reader_checks_every_value(
        values in proptest::collection::vec(any_number(), 12),
        dt in any_number(),
    ) {
        let d = Demo { pos: values[..6].to_vec(), vel: values[6..12].to_vec(), t: vec![0.0, 0.5, 1.0] };
        let ok = d.pos.iter().chain(&d.vel).all(|v| v.is_finite()) && dt.is_finite() && dt > 0.0;
        let result = parse_lasa(&lasa(LE, &[d], dt, false), "p.mat");
        prop_assert_eq!(result.is_ok(), ok);
        check_lasa(result)?;
    }

    /// Any shape in the header, any amount of data: Corrupt unless they agree.
    #[test]
    fn clfd_reader_never_trusts_the_shape(
        shape in proptest::collection::vec(prop_oneof![0u64..4, Just(7u64), any::<u64>(), Just(1 << 32), Just(1 << 62)], 0..4),
        values in 0usize..30,
    ) {
        let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
        let text = format!("({},)", dims.join(", "));
        let data = le(&rows(values.div_ceil(7)))[..8 * values].to_vec();
        match parse_clfd(&npy(&c_order(&text), &data), "p.npy") {
            Ok(demos) => {
                prop_assert!(shape.len() == 3 && shape[2] == 7);
                prop_assert_eq!(shape[0].checked_mul(shape[1]).and_then(|c| c.checked_mul(7)), Some(values as u64));
                prop_assert_eq!(demos.len() as u64, shape[0]);
            }
            Err(e @ Error::Corrupt { .. }) => prop_assert!(e.to_string().contains("p.npy")),
            Err(e) => prop_assert!(false, "unexpected error {e:?}"),
        }
    }

    /// Random values in a valid shape: unit quaternions and finite metres, or Corrupt.
    #[test]
    fn clfd_reader_checks_every_value(values in proptest::collection::vec(any_number(), 14)) {
        match parse_clfd(&npy(&c_order("(1, 2, 7)"), &le(&values)), "p.npy") {
            Ok(demos) => {
                for d in &demos {
                    prop_assert!(d.positions.iter().all(|p| p.iter().all(|c| c.is_finite())));
                    prop_assert!(d.orientations.iter().all(|q| (q.quaternion().norm() - 1.0).abs() < 1e-9));
                }
            }
            Err(e @ Error::Corrupt { .. }) => prop_assert!(e.to_string().contains("p.npy")),
            Err(e) => prop_assert!(false, "unexpected error {e:?}"),
        }
    }

    /// Arbitrary bytes after the NPY magic.
    #[test]
    fn clfd_reader_never_panics_on_arbitrary_bytes(tail in proptest::collection::vec(any::<u8>(), 0..300)) {
        let bytes = [b"\x93NUMPY\x01\x00".to_vec(), tail].concat();
        match parse_clfd(&bytes, "p.npy") {
            Ok(_) => {}
            Err(e @ Error::Corrupt { .. }) => prop_assert!(!e.to_string().contains('\n')),
            Err(e) => prop_assert!(false, "unexpected error {e:?}"),
        }
    }
}
