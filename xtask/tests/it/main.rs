//! The `xtask` binary on bad input: exit status 1 (never a panic's 101) and one `error:` line on
//! stderr, with the usage only for an unknown option. The cases fail before any output is
//! written; the dataset folders given are scratch ones with corrupt files, and downloads go to a
//! scratch cache, so no case can reach the network.

#![allow(clippy::unwrap_used)]

use std::path::PathBuf;
use std::process::Command;

fn scratch() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dsreach-xtask-exit-{}", std::process::id()));
    let lasa = dir.join("data").join("lasa");
    std::fs::create_dir_all(&lasa).unwrap();
    std::fs::write(lasa.join("JShape.mat"), "not a MAT file\n").unwrap();
    // A well-formed MAT v5 header and no variable (the LASA reader used to panic on it).
    let mut header = format!("{:<116}", "MATLAB 5.0 MAT-file").into_bytes();
    header.extend([0u8; 8]);
    header.extend([0x00, 0x01, b'I', b'M']);
    let lasa = dir.join("header").join("lasa");
    std::fs::create_dir_all(&lasa).unwrap();
    std::fs::write(lasa.join("JShape.mat"), header).unwrap();
    std::fs::write(dir.join("afile"), "a file").unwrap();
    dir
}

fn strings(args: &[&str]) -> Vec<String> {
    args.iter().map(|a| a.to_string()).collect()
}

#[test]
fn errors_exit_with_status_1_and_one_line() {
    let dir = scratch();
    let d = dir.display().to_string();
    let (data, header, out) = (
        format!("{d}/data"),
        format!("{d}/header"),
        format!("{d}/out"),
    );
    let value = format!("{d}/afile/value.json");
    let cases = [
        (
            strings(&["fit-lpvds", "--seed", "abc"]),
            "error: --seed: expected a non-negative integer, found `abc`".to_string(),
        ),
        (
            strings(&["train-node", "--data-dir", &data, "--value-out", &value]),
            format!("error: --value-out: cannot write {value}: {d}/afile: is not a folder"),
        ),
        (
            strings(&["fit-lpvds", "--data-dir", &data]),
            "error: loading LASA JShape: JShape.mat is not a valid LASA MAT v5 file: ".to_string(),
        ),
        (
            strings(&["reproduce-paper", "--only", "main-c", "--data-dir", &header, "--out", &out]),
            "error: output main-c was not produced: LASA JShape for panel (c): JShape.mat is not a valid LASA MAT v5 file: ".to_string(),
        ),
        (
            strings(&["fit-lpvds", "--data-dir", &data, "--bogus"]),
            "error: unknown option `--bogus`".to_string(),
        ),
    ];
    for (args, start) in cases {
        let run = Command::new(env!("CARGO_BIN_EXE_xtask"))
            .args(&args)
            .env("DSREACH_CACHE_DIR", dir.join("cache"))
            .env_remove("DSREACH_DATA_DIR")
            .env("RUST_BACKTRACE", "1")
            .output()
            .unwrap();
        let stderr = String::from_utf8(run.stderr).unwrap();
        assert_eq!(run.status.code(), Some(1), "{args:?}: {stderr}");
        // Checksum warnings and the progress lines of reproduce-paper aside.
        let lines: Vec<&str> = stderr
            .lines()
            .filter(|l| {
                !l.starts_with("warning: ")
                    && !l.starts_with('[')
                    && !l.starts_with("reproduce-paper: ")
            })
            .collect();
        assert!(lines[0].starts_with(&start), "{args:?}: {stderr}");
        if start.contains("unknown option") {
            assert_eq!(lines[1], "", "{stderr}");
            assert_eq!(lines[2], "usage:", "{stderr}");
            assert!(lines[3].starts_with("  fit-lpvds [--shape"), "{stderr}");
        } else {
            assert_eq!(lines.len(), 1, "{args:?}: one line expected: {stderr}");
        }
        assert!(!stderr.contains('\u{1b}'), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
        assert!(run.stdout.is_empty(), "{args:?}");
        assert!(!dir.join("out").exists(), "{args:?} wrote an output folder");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
