//! A reader of level-5 MAT files (MATLAB 5.0 and later, not the HDF5-based v7.3): the subset
//! that data files use, namely numeric arrays, cell arrays and structs, plain or in compressed
//! (zlib) elements, either byte order.
//!
//! Every length in the file is checked against the bytes that are really there before it is
//! used, so a truncated or forged file is an error ([`Defect`]) and never a panic or an
//! allocation larger than the file; decompression stops at [`MAX_DECOMPRESSED_BYTES`]. Arrays are
//! parsed lazily: a cell or struct is walked when asked, so memory stays proportional to what the
//! caller reads. Layout: "MAT-File Format", The MathWorks (the level-5 chapter).

use std::borrow::Cow;

/// The most bytes all compressed elements of one file may decompress to together (64 MiB): a
/// LASA file decompresses to about 0.4 MB, so this only stops decompression bombs.
pub const MAX_DECOMPRESSED_BYTES: usize = 64 * 1024 * 1024;

/// What is wrong with a file, in one line.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct Defect(pub(crate) String);

fn defect<T>(reason: impl Into<String>) -> Result<T, Defect> {
    Err(Defect(reason.into()))
}

// Data types of the level-5 format (the "miXXX" constants).
const MI_INT8: u32 = 1;
const MI_UINT8: u32 = 2;
const MI_INT16: u32 = 3;
const MI_UINT16: u32 = 4;
const MI_INT32: u32 = 5;
const MI_UINT32: u32 = 6;
const MI_SINGLE: u32 = 7;
const MI_DOUBLE: u32 = 9;
const MI_INT64: u32 = 12;
const MI_UINT64: u32 = 13;
const MI_MATRIX: u32 = 14;
const MI_COMPRESSED: u32 = 15;

/// The size in bytes of one value of a numeric data type, or `None` for other types.
fn numeric_size(data_type: u32) -> Option<usize> {
    match data_type {
        MI_INT8 | MI_UINT8 => Some(1),
        MI_INT16 | MI_UINT16 => Some(2),
        MI_INT32 | MI_UINT32 | MI_SINGLE => Some(4),
        MI_DOUBLE | MI_INT64 | MI_UINT64 => Some(8),
        _ => None,
    }
}

/// The class of an array (the "mxXXX_CLASS" constants), as far as this reader distinguishes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Class {
    /// mxCELL_CLASS.
    Cell,
    /// mxSTRUCT_CLASS.
    Struct,
    /// A numeric class (double, single, the integer classes).
    Numeric,
    /// An empty element (a zero-length miMATRIX, as MATLAB writes for `[]` inside a cell).
    Empty,
    /// Any other class (char, sparse, object, function handle, ...), by its number.
    Other(u8),
}

impl Class {
    fn from_code(code: u8) -> Self {
        match code {
            1 => Class::Cell,
            2 => Class::Struct,
            6..=15 => Class::Numeric,
            c => Class::Other(c),
        }
    }

    /// A noun for messages.
    pub(crate) fn describe(self) -> String {
        match self {
            Class::Cell => "a cell array".into(),
            Class::Struct => "a struct".into(),
            Class::Numeric => "a numeric array".into(),
            Class::Empty => "empty".into(),
            Class::Other(4) => "a char array".into(),
            Class::Other(5) => "a sparse array".into(),
            Class::Other(c) => format!("an array of class {c}"),
        }
    }
}

/// A cursor over a byte slice that reads the format's elements, checking every length.
#[derive(Clone, Copy)]
struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
    big_endian: bool,
}

/// One data element: its type and its data (padding excluded).
struct Element<'a> {
    data_type: u32,
    data: &'a [u8],
    /// Where the tag started, for messages.
    at: usize,
}

impl<'a> Reader<'a> {
    fn u32_at(&self, at: usize) -> Option<u32> {
        let b: [u8; 4] = self.bytes.get(at..at.checked_add(4)?)?.try_into().ok()?;
        Some(if self.big_endian {
            u32::from_be_bytes(b)
        } else {
            u32::from_le_bytes(b)
        })
    }

    fn is_done(&self) -> bool {
        self.pos >= self.bytes.len()
    }

    /// The next element (small or normal form); the cursor moves past its padding.
    fn element(&mut self, what: &str) -> Result<Element<'a>, Defect> {
        let at = self.pos;
        let remaining = self.bytes.len().saturating_sub(at);
        let Some(first) = self.u32_at(at) else {
            return defect(format!(
                "{what}: the element tag at byte {at} is cut off ({remaining} bytes left)"
            ));
        };
        if first >> 16 != 0 {
            // Small data element: size and type in one word, the data in the next four bytes.
            let size = (first >> 16) as usize;
            if size > 4 {
                return defect(format!(
                    "{what}: the small element at byte {at} declares {size} bytes (at most 4)"
                ));
            }
            if remaining < 8 {
                return defect(format!(
                    "{what}: the small element at byte {at} is cut off ({remaining} bytes left)"
                ));
            }
            self.pos = at + 8;
            return Ok(Element {
                data_type: first & 0xffff,
                data: &self.bytes[at + 4..at + 4 + size],
                at,
            });
        }
        let Some(size) = self.u32_at(at + 4) else {
            return defect(format!(
                "{what}: the element tag at byte {at} is cut off ({remaining} bytes left)"
            ));
        };
        let size = size as usize;
        let start = at + 8;
        let available = self.bytes.len() - start;
        if size > available {
            return defect(format!(
                "{what}: the element at byte {at} declares {size} bytes, only {available} follow"
            ));
        }
        let end = start + size;
        // Compressed elements are not padded; every other element is padded to 8 bytes.
        self.pos = if first == MI_COMPRESSED {
            end
        } else {
            end.div_ceil(8).saturating_mul(8).min(self.bytes.len())
        };
        Ok(Element {
            data_type: first,
            data: &self.bytes[start..end],
            at,
        })
    }
}

/// A parsed file: the top-level variables' miMATRIX payloads (decompressed where needed).
pub(crate) struct MatFile<'a> {
    big_endian: bool,
    variables: Vec<(String, Cow<'a, [u8]>)>,
}

impl<'a> MatFile<'a> {
    /// Reads the header and the top-level elements.
    pub(crate) fn parse(bytes: &'a [u8]) -> Result<Self, Defect> {
        if bytes.len() < 128 {
            return defect(format!(
                "{} bytes, shorter than the 128-byte MAT header",
                bytes.len()
            ));
        }
        if bytes.starts_with(b"\x89HDF") || bytes.get(512..516) == Some(&b"\x89HDF"[..]) {
            return defect("an HDF5-based (v7.3) MAT file; only level-5 files are read");
        }
        let big_endian = match &bytes[126..128] {
            b"IM" => false,
            b"MI" => true,
            other => {
                return defect(format!(
                    "no MAT level-5 header (endian indicator {other:02x?} at byte 126, expected \"IM\" or \"MI\")"
                ))
            }
        };
        let version = if big_endian {
            u16::from_be_bytes([bytes[124], bytes[125]])
        } else {
            u16::from_le_bytes([bytes[124], bytes[125]])
        };
        if version != 0x0100 {
            return defect(format!(
                "MAT version {version:#06x} at byte 124, expected 0x0100 (level 5)"
            ));
        }
        let mut reader = Reader {
            bytes,
            pos: 128,
            big_endian,
        };
        let mut variables = Vec::new();
        let mut budget = MAX_DECOMPRESSED_BYTES;
        while !reader.is_done() {
            let index = variables.len();
            let what = format!("top-level element {index}");
            let element = reader.element(&what)?;
            let payload: Cow<'a, [u8]> = match element.data_type {
                MI_MATRIX => Cow::Borrowed(element.data),
                MI_COMPRESSED => {
                    let mut inflated =
                        miniz_oxide::inflate::decompress_to_vec_zlib_with_limit(element.data, budget)
                            .map_err(|e| {
                                let reason = match e.status {
                                    miniz_oxide::inflate::TINFLStatus::HasMoreOutput => format!(
                                        "decompresses to more than the limit of {MAX_DECOMPRESSED_BYTES} bytes"
                                    ),
                                    status => format!("is not valid zlib data ({status:?})"),
                                };
                                Defect(format!(
                                    "{what} (compressed, at byte {}) {reason}",
                                    element.at
                                ))
                            })?;
                    budget -= inflated.len();
                    let mut inner = Reader {
                        bytes: &inflated,
                        pos: 0,
                        big_endian,
                    };
                    let matrix = inner.element(&format!("{what} (decompressed)"))?;
                    if matrix.data_type != MI_MATRIX {
                        return defect(format!(
                            "{what} (decompressed) holds data type {}, expected a matrix (14)",
                            matrix.data_type
                        ));
                    }
                    // The matrix is the whole decompressed stream (up to padding): keep its data.
                    let end = 8 + matrix.data.len();
                    inflated.truncate(end);
                    inflated.drain(..8);
                    Cow::Owned(inflated)
                }
                other => {
                    return defect(format!(
                        "{what} at byte {} has data type {other}, expected a matrix (14) or compressed data (15)",
                        element.at
                    ))
                }
            };
            let name = Array::parse(&payload, big_endian, &what)?.name;
            variables.push((name, payload));
        }
        Ok(Self {
            big_endian,
            variables,
        })
    }

    /// The variables' names, in file order.
    pub(crate) fn names(&self) -> Vec<&str> {
        self.variables.iter().map(|(n, _)| n.as_str()).collect()
    }

    /// The variable called `name` (the first one, if several are).
    pub(crate) fn variable(&self, name: &str) -> Option<Result<Array<'_>, Defect>> {
        self.variables
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, payload)| Array::parse(payload, self.big_endian, &format!("`{name}`")))
    }
}

/// One array: its header, and its contents left unparsed until asked for.
#[derive(Clone)]
pub(crate) struct Array<'a> {
    /// The array's name (empty inside cells and structs).
    pub(crate) name: String,
    /// Its class.
    pub(crate) class: Class,
    /// Its dimensions.
    pub(crate) dims: Vec<usize>,
    /// The number of elements (the product of `dims`).
    pub(crate) count: usize,
    complex: bool,
    /// What follows the name.
    rest: Reader<'a>,
}

impl<'a> Array<'a> {
    /// Parses the header of a miMATRIX payload (array flags, dimensions, name).
    fn parse(payload: &'a [u8], big_endian: bool, what: &str) -> Result<Self, Defect> {
        let mut r = Reader {
            bytes: payload,
            pos: 0,
            big_endian,
        };
        if payload.is_empty() {
            return Ok(Self {
                name: String::new(),
                class: Class::Empty,
                dims: vec![0, 0],
                count: 0,
                complex: false,
                rest: r,
            });
        }
        let flags = r.element(&format!("{what}: array flags"))?;
        if flags.data_type != MI_UINT32 || flags.data.len() != 8 {
            return defect(format!(
                "{what}: the array flags are data type {} with {} bytes, expected uint32 (6) with 8",
                flags.data_type,
                flags.data.len()
            ));
        }
        let word = Reader {
            bytes: flags.data,
            pos: 0,
            big_endian,
        }
        .u32_at(0)
        .unwrap_or(0);
        let class = Class::from_code((word & 0xff) as u8);
        let complex = word & 0x0800 != 0;
        let dims_element = r.element(&format!("{what}: dimensions"))?;
        if dims_element.data_type != MI_INT32
            || dims_element.data.len() < 8
            || dims_element.data.len() % 4 != 0
        {
            return defect(format!(
                "{what}: the dimensions are data type {} with {} bytes, expected int32 with at least two values",
                dims_element.data_type,
                dims_element.data.len()
            ));
        }
        let dim_reader = Reader {
            bytes: dims_element.data,
            pos: 0,
            big_endian,
        };
        let mut dims = Vec::with_capacity(dims_element.data.len() / 4);
        let mut count: usize = 1;
        for i in 0..dims_element.data.len() / 4 {
            let d = dim_reader.u32_at(4 * i).unwrap_or(0) as i32;
            if d < 0 {
                return defect(format!("{what}: dimension {i} is negative ({d})"));
            }
            let d = d as usize;
            count = count
                .checked_mul(d)
                .ok_or_else(|| Defect(format!("{what}: the dimensions {dims:?} x {d} overflow")))?;
            dims.push(d);
        }
        let name_element = r.element(&format!("{what}: name"))?;
        if name_element.data_type != MI_INT8 && name_element.data_type != MI_UINT8 {
            return defect(format!(
                "{what}: the name is data type {}, expected int8 (1)",
                name_element.data_type
            ));
        }
        let name = String::from_utf8_lossy(name_element.data)
            .trim_end_matches('\0')
            .to_string();
        Ok(Self {
            name,
            class,
            dims,
            count,
            complex,
            rest: r,
        })
    }

    /// The real values of a numeric array, converted to f64, in column-major order.
    pub(crate) fn numbers(&self, what: &str) -> Result<Vec<f64>, Defect> {
        if self.class != Class::Numeric {
            return defect(format!(
                "{what} is {}, expected a numeric array",
                self.class.describe()
            ));
        }
        if self.complex {
            return defect(format!("{what} is complex, expected real numbers"));
        }
        let mut r = self.rest;
        let real = r.element(&format!("{what}: real part"))?;
        let Some(size) = numeric_size(real.data_type) else {
            return defect(format!(
                "{what}: the data is of type {}, not a numeric type",
                real.data_type
            ));
        };
        if real.data.len() != self.count.saturating_mul(size) {
            return defect(format!(
                "{what}: {} bytes of data for {} values of {size} bytes (dimensions {:?})",
                real.data.len(),
                self.count,
                self.dims
            ));
        }
        let big = r.big_endian;
        let values = real.data.chunks_exact(size).map(|c| {
            // `c` has exactly `size` bytes; copy it into a fixed array in native order.
            let mut b = [0u8; 8];
            b[..size].copy_from_slice(c);
            if big {
                b[..size].reverse();
            }
            match real.data_type {
                MI_INT8 => f64::from(b[0] as i8),
                MI_UINT8 => f64::from(b[0]),
                MI_INT16 => f64::from(i16::from_le_bytes([b[0], b[1]])),
                MI_UINT16 => f64::from(u16::from_le_bytes([b[0], b[1]])),
                MI_INT32 => f64::from(i32::from_le_bytes([b[0], b[1], b[2], b[3]])),
                MI_UINT32 => f64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
                MI_SINGLE => f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
                MI_INT64 => i64::from_le_bytes(b) as f64,
                MI_UINT64 => u64::from_le_bytes(b) as f64,
                _ => f64::from_le_bytes(b),
            }
        });
        Ok(values.collect())
    }

    /// The next nested array of a cell or struct body.
    fn nested(r: &mut Reader<'a>, what: &str) -> Result<Array<'a>, Defect> {
        let element = r.element(what)?;
        if element.data_type != MI_MATRIX {
            return defect(format!(
                "{what} at byte {} has data type {}, expected a matrix (14)",
                element.at, element.data_type
            ));
        }
        Array::parse(element.data, r.big_endian, what)
    }

    /// The cells of a cell array, in column-major order (parsed one at a time).
    pub(crate) fn cells(
        &self,
        what: &str,
    ) -> Result<impl Iterator<Item = Result<Array<'a>, Defect>> + 'a, Defect> {
        if self.class != Class::Cell {
            return defect(format!(
                "{what} is {}, expected a cell array",
                self.class.describe()
            ));
        }
        // Every cell takes at least an 8-byte tag: a count the bytes cannot hold is corrupt.
        let available = self.rest.bytes.len() - self.rest.pos.min(self.rest.bytes.len());
        if self.count > available / 8 {
            return defect(format!(
                "{what} declares {} cells in {available} bytes",
                self.count
            ));
        }
        let mut r = self.rest;
        let what = what.to_string();
        Ok((0..self.count).map(move |k| Array::nested(&mut r, &format!("{what}, cell {k}"))))
    }

    /// Field `name` of element `index` of a struct array; `Ok(None)` if the struct has no such
    /// field.
    pub(crate) fn field(
        &self,
        index: usize,
        name: &str,
        what: &str,
    ) -> Result<Option<Array<'a>>, Defect> {
        if self.class != Class::Struct {
            return defect(format!(
                "{what} is {}, expected a struct",
                self.class.describe()
            ));
        }
        if index >= self.count {
            return defect(format!(
                "{what} has {} elements, element {index} was asked for",
                self.count
            ));
        }
        let mut r = self.rest;
        let length = r.element(&format!("{what}: field-name length"))?;
        let length = match (length.data_type, length.data.len()) {
            (MI_INT32, 4) => Reader {
                bytes: length.data,
                pos: 0,
                big_endian: r.big_endian,
            }
            .u32_at(0)
            .unwrap_or(0) as usize,
            (t, n) => {
                return defect(format!(
                "{what}: the field-name length is data type {t} with {n} bytes, expected one int32"
            ))
            }
        };
        let names = r.element(&format!("{what}: field names"))?;
        if length == 0 || names.data.len() % length != 0 {
            return defect(format!(
                "{what}: {} bytes of field names do not split into names of {length} bytes",
                names.data.len()
            ));
        }
        let fields: Vec<String> = names
            .data
            .chunks_exact(length)
            .map(|c| {
                let end = c.iter().position(|&b| b == 0).unwrap_or(c.len());
                String::from_utf8_lossy(&c[..end]).into_owned()
            })
            .collect();
        let Some(position) = fields.iter().position(|f| f == name) else {
            return Ok(None);
        };
        // Elements in column-major order, each with every field in order.
        let target = index
            .checked_mul(fields.len())
            .and_then(|i| i.checked_add(position))
            .ok_or_else(|| Defect(format!("{what}: field index overflows")))?;
        for skipped in 0..target {
            Array::nested(&mut r, &format!("{what}, value {skipped}"))?;
        }
        Array::nested(&mut r, &format!("{what}.{name}")).map(Some)
    }
}
