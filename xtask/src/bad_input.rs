//! Bad input to the commands, one row per case: each runs the command on an argument vector in a
//! scratch folder (under the system's temporary folder, never `docs/paper/`) and requires the
//! error as printed, and that nothing was written. No case needs the network: a command that
//! would read a dataset finds a corrupt copy in the scratch folder first.

#![allow(clippy::unwrap_used)]

use crate::figures::{Context, Output, Produced};
use crate::{render_error, reproduce_into};
use anyhow::{bail, Result};
use serde_json::json;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A MAT v5 header (128 bytes: text, subsystem offset, version 0x0100, "IM") with no variable:
/// a well-formed file without `demos`.
fn mat_header() -> Vec<u8> {
    let mut bytes = format!(
        "{:<116}",
        "MATLAB 5.0 MAT-file, written by the xtask bad-input test"
    )
    .into_bytes();
    bytes.extend([0u8; 8]);
    bytes.extend([0x00, 0x01, b'I', b'M']);
    bytes
}

/// A MAT v5 header and a compressed variable whose deflate stream is cut short.
fn mat_cut_deflate() -> Vec<u8> {
    let mut bytes = mat_header();
    bytes.extend(15u32.to_le_bytes()); // miCOMPRESSED
    bytes.extend(64u32.to_le_bytes());
    bytes.extend([0x78, 0x9c, 0x63, 0x60, 0x60]);
    bytes
}

/// A fresh scratch folder with the files the cases refer to:
/// `afile` (a file), `folder/` (a folder), `rp/main_a.png/` (a folder where a figure goes),
/// `bad-results/results.json` (not JSON), `odd-results/results.json` (JSON, not ours), and data
/// folders with a corrupt `lasa/JShape.mat`:
/// `data` (text), `data-header` (a MAT header and nothing else), `data-deflate` (a cut deflate
/// stream).
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "dsreach-bad-input-{name}-{}-{}",
        std::process::id(),
        SERIAL.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("folder")).unwrap();
    std::fs::create_dir_all(dir.join("rp").join("main_a.png")).unwrap();
    std::fs::create_dir_all(dir.join("bad-results")).unwrap();
    std::fs::write(dir.join("bad-results").join("results.json"), "<not JSON>").unwrap();
    std::fs::create_dir_all(dir.join("odd-results")).unwrap();
    std::fs::write(dir.join("odd-results").join("results.json"), "{}").unwrap();
    std::fs::write(dir.join("afile"), "a file").unwrap();
    for (folder, bytes) in [
        ("data", b"not a MAT file\n".to_vec()),
        ("data-header", mat_header()),
        ("data-deflate", mat_cut_deflate()),
    ] {
        let lasa = dir.join(folder).join("lasa");
        std::fs::create_dir_all(&lasa).unwrap();
        std::fs::write(lasa.join("JShape.mat"), bytes).unwrap();
    }
    dir
}

static SERIAL: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// Every file and folder under `dir` with its contents (folders: empty).
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut all = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                all.insert(path.clone(), Vec::new());
                stack.push(path);
            } else {
                all.insert(path.clone(), std::fs::read(&path).unwrap());
            }
        }
    }
    all
}

/// How the printed error must look.
enum Expect {
    /// Exactly this text.
    Exact(&'static str),
    /// One line starting with this text.
    Line(&'static str),
    /// This text, then the usage of the command (which must mention `mention`).
    Usage(&'static str, &'static str),
}

/// `{dir}` in the arguments and messages is the case's scratch folder.
const CASES: &[(&[&str], Expect)] = {
    use Expect::*;
    &[
        // Numbers: each names the flag and the value.
        (&["fit-lpvds", "--seed", "abc"], Exact("error: --seed: expected a non-negative integer, found `abc`")),
        (&["fit-lpvds", "--seed", "-1"], Exact("error: --seed: expected a non-negative integer, found `-1`")),
        (&["train-node", "--seed", "1.5"], Exact("error: --seed: expected a non-negative integer, found `1.5`")),
        (&["train-node", "--seed", "18446744073709551616"], Exact("error: --seed: expected a non-negative integer, found `18446744073709551616`")),
        (&["fit-lpvds", "--seed"], Exact("error: --seed: missing value")),
        (&["fit-lpvds", "--seed", "--max-k", "3"], Exact("error: --seed: missing value (found the option `--max-k`)")),
        (&["fit-lpvds", "--max-k", "0"], Exact("error: --max-k: expected an integer from 1 to 50, found `0`")),
        (&["fit-lpvds", "--max-k", "100000000000000000000000"], Exact("error: --max-k: expected an integer from 1 to 50, found `100000000000000000000000`")),
        (&["fit-lpvds", "--margin", "nan"], Exact("error: --margin: expected a finite number > 0, found `nan`")),
        (&["fit-lpvds", "--margin", "0"], Exact("error: --margin: expected a finite number > 0, found `0`")),
        (&["fit-lpvds", "--margin", "inf"], Exact("error: --margin: expected a finite number > 0, found `inf`")),
        (&["fit-lpvds", "--direction-weight", "nan"], Exact("error: --direction-weight: expected a number >= 0 and <= 1000, found `nan`")),
        (&["fit-lpvds", "--direction-weight", "-1"], Exact("error: --direction-weight: expected a number >= 0 and <= 1000, found `-1`")),
        (&["fit-lpvds", "--direction-weight", "1e999"], Exact("error: --direction-weight: expected a number >= 0 and <= 1000, found `1e999`")),
        (&["fit-lpvds", "--direction-weight", "1e300"], Exact("error: --direction-weight: expected a number >= 0 and <= 1000, found `1e300`")),
        (&["train-node", "--iterations", "0"], Exact("error: --iterations: expected an integer from 1 to 1000000, found `0`")),
        (&["train-node", "--iterations", "1e3"], Exact("error: --iterations: expected an integer from 1 to 1000000, found `1e3`")),
        (&["train-node", "--iterations", "1000001"], Exact("error: --iterations: expected an integer from 1 to 1000000, found `1000001`")),
        (&["train-node", "--hidden", "0"], Exact("error: --hidden: expected an integer from 1 to 64, found `0`")),
        (&["train-node", "--hidden", "65"], Exact("error: --hidden: expected an integer from 1 to 64, found `65`")),
        (&["train-node", "--hidden", "18446744073709551616"], Exact("error: --hidden: expected an integer from 1 to 64, found `18446744073709551616`")),
        (&["train-node", "--decay-rate", "-1"], Exact("error: --decay-rate: expected a finite number > 0, found `-1`")),
        (&["train-node", "--decay-rate", "nan"], Exact("error: --decay-rate: expected a finite number > 0, found `nan`")),
        (&["train-node", "--decay-rate", "-inf"], Exact("error: --decay-rate: expected a finite number > 0, found `-inf`")),
        (&["train-node", "--learning-rate", "0"], Exact("error: --learning-rate: expected a number > 0 and <= 1, found `0`")),
        (&["train-node", "--learning-rate", "2"], Exact("error: --learning-rate: expected a number > 0 and <= 1, found `2`")),
        (&["train-node", "--learning-rate", "NaN"], Exact("error: --learning-rate: expected a number > 0 and <= 1, found `NaN`")),
        // Names, repeats, unknown words.
        (&["fit-lpvds", "--shape", "Nope"], Line("error: --shape: unknown LASA shape `Nope`; known: ")),
        (&["train-node", "--shape", ""], Exact("error: --shape: empty value")),
        (&["fit-lpvds", "--seed", "1", "--seed", "2"], Exact("error: --seed: given twice")),
        (&["fit-lpvds", "--bogus"], Usage("error: unknown option `--bogus`", "fit-lpvds [--shape")),
        (&["train-node", "JShape"], Usage("error: unexpected argument `JShape`", "train-node [--shape")),
        (&["reproduce-paper", "--bogus"], Usage("error: unknown option `--bogus`", "reproduce-paper [--only")),
        (&["reproduce-paper", "--only"], Exact("error: --only: missing value")),
        (&["reproduce-paper", "--only", "nope", "--out", "{dir}/new"], Exact("error: --only: unknown output id `nope`; known: spiral-landscape, table1, headon, main-a, main-b, main-c, main-de, table2, reactive")),
        (&["tidy", "extra"], Usage("error: unexpected argument `extra`", "tidy")),
        // The liveness benchmark: flags checked before any run.
        (&["liveness", "--runs-per-family", "0"], Exact("error: --runs-per-family: expected an integer from 1 to 10000000, found `0`")),
        (&["liveness", "--runs-per-family", "10000001"], Exact("error: --runs-per-family: expected an integer from 1 to 10000000, found `10000001`")),
        (&["liveness", "--seed", "-3"], Exact("error: --seed: expected a non-negative integer, found `-3`")),
        (&["liveness", "--threads", "0"], Exact("error: --threads: expected an integer from 1 to 256, found `0`")),
        (&["liveness", "--families", "spiral,bogus"], Exact("error: --families: unknown family `bogus`; known: spiral, linear, lpvds, node, moving, sampled")),
        (&["liveness", "--families", "spiral,,linear"], Exact("error: --families: unknown family ``; known: spiral, linear, lpvds, node, moving, sampled")),
        (&["liveness", "--families", "node,node"], Exact("error: --families: family `node` given twice")),
        (&["liveness", "--families"], Exact("error: --families: missing value")),
        (&["liveness", "--bogus"], Usage("error: unknown option `--bogus`", "liveness [--runs-per-family")),
        // The SE(3) soundness check: flags checked before any work.
        (&["se3-soundness", "--samples", "0"], Exact("error: --samples: expected an integer from 1 to 1000000, found `0`")),
        (&["se3-soundness", "--threads", "0"], Exact("error: --threads: expected an integer from 1 to 256, found `0`")),
        (&["se3-soundness", "--skills", "pouring,nope"], Line("error: --skills: unknown CLFD skill `nope`; known: ")),
        (&["se3-soundness", "--skills", "pouring,pouring"], Exact("error: --skills: `pouring` is given twice (position 2)")),
        (&["se3-soundness", "--bogus"], Usage("error: unknown option `--bogus`", "se3-soundness [--samples")),
        (&["liveness", "--out", "{dir}/afile"], Exact("error: --out: {dir}/afile: is not a folder")),
        (&["liveness", "--out", "{dir}/afile/sub"], Exact("error: --out: {dir}/afile: is not a folder, so {dir}/afile/sub cannot be created")),
        (&["frobnicate"], Usage("error: unknown command `frobnicate`", "train-node [--shape")),
        // Output paths, checked before any work.
        (&["fit-lpvds", "--out", "{dir}/folder"], Exact("error: --out: {dir}/folder: is a folder, expected a file")),
        (&["fit-lpvds", "--out", "{dir}/afile/model.json"], Exact("error: --out: cannot write {dir}/afile/model.json: {dir}/afile: is not a folder")),
        (&["fit-lpvds", "--out", "{dir}/afile/sub/model.json"], Exact("error: --out: cannot write {dir}/afile/sub/model.json: {dir}/afile: is not a folder, so {dir}/afile/sub cannot be created")),
        (&["train-node", "--out", "{dir}/node.json", "--value-out", "{dir}/afile/value.json"], Exact("error: --value-out: cannot write {dir}/afile/value.json: {dir}/afile: is not a folder")),
        (&["train-node", "--out", "{dir}/n.json", "--value-out", "{dir}/./n.json"], Exact("error: --value-out and --out name the same file {dir}/./n.json")),
        (&["train-node", "--shape", "Angle", "--value-out", "{dir}/value.json"], Exact("error: --value-out trains the value network of panel (b), which uses JShape, not --shape Angle")),
        (&["reproduce-paper", "--out", "{dir}/afile"], Exact("error: --out: {dir}/afile: is not a folder")),
        (&["reproduce-paper", "--out", "{dir}/afile/paper"], Exact("error: --out: {dir}/afile: is not a folder, so {dir}/afile/paper cannot be created")),
        (&["reproduce-paper", "--only", "main-a", "--out", "{dir}/rp"], Exact("error: --out: {dir}/rp/main_a.png: is a folder, expected a file")),
        (&["reproduce-paper", "--only", "main-a", "--out", "{dir}/bad-results"], Line("error: {dir}/bad-results/results.json is not valid JSON (remove it to start afresh): expected value at line 1 column 1")),
        // A data folder that is not one, before any work.
        (&["fit-lpvds", "--data-dir", "{dir}/afile", "--out", "{dir}/new/model.json"], Line("error: the data folder {dir}/afile (--data-dir / DSREACH_DATA_DIR) is a file")),
        (&["train-node", "--data-dir", "{dir}/missing", "--value-out", "{dir}/new/value.json"], Line("error: the data folder {dir}/missing (--data-dir / DSREACH_DATA_DIR) does not exist")),
        (&["reproduce-paper", "--only", "spiral-landscape", "--data-dir", "{dir}/afile", "--out", "{dir}/new"], Line("error: the data folder {dir}/afile (--data-dir / DSREACH_DATA_DIR) is a file")),
        (&["reproduce-paper", "--only", "main-a", "--out", "{dir}/odd-results"], Exact("error: {dir}/odd-results/results.json has no `outputs` object: not written by reproduce-paper (remove it to start afresh)")),
        // Corrupt datasets: one line naming the shape and the file, exit before any output.
        (&["fit-lpvds", "--data-dir", "{dir}/data", "--out", "{dir}/new/model.json"], Line("error: loading LASA JShape: JShape.mat is not a valid LASA MAT v5 file: ")),
        (&["fit-lpvds", "--data-dir", "{dir}/data-header"], Line("error: loading LASA JShape: JShape.mat is not a valid LASA MAT v5 file: ")),
        (&["train-node", "--data-dir", "{dir}/data-deflate", "--out", "{dir}/new/node.json", "--value-out", "{dir}/new/value.json"], Line("error: loading LASA JShape: JShape.mat is not a valid LASA MAT v5 file: ")),
        (&["reproduce-paper", "--only", "main-c", "--data-dir", "{dir}/data", "--out", "{dir}/new"], Line("error: output main-c was not produced: LASA JShape for panel (c): JShape.mat is not a valid LASA MAT v5 file: ")),
        (&["reproduce-paper", "--only", "main-b", "--data-dir", "{dir}/data-header", "--out", "{dir}/new"], Line("error: output main-b was not produced: LASA JShape for panel (b): JShape.mat is not a valid LASA MAT v5 file: ")),
    ]
};

/// The arguments with `{dir}` filled in, and, for a command that reads data or writes outputs
/// and is not given where, the corrupt data folder and a folder under the scratch one: should a
/// case be accepted by mistake, it fails there, without the network and away from `docs/paper/`.
fn guarded(args: &[&str], dir: &str) -> Vec<String> {
    let mut out: Vec<String> = args.iter().map(|a| a.replace("{dir}", dir)).collect();
    if let Some(command) = out.first().cloned() {
        let mut guard = |flag: &str, value: String| {
            if !out.iter().any(|a| a == flag) {
                out.splice(1..1, [flag.to_string(), value]);
            }
        };
        if ["fit-lpvds", "train-node", "reproduce-paper"].contains(&command.as_str()) {
            guard("--data-dir", format!("{dir}/data"));
        }
        if command == "reproduce-paper" || command == "liveness" {
            guard("--out", format!("{dir}/guard"));
        }
        if command == "liveness" {
            // Should a case be accepted by mistake, it runs one scene, not the default benchmark.
            guard("--families", "spiral".to_string());
            guard("--runs-per-family", "1".to_string());
        }
    }
    out
}

#[test]
fn bad_command_lines_are_rejected_with_the_flag_or_file_at_fault_and_write_nothing() {
    for (args, expect) in CASES {
        let dir = scratch("cli");
        let d = dir.display().to_string();
        let args = guarded(args, &d);
        let before = snapshot(&dir);
        let printed = match crate::run(&args) {
            Ok(()) => panic!("{args:?} succeeded"),
            Err(e) => render_error(&e),
        };
        match expect {
            Expect::Exact(text) => assert_eq!(printed, text.replace("{dir}", &d), "{args:?}"),
            Expect::Line(start) => {
                assert!(
                    printed.starts_with(&start.replace("{dir}", &d)) && !printed.contains('\n'),
                    "{args:?}: {printed}"
                );
                assert!(
                    !printed.contains('\u{1b}'),
                    "{args:?}: escape codes in {printed}"
                );
            }
            Expect::Usage(first, mention) => {
                let (line, usage) = printed.split_once("\n\nusage:").unwrap();
                assert_eq!(line, *first, "{args:?}");
                assert!(usage.contains(mention), "{args:?}: {usage}");
            }
        }
        if matches!(expect, Expect::Line(s) if s.contains("--shape")) {
            assert!(
                printed.ends_with(&datasets::LASA_SHAPES.join(", ")),
                "{printed}"
            );
        }
        assert!(
            before == snapshot(&dir),
            "{args:?} changed the scratch folder"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

fn skips(_: &mut Context<'_>) -> Result<Produced> {
    Ok(Produced {
        results: json!({}),
        skipped: Some("dataset Z is not available".into()),
    })
}

fn writes(ctx: &mut Context<'_>) -> Result<Produced> {
    ctx.write("a.txt", "A")?;
    Ok(Produced {
        results: json!({"a": 1}),
        skipped: None,
    })
}

fn fails_midway(ctx: &mut Context<'_>) -> Result<Produced> {
    ctx.write("b.txt", "B")?;
    bail!("b failed after writing b.txt")
}

fn undeclared(ctx: &mut Context<'_>) -> Result<Produced> {
    ctx.write("c.txt", "C")?;
    ctx.write("d.txt", "D")?;
    Ok(Produced {
        results: json!({"c": 1}),
        skipped: None,
    })
}

const TEST_OUTPUTS: &[Output] = &[
    Output {
        id: "writes",
        title: "writes a.txt",
        files: &["a.txt"],
        make: writes,
    },
    Output {
        id: "skips",
        title: "skipped for want of a dataset",
        files: &[],
        make: skips,
    },
    Output {
        id: "fails",
        title: "fails after writing",
        files: &["b.txt"],
        make: fails_midway,
    },
    Output {
        id: "undeclared",
        title: "writes a file it does not declare",
        files: &["c.txt"],
        make: undeclared,
    },
];

/// A source that reads `dir/empty` (a folder without the datasets), then `dir/cache`, and never
/// downloads.
fn offline(dir: &Path) -> datasets::Source {
    std::fs::create_dir_all(dir.join("empty")).unwrap();
    datasets::Source {
        data_dir: Some(dir.join("empty")),
        cache_dir: dir.join("cache"),
        lasa_url: None,
        clfd_url: None,
        allow_download: false,
    }
}

/// `results.json` as the orchestration leaves it: the ids recorded.
fn recorded(out: &Path) -> Vec<String> {
    let doc: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("results.json")).unwrap()).unwrap();
    doc["outputs"]
        .as_object()
        .unwrap()
        .keys()
        .cloned()
        .collect()
}

#[test]
fn an_output_asked_for_and_not_produced_fails_and_leaves_its_old_files() {
    let dir = scratch("orchestration");
    let source = offline(&dir);
    let out = dir.join("out");
    let run = |only| reproduce_into(&out, TEST_OUTPUTS, only, false, false, &source);
    let message = |only| format!("{:#}", run(only).unwrap_err());

    // Nothing produced: no results.json either.
    assert_eq!(
        message(Some("skips")),
        "output skips was not produced: dataset Z is not available"
    );
    assert!(!out.exists(), "nothing written, not even the folder");
    assert_eq!(
        message(Some("fails")),
        "output fails was not produced: b failed after writing b.txt"
    );
    assert!(!out.exists());

    // The full run: the skipped output is a message, the failed ones fail the command at the end,
    // after what succeeded was written.
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("b.txt"), "old B").unwrap();
    std::fs::write(
        out.join("results.json"),
        r#"{"outputs": {"skips": {"recorded": true}, "gone": {}}}"#,
    )
    .unwrap();
    assert_eq!(message(None), "2 output(s) failed: fails, undeclared");
    assert_eq!(std::fs::read_to_string(out.join("a.txt")).unwrap(), "A");
    assert_eq!(std::fs::read_to_string(out.join("b.txt")).unwrap(), "old B");
    assert!(!out.join("c.txt").exists() && !out.join("d.txt").exists());
    assert_eq!(
        recorded(&out),
        vec!["skips", "writes"],
        "old entry kept, gone dropped"
    );
    let mut names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    names.sort();
    assert_eq!(
        names,
        vec!["a.txt", "b.txt", "results.json"],
        "no temporary left"
    );
    assert_eq!(
        message(Some("undeclared")),
        "output undeclared was not produced: writes d.txt, which its entry in `figures::all` does not declare"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_lasa_panel_asked_for_without_its_dataset_fails_with_the_reason() {
    let dir = scratch("lasa-missing");
    let source = offline(&dir);
    let out = dir.join("out");
    std::fs::create_dir_all(&out).unwrap();
    let old = r#"{"outputs": {"main-c": {"recorded": true}}}"#;
    std::fs::write(out.join("results.json"), old).unwrap();
    for (id, panel) in [("main-b", "(b)"), ("main-c", "(c)")] {
        let e = reproduce_into(
            &out,
            &crate::figures::all(),
            Some(id),
            false,
            false,
            &source,
        )
        .unwrap_err();
        let printed = render_error(&e);
        let start = format!(
            "error: output {id} was not produced: LASA JShape is not available, panel {panel} not regenerated: JShape.mat is not available: not in "
        );
        assert!(printed.starts_with(&start), "{printed}");
        assert!(printed.contains("downloads are disabled"), "{printed}");
        assert_eq!(
            std::fs::read_to_string(out.join("results.json")).unwrap(),
            old
        );
        assert_eq!(std::fs::read_dir(&out).unwrap().count(), 1);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn printed_errors_are_one_line_without_escapes_or_repeated_causes() {
    let io = std::io::Error::new(std::io::ErrorKind::NotFound, "No such file");
    let e = anyhow::Error::new(datasets::Error::Io {
        path: "/x/JShape.mat".into(),
        source: io,
    })
    .context("loading LASA JShape");
    assert_eq!(
        render_error(&e),
        "error: loading LASA JShape: /x/JShape.mat: No such file"
    );
    let e = anyhow::anyhow!("parser said:\n \u{1b}[1mno variants\u{1b}[22m\n\tat 0x0\r\n")
        .context("--out");
    assert_eq!(
        render_error(&e),
        "error: --out: parser said: no variants at 0x0"
    );
}
