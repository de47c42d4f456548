//! Readers for the FlyWire v783 tables: the Codex CSV(.gz) files and the Zenodo Feather file.
//!
//! Every reader checks what it reads and reports the first problem as an [`InputError`] that
//! names the file, the 1-based data row and the column. Gzip is detected by its magic bytes, so
//! a plain `.csv` works too.
//!
//! | file | columns read (others are ignored) |
//! | --- | --- |
//! | `classification.csv.gz` | `root_id`, `flow`, `super_class`; `class`, `side` if present |
//! | `neurons.csv.gz` | `root_id`, `nt_type` |
//! | `connections*.csv.gz` | `pre_root_id`, `post_root_id`, `syn_count` |
//! | `proofread_connections_783.feather` | `pre_pt_root_id`, `post_pt_root_id`, `syn_count` |

use crate::error::InputError;
use arrow_array::{Array, ArrayRef, PrimitiveArray};
use arrow_array::types::*;
use arrow_schema::DataType;
use std::collections::HashMap;
use std::fs::File;
use std::hash::{BuildHasherDefault, Hasher};
use std::io::{BufRead, BufReader};
use std::path::Path;

/// Neuron flow class (FlyWire `flow` column, paper Section 3.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Flow {
    /// Receives external sensory input (`V_a`).
    Afferent,
    /// Mediates signals within the network (`V_i`).
    Intrinsic,
    /// Produces motor output (`V_e`).
    Efferent,
    /// Empty `flow` in the input (resolved by the build's `unlabelled_flow` setting).
    Unlabelled,
}

impl Flow {
    /// All values, in table order.
    pub const ALL: [Flow; 4] = [Flow::Afferent, Flow::Intrinsic, Flow::Efferent, Flow::Unlabelled];

    /// Parses a `flow` cell; `None` for a value that is not a FlyWire flow.
    pub fn parse(s: &str) -> Option<Flow> {
        match s.trim().to_ascii_lowercase().as_str() {
            "afferent" => Some(Flow::Afferent),
            "intrinsic" => Some(Flow::Intrinsic),
            "efferent" => Some(Flow::Efferent),
            "" | "nan" | "none" | "null" => Some(Flow::Unlabelled),
            _ => None,
        }
    }

    /// Reads a label of the node table back ([`Flow::as_str`]; an empty cell is unlabelled).
    pub fn from_label(s: &str) -> Option<Flow> {
        match s.trim().to_ascii_lowercase().as_str() {
            "unlabelled" | "" => Some(Flow::Unlabelled),
            other => Flow::ALL[..3].iter().copied().find(|f| f.as_str() == other),
        }
    }

    /// The label written to the node table.
    pub fn as_str(self) -> &'static str {
        match self {
            Flow::Afferent => "afferent",
            Flow::Intrinsic => "intrinsic",
            Flow::Efferent => "efferent",
            Flow::Unlabelled => "unlabelled",
        }
    }
}

/// One row of `classification.csv.gz`.
#[derive(Debug, Clone, PartialEq)]
pub struct ClassificationRow {
    /// FlyWire root id.
    pub root_id: i64,
    /// Flow class.
    pub flow: Flow,
    /// `super_class` (empty string when missing).
    pub super_class: String,
    /// `class` (empty when the column or the value is missing).
    pub class: String,
    /// `side` (empty when the column or the value is missing).
    pub side: String,
}

/// One row of `neurons.csv.gz`: the neuron's predicted transmitter.
#[derive(Debug, Clone, PartialEq)]
pub struct NeuronRow {
    /// FlyWire root id.
    pub root_id: i64,
    /// `nt_type` as written (e.g. `ACH`, `GABA`, empty).
    pub nt_type: String,
}

/// A fast multiplicative hasher for `i64` root ids (the std SipHash is 3x slower here).
#[derive(Default, Clone, Copy)]
pub struct IdHasher(u64);

impl Hasher for IdHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0.rotate_left(5) ^ b as u64).wrapping_mul(0x51_7C_C1_B7_27_22_0A_95);
        }
    }
    fn write_i64(&mut self, i: i64) {
        let x = (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        self.0 = x ^ (x >> 29);
    }
    fn write_u64(&mut self, i: u64) {
        self.write_i64(i as i64)
    }
}

/// `HashMap` with [`IdHasher`].
pub type IdMap<K, V> = HashMap<K, V, BuildHasherDefault<IdHasher>>;

/// Root id -> node index.
#[derive(Debug, Clone, Default)]
pub struct RootIndex {
    map: IdMap<i64, u32>,
}

impl RootIndex {
    /// Index of each root id by its position in `ids` (which must be distinct).
    pub fn new(ids: &[i64]) -> RootIndex {
        let mut map = IdMap::with_capacity_and_hasher(ids.len(), Default::default());
        for (i, &id) in ids.iter().enumerate() {
            map.insert(id, i as u32);
        }
        RootIndex { map }
    }
    /// Node index of `id`, if known.
    #[inline]
    pub fn get(&self, id: i64) -> Option<u32> {
        self.map.get(&id).copied()
    }
    /// Number of neurons.
    pub fn len(&self) -> usize {
        self.map.len()
    }
    /// No neurons.
    pub fn is_empty(&self) -> bool {
        self.map.is_empty()
    }
}

/// Connection rows as read, before aggregation: one `(key, syn_count)` per input row, where
/// `key = post_index << 32 | pre_index` (so sorting by key gives CSR order of `W`).
#[derive(Debug, Clone, Default)]
pub struct ConnectionRows {
    /// `(post << 32 | pre, syn_count)` per kept row.
    pub rows: Vec<(u64, u32)>,
    /// Rows read from the file.
    pub rows_read: u64,
    /// Rows with `syn_count == 0` (ignored).
    pub rows_zero: u64,
    /// Rows with `pre == post` (autapses; dropped, the graph has no self-loops).
    pub self_loop_rows: u64,
    /// Synapses in those autapse rows.
    pub self_loop_synapses: u64,
}

impl ConnectionRows {
    #[inline]
    fn push(&mut self, pre: u32, post: u32, count: u32) {
        self.rows_read += 1;
        if count == 0 {
            self.rows_zero += 1;
        } else if pre == post {
            self.self_loop_rows += 1;
            self.self_loop_synapses += count as u64;
        } else {
            self.rows.push((((post as u64) << 32) | pre as u64, count));
        }
    }
}

// ---------------------------------------------------------------------------------------------
// CSV

/// Opens a CSV or gzip-compressed CSV file; an empty file (or empty after decompression) is an
/// error.
fn open_text(path: &Path) -> Result<Box<dyn BufRead>, InputError> {
    let io = |e: std::io::Error| InputError::at(path, None, None, format!("cannot read: {e}"));
    let f = File::open(path).map_err(io)?;
    let mut r = BufReader::with_capacity(1 << 20, f);
    let head = r.fill_buf().map_err(io)?;
    if head.is_empty() {
        return Err(InputError::at(path, None, None, "empty file"));
    }
    let mut out: Box<dyn BufRead> = if head.len() >= 2 && head[0] == 0x1f && head[1] == 0x8b {
        Box::new(BufReader::with_capacity(1 << 20, flate2::bufread::MultiGzDecoder::new(r)))
    } else {
        Box::new(r)
    };
    if out.fill_buf().map_err(io)?.is_empty() {
        return Err(InputError::at(path, None, None, "empty file (no header)"));
    }
    Ok(out)
}

/// A CSV table with its header resolved to column positions.
struct CsvTable<'p> {
    path: &'p Path,
    reader: csv::Reader<Box<dyn BufRead>>,
    header: Vec<String>,
}

impl<'p> CsvTable<'p> {
    fn open(path: &'p Path) -> Result<CsvTable<'p>, InputError> {
        let text = open_text(path)?;
        let mut reader = csv::ReaderBuilder::new().has_headers(true).buffer_capacity(1 << 20).from_reader(text);
        let header = reader
            .byte_headers()
            .map_err(|e| InputError::at(path, None, None, format!("cannot parse header: {e}")))?
            .iter()
            .map(|h| String::from_utf8_lossy(h).trim().trim_start_matches('\u{feff}').to_string())
            .collect::<Vec<_>>();
        Ok(CsvTable { path, reader, header })
    }

    fn column(&self, name: &str) -> Result<usize, InputError> {
        self.header.iter().position(|h| h == name).ok_or_else(|| {
            InputError::at(self.path, None, Some(name), format!("missing column (header is: {})", self.header.join(",")))
        })
    }

    fn optional(&self, name: &str) -> Option<usize> {
        self.header.iter().position(|h| h == name)
    }

    /// Calls `f(row, record)` for every data row (row is 1-based); an empty table is an error.
    fn for_each(
        mut self,
        mut f: impl FnMut(u64, &csv::ByteRecord) -> Result<(), InputError>,
    ) -> Result<(), InputError> {
        let mut rec = csv::ByteRecord::new();
        let mut row = 0u64;
        loop {
            match self.reader.read_byte_record(&mut rec) {
                Ok(true) => {
                    row += 1;
                    if rec.len() != self.header.len() {
                        return Err(InputError::at(
                            self.path,
                            Some(row),
                            None,
                            format!("has {} fields, the header has {}", rec.len(), self.header.len()),
                        ));
                    }
                    f(row, &rec)?
                }
                Ok(false) => break,
                Err(e) => return Err(InputError::at(self.path, Some(row + 1), None, format!("cannot parse: {e}"))),
            }
        }
        if row == 0 {
            return Err(InputError::at(self.path, None, None, "the table has a header but no rows"));
        }
        Ok(())
    }
}

/// Parses a decimal integer cell.
#[inline]
fn parse_int(b: &[u8]) -> Option<i64> {
    let b = b.trim_ascii();
    let (neg, digits) = match b.first() {
        Some(b'-') => (true, &b[1..]),
        Some(b'+') => (false, &b[1..]),
        _ => (false, b),
    };
    if digits.is_empty() || digits.len() > 19 {
        return None;
    }
    let mut v: i64 = 0;
    for &c in digits {
        if !c.is_ascii_digit() {
            return None;
        }
        v = v.checked_mul(10)?.checked_add((c - b'0') as i64)?;
    }
    Some(if neg { -v } else { v })
}

fn int_cell(path: &Path, row: u64, col: &str, b: &[u8]) -> Result<i64, InputError> {
    parse_int(b).ok_or_else(|| {
        InputError::at(path, Some(row), Some(col), format!("expected an integer, found {:?}", String::from_utf8_lossy(b)))
    })
}

fn str_cell(path: &Path, row: u64, col: &str, b: &[u8]) -> Result<String, InputError> {
    std::str::from_utf8(b)
        .map(|s| s.trim().to_string())
        .map_err(|_| InputError::at(path, Some(row), Some(col), "not valid UTF-8"))
}

/// Checks that a count is non-negative and fits `u32`.
#[inline]
fn count_value(path: &Path, row: u64, col: &str, v: i64) -> Result<u32, InputError> {
    if v < 0 {
        return Err(InputError::at(path, Some(row), Some(col), format!("negative synapse count {v}")));
    }
    u32::try_from(v).map_err(|_| InputError::at(path, Some(row), Some(col), format!("synapse count {v} is too large")))
}

/// Rejects a root id seen before, naming both rows.
fn check_unique(path: &Path, seen: &mut IdMap<i64, u64>, id: i64, row: u64) -> Result<(), InputError> {
    if let Some(first) = seen.insert(id, row) {
        return Err(InputError::at(
            path,
            Some(row),
            Some("root_id"),
            format!("duplicate neuron id {id} (first at row {first})"),
        ));
    }
    Ok(())
}

/// Reads `classification.csv.gz`; duplicate root ids and unknown `flow` values are errors.
pub fn read_classification(path: &Path) -> Result<Vec<ClassificationRow>, InputError> {
    let t = CsvTable::open(path)?;
    let (c_id, c_flow, c_sc) = (t.column("root_id")?, t.column("flow")?, t.column("super_class")?);
    let (c_class, c_side) = (t.optional("class"), t.optional("side"));
    let mut out = Vec::new();
    let mut seen = IdMap::default();
    t.for_each(|row, r| {
        let root_id = int_cell(path, row, "root_id", &r[c_id])?;
        check_unique(path, &mut seen, root_id, row)?;
        let flow_s = str_cell(path, row, "flow", &r[c_flow])?;
        let flow = Flow::parse(&flow_s).ok_or_else(|| {
            InputError::at(path, Some(row), Some("flow"), format!("unknown flow {flow_s:?} (expected afferent, intrinsic, efferent or empty)"))
        })?;
        let super_class = str_cell(path, row, "super_class", &r[c_sc])?;
        let class = match c_class {
            Some(c) => str_cell(path, row, "class", &r[c])?,
            None => String::new(),
        };
        let side = match c_side {
            Some(c) => str_cell(path, row, "side", &r[c])?,
            None => String::new(),
        };
        out.push(ClassificationRow { root_id, flow, super_class, class, side });
        Ok(())
    })?;
    Ok(out)
}

/// Reads `neurons.csv.gz` (root id and `nt_type`); duplicate root ids are errors.
pub fn read_neurons(path: &Path) -> Result<Vec<NeuronRow>, InputError> {
    let t = CsvTable::open(path)?;
    let (c_id, c_nt) = (t.column("root_id")?, t.column("nt_type")?);
    let mut out = Vec::new();
    let mut seen = IdMap::default();
    t.for_each(|row, r| {
        let root_id = int_cell(path, row, "root_id", &r[c_id])?;
        check_unique(path, &mut seen, root_id, row)?;
        out.push(NeuronRow { root_id, nt_type: str_cell(path, row, "nt_type", &r[c_nt])? });
        Ok(())
    })?;
    Ok(out)
}

fn lookup(path: &Path, index: &RootIndex, row: u64, col: &str, id: i64) -> Result<u32, InputError> {
    index.get(id).ok_or_else(|| {
        InputError::at(path, Some(row), Some(col), format!("edge to unknown neuron {id} (not in the classification table)"))
    })
}

/// Reads a Codex connections table (`pre_root_id,post_root_id,neuropil,syn_count,nt_type`).
pub fn read_connections_csv(path: &Path, index: &RootIndex) -> Result<ConnectionRows, InputError> {
    let t = CsvTable::open(path)?;
    let (c_pre, c_post, c_n) = (t.column("pre_root_id")?, t.column("post_root_id")?, t.column("syn_count")?);
    let mut out = ConnectionRows::default();
    t.for_each(|row, r| {
        let pre = lookup(path, index, row, "pre_root_id", int_cell(path, row, "pre_root_id", &r[c_pre])?)?;
        let post = lookup(path, index, row, "post_root_id", int_cell(path, row, "post_root_id", &r[c_post])?)?;
        let n = count_value(path, row, "syn_count", int_cell(path, row, "syn_count", &r[c_n])?)?;
        out.push(pre, post, n);
        Ok(())
    })?;
    Ok(out)
}

// ---------------------------------------------------------------------------------------------
// Feather (Arrow IPC file)

/// Column names of the Zenodo Feather file that the build reads.
pub const FEATHER_PRE: &str = "pre_pt_root_id";
/// See [`FEATHER_PRE`].
pub const FEATHER_POST: &str = "post_pt_root_id";
/// See [`FEATHER_PRE`].
pub const FEATHER_COUNT: &str = "syn_count";

fn is_integer(t: &DataType) -> bool {
    matches!(
        t,
        DataType::Int8 | DataType::Int16 | DataType::Int32 | DataType::Int64
            | DataType::UInt8 | DataType::UInt16 | DataType::UInt32 | DataType::UInt64
    )
}

/// Copies an integer Arrow array into `out` as `i64`; a null is an error at its row.
fn ints_into(path: &Path, col: &str, first_row: u64, a: &ArrayRef, out: &mut Vec<i64>) -> Result<(), InputError> {
    if a.null_count() > 0 {
        let i = (0..a.len()).find(|&i| a.is_null(i)).unwrap_or(0);
        return Err(InputError::at(path, Some(first_row + i as u64), Some(col), "null value"));
    }
    out.clear();
    fn ext<T: ArrowPrimitiveType>(a: &ArrayRef, out: &mut Vec<i64>, f: impl Fn(T::Native) -> Option<i64>) -> Option<usize> {
        let p = a.as_any().downcast_ref::<PrimitiveArray<T>>()?;
        for (i, &v) in p.values().iter().enumerate() {
            match f(v) {
                Some(x) => out.push(x),
                None => return Some(i),
            }
        }
        None
    }
    let bad = match a.data_type() {
        DataType::Int64 => ext::<Int64Type>(a, out, Some),
        DataType::Int32 => ext::<Int32Type>(a, out, |v| Some(v as i64)),
        DataType::Int16 => ext::<Int16Type>(a, out, |v| Some(v as i64)),
        DataType::Int8 => ext::<Int8Type>(a, out, |v| Some(v as i64)),
        DataType::UInt64 => ext::<UInt64Type>(a, out, |v| i64::try_from(v).ok()),
        DataType::UInt32 => ext::<UInt32Type>(a, out, |v| Some(v as i64)),
        DataType::UInt16 => ext::<UInt16Type>(a, out, |v| Some(v as i64)),
        DataType::UInt8 => ext::<UInt8Type>(a, out, |v| Some(v as i64)),
        t => return Err(InputError::at(path, None, Some(col), format!("wrong type {t}, expected an integer type"))),
    };
    if let Some(i) = bad {
        return Err(InputError::at(path, Some(first_row + i as u64), Some(col), "value does not fit in int64"));
    }
    Ok(())
}

/// Reads the Zenodo `proofread_connections_783.feather` (Arrow IPC file, uncompressed, LZ4 or
/// ZSTD), projecting only the three columns the build needs.
pub fn read_connections_feather(path: &Path, index: &RootIndex) -> Result<ConnectionRows, InputError> {
    let meta = std::fs::metadata(path).map_err(|e| InputError::at(path, None, None, format!("cannot read: {e}")))?;
    if meta.len() == 0 {
        return Err(InputError::at(path, None, None, "empty file"));
    }
    let open = |proj: Option<Vec<usize>>| -> Result<_, InputError> {
        let f = File::open(path).map_err(|e| InputError::at(path, None, None, format!("cannot read: {e}")))?;
        arrow_ipc::reader::FileReader::try_new_buffered(f, proj)
            .map_err(|e| InputError::at(path, None, None, format!("not a readable Feather v2 / Arrow IPC file: {e}")))
    };
    let schema = open(None)?.schema();
    let names: Vec<String> = schema.fields().iter().map(|f| f.name().clone()).collect();
    let mut proj = Vec::new();
    for col in [FEATHER_PRE, FEATHER_POST, FEATHER_COUNT] {
        let i = names.iter().position(|n| n == col).ok_or_else(|| {
            InputError::at(path, None, Some(col), format!("missing column (schema has: {})", names.join(",")))
        })?;
        let t = schema.field(i).data_type();
        if !is_integer(t) {
            return Err(InputError::at(path, None, Some(col), format!("wrong type {t}, expected an integer type")));
        }
        proj.push(i);
    }
    let reader = open(Some(proj))?;
    let mut out = ConnectionRows::default();
    let (mut pre, mut post, mut cnt) = (Vec::new(), Vec::new(), Vec::new());
    let mut first = 1u64;
    for batch in reader {
        let b = batch.map_err(|e| InputError::at(path, Some(first), None, format!("cannot decode record batch: {e}")))?;
        ints_into(path, FEATHER_PRE, first, b.column(0), &mut pre)?;
        ints_into(path, FEATHER_POST, first, b.column(1), &mut post)?;
        ints_into(path, FEATHER_COUNT, first, b.column(2), &mut cnt)?;
        out.rows.reserve(b.num_rows());
        for i in 0..b.num_rows() {
            let row = first + i as u64;
            let p = lookup(path, index, row, FEATHER_PRE, pre[i])?;
            let q = lookup(path, index, row, FEATHER_POST, post[i])?;
            let n = count_value(path, row, FEATHER_COUNT, cnt[i])?;
            out.push(p, q, n);
        }
        first += b.num_rows() as u64;
    }
    if out.rows_read == 0 {
        return Err(InputError::at(path, None, None, "the table has a schema but no rows"));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integers() {
        assert_eq!(parse_int(b"720575940626838909"), Some(720575940626838909));
        assert_eq!(parse_int(b" -3 "), Some(-3));
        assert_eq!(parse_int(b"3.0"), None);
        assert_eq!(parse_int(b""), None);
        assert_eq!(parse_int(b"99999999999999999999"), None);
    }

    #[test]
    fn flows() {
        assert_eq!(Flow::parse("afferent"), Some(Flow::Afferent));
        assert_eq!(Flow::parse(""), Some(Flow::Unlabelled));
        assert_eq!(Flow::parse("sideways"), None);
        // The node table's labels read back (the figures read them).
        for f in Flow::ALL {
            assert_eq!(Flow::from_label(f.as_str()), Some(f));
        }
        assert_eq!((Flow::from_label(""), Flow::from_label("nan")), (Some(Flow::Unlabelled), None));
    }
}
