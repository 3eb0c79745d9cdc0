//! A reader of NumPy `.npy` files holding one array of 64-bit floats (format versions 1 to 3).
//!
//! The header is a Python dict literal (`descr`, `fortran_order`, `shape`); it is parsed here with
//! checked integers, and the shape is only trusted once its byte count, computed without overflow,
//! equals the data that follows. So a forged shape is an error ([`Defect`]), never an allocation
//! larger than the file or a panic. Layout: the NumPy "NPY format" specification
//! (`numpy.lib.format`).

use crate::mat5::Defect;

fn defect<T>(reason: impl Into<String>) -> Result<T, Defect> {
    Err(Defect(reason.into()))
}

/// A parsed file: the shape and the values, in C order (last index fastest).
pub(crate) struct Npy {
    /// The array's shape.
    pub(crate) shape: Vec<usize>,
    /// The values, `shape.iter().product()` of them, in C order.
    pub(crate) values: Vec<f64>,
}

#[derive(Debug, PartialEq)]
enum Token {
    Open(char),
    Close(char),
    Colon,
    Comma,
    Str(String),
    Int(Option<u64>),
    Word(String),
}

/// A token for messages.
fn show(token: Option<&Token>) -> String {
    match token {
        None => "the end of the header".into(),
        Some(Token::Open(c) | Token::Close(c)) => format!("'{c}'"),
        Some(Token::Colon) => "':'".into(),
        Some(Token::Comma) => "','".into(),
        Some(Token::Str(s)) => format!("the string '{s}'"),
        Some(Token::Int(Some(v))) => format!("the number {v}"),
        Some(Token::Int(None)) => "a number over 64 bits".into(),
        Some(Token::Word(w)) => format!("`{w}`"),
    }
}

fn tokens(text: &str) -> Result<Vec<Token>, Defect> {
    let mut out = Vec::new();
    let mut chars = text.char_indices().peekable();
    while let Some((i, c)) = chars.next() {
        match c {
            c if c.is_whitespace() => {}
            '{' | '(' | '[' => out.push(Token::Open(c)),
            '}' | ')' | ']' => out.push(Token::Close(c)),
            ':' => out.push(Token::Colon),
            ',' => out.push(Token::Comma),
            '\'' | '"' => {
                let mut s = String::new();
                loop {
                    match chars.next() {
                        Some((_, q)) if q == c => break,
                        Some((_, ch)) => s.push(ch),
                        None => return defect(format!("header: unterminated string at {i}")),
                    }
                }
                out.push(Token::Str(s));
            }
            '0'..='9' => {
                let mut value = Some(u64::from(c as u8 - b'0'));
                while let Some(&(_, d)) = chars.peek() {
                    if let Some(digit) = d.to_digit(10) {
                        value = value
                            .and_then(|v| v.checked_mul(10))
                            .and_then(|v| v.checked_add(u64::from(digit)));
                        chars.next();
                    } else {
                        break;
                    }
                }
                // Python 2 wrote long integers with a suffix.
                if let Some(&(_, 'L')) = chars.peek() {
                    chars.next();
                }
                out.push(Token::Int(value));
            }
            c if c.is_ascii_alphabetic() => {
                let mut w = String::from(c);
                while let Some(&(_, d)) = chars.peek() {
                    if d.is_ascii_alphanumeric() || d == '_' {
                        w.push(d);
                        chars.next();
                    } else {
                        break;
                    }
                }
                out.push(Token::Word(w));
            }
            other => return defect(format!("header: unexpected character {other:?} at {i}")),
        }
    }
    Ok(out)
}

/// The header's three entries.
struct Header {
    descr: String,
    fortran_order: bool,
    shape: Vec<u64>,
}

fn header(text: &str) -> Result<Header, Defect> {
    let t = tokens(text)?;
    let mut i = 0;
    let mut next = || {
        i += 1;
        t.get(i - 1)
    };
    if next() != Some(&Token::Open('{')) {
        return defect("header: not a dict literal");
    }
    let (mut descr, mut fortran_order, mut shape) = (None, None, None);
    loop {
        let key = match next() {
            Some(Token::Close('}')) => break,
            Some(Token::Str(k)) => k.clone(),
            other => return defect(format!("header: expected a key, found {}", show(other))),
        };
        if next() != Some(&Token::Colon) {
            return defect(format!("header: no ':' after key '{key}'"));
        }
        match key.as_str() {
            "descr" => match next() {
                Some(Token::Str(s)) => descr = Some(s.clone()),
                other => {
                    return defect(format!(
                    "header: 'descr' is {}, expected a type string (structured types are not read)",
                    show(other)
                ))
                }
            },
            "fortran_order" => match next() {
                Some(Token::Word(w)) if w == "True" => fortran_order = Some(true),
                Some(Token::Word(w)) if w == "False" => fortran_order = Some(false),
                other => {
                    return defect(format!(
                        "header: 'fortran_order' is {}, expected True or False",
                        show(other)
                    ))
                }
            },
            "shape" => {
                if next() != Some(&Token::Open('(')) {
                    return defect("header: 'shape' is not a tuple");
                }
                let mut dims = Vec::new();
                loop {
                    match next() {
                        Some(Token::Close(')')) => break,
                        Some(Token::Int(Some(d))) => dims.push(*d),
                        Some(Token::Int(None)) => {
                            return defect("header: a 'shape' entry does not fit in 64 bits")
                        }
                        other => {
                            return defect(format!(
                                "header: 'shape' holds {}, expected integers",
                                show(other)
                            ))
                        }
                    }
                    match next() {
                        Some(Token::Comma) => {}
                        Some(Token::Close(')')) => break,
                        other => {
                            return defect(format!(
                                "header: 'shape' continues with {}",
                                show(other)
                            ))
                        }
                    }
                }
                shape = Some(dims);
            }
            other => return defect(format!("header: unknown key '{other}'")),
        }
        match next() {
            Some(Token::Comma) => {}
            Some(Token::Close('}')) => break,
            other => return defect(format!("header: the dict continues with {}", show(other))),
        }
    }
    match (descr, fortran_order, shape) {
        (Some(descr), Some(fortran_order), Some(shape)) => Ok(Header {
            descr,
            fortran_order,
            shape,
        }),
        _ => defect("header: 'descr', 'fortran_order' and 'shape' are all required"),
    }
}

/// Parses a `.npy` file of little- or big-endian f64 (`<f8`, `>f8`) values, in C or Fortran
/// order (returned in C order).
pub(crate) fn parse(bytes: &[u8]) -> Result<Npy, Defect> {
    if !bytes.starts_with(b"\x93NUMPY") {
        return defect("no NPY magic (\\x93NUMPY) at the start");
    }
    let (length, start) = match bytes.get(6) {
        Some(1) => match bytes.get(8..10) {
            Some(l) => (usize::from(u16::from_le_bytes([l[0], l[1]])), 10usize),
            None => return defect("the header length is cut off"),
        },
        Some(2 | 3) => match bytes.get(8..12) {
            Some(l) => (u32::from_le_bytes([l[0], l[1], l[2], l[3]]) as usize, 12),
            None => return defect("the header length is cut off"),
        },
        Some(v) => return defect(format!("format version {v}, expected 1, 2 or 3")),
        None => return defect("the format version is cut off"),
    };
    let Some(text) = bytes.get(start..start.saturating_add(length)) else {
        return defect(format!(
            "the header declares {length} bytes, only {} follow",
            bytes.len() - start.min(bytes.len())
        ));
    };
    let text = std::str::from_utf8(text).map_err(|_| Defect("the header is not text".into()))?;
    let h = header(text)?;
    let big_endian = match h.descr.as_str() {
        "<f8" => false,
        ">f8" => true,
        other => return defect(format!("data type '{other}', expected float64 ('<f8')")),
    };
    let data = &bytes[start + length..];
    // The shape is only believed if the data really holds that many values.
    let count = h
        .shape
        .iter()
        .try_fold(1u64, |a, &d| a.checked_mul(d))
        .and_then(|c| c.checked_mul(8).map(|_| c));
    let count = match count {
        Some(c) if c.checked_mul(8) == Some(data.len() as u64) => c as usize,
        _ => {
            return defect(format!(
                "shape {:?} does not match the {} bytes of data ({} float64 values)",
                h.shape,
                data.len(),
                data.len() / 8
            ))
        }
    };
    let shape = h
        .shape
        .iter()
        .map(|&d| usize::try_from(d))
        .collect::<Result<Vec<usize>, _>>()
        .map_err(|_| {
            Defect(format!(
                "shape {:?} does not fit in memory indices",
                h.shape
            ))
        })?;
    let value = |c: &[u8]| {
        let b = [c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]];
        if big_endian {
            f64::from_be_bytes(b)
        } else {
            f64::from_le_bytes(b)
        }
    };
    let stored: Vec<f64> = data.chunks_exact(8).map(value).collect();
    debug_assert_eq!(stored.len(), count);
    let values = if h.fortran_order && shape.len() > 1 {
        // Stored first index fastest: write each value to its C-order place.
        let mut strides = vec![1; shape.len()];
        for k in (0..shape.len() - 1).rev() {
            strides[k] = strides[k + 1] * shape[k + 1];
        }
        let mut c_order = vec![0.0; count];
        for (f, v) in stored.iter().enumerate() {
            let (mut rest, mut index) = (f, 0);
            for k in 0..shape.len() {
                index += (rest % shape[k]) * strides[k];
                rest /= shape[k];
            }
            c_order[index] = *v;
        }
        c_order
    } else {
        stored
    };
    Ok(Npy { shape, values })
}
