//! A streaming HDF5 writer: the whole file is laid out from the datasets' shapes and
//! element types before a byte is written, then written front to back into a plain
//! [`Write`] (no `Seek`): the metadata first, then each dataset's values, which a caller's
//! producer fills a bounded chunk at a time. Writing a file of N values holds
//! O([`CHUNK_BYTES`]) besides the metadata, whatever N.
//!
//! What it writes, from the HDF5 File Format Specification (version 3.0; section names
//! as there, message types in brackets):
//!
//! - Superblock version 2: 8-byte offsets and lengths, base address 0, no superblock
//!   extension, the end-of-file address, the root group's object header address, a
//!   checksum.
//! - One "Version 2 Data Object Header" (`OHDR`) per group and dataset, each a single
//!   chunk (no continuation), no times stored, closed by a checksum.
//! - Groups: Link Info \[0x0002\] (no fractal heap, no name index), Group Info \[0x000A\]
//!   (defaults), one Link \[0x0006\] per member (hard links, ASCII names), so members are
//!   stored compactly in the header and the file needs no B-tree, heap or symbol table.
//! - Datasets: Dataspace \[0x0001\] version 2 (simple, no maximum dimensions; scalar for
//!   rank 0), Datatype \[0x0003\] version 1 (little-endian unsigned fixed-point of 1, 4
//!   or 8 bytes, IEEE 754 binary64), Fill Value \[0x0005\] version 3 (late allocation,
//!   written if set, none set: libhdf5's defaults), Data Layout \[0x0008\] version 3,
//!   contiguous.
//! - Attributes \[0x000C\] version 2 in the object's header (compact, no Attribute Info
//!   message): f64 and u64 scalars, and ASCII strings as a scalar fixed-length string
//!   type, null-padded to exactly the value's length (as h5py reads `bytes`).
//!
//! Checksums are Bob Jenkins' lookup3 `hashlittle` with initial value 0, over every byte
//! of the structure before the checksum, as the specification requires for version 2
//! superblocks and object headers.
//!
//! Why this variant: superblock version 0 would need a symbol table per group, each a
//! version 1 B-tree with a symbol table node and a local heap of names; with version 2
//! headers a group is one header listing its links, so every structure here is a flat
//! list of messages whose sizes follow from names, shapes and types alone. That is what
//! lets the layout be fixed before the data is produced. Version 2 superblocks and
//! headers are read by libhdf5 since 1.8 (so by h5py) and by `hdf5_pure`.
//!
//! File order: superblock, the groups' headers (root first), the datasets' headers, then
//! the datasets' values in the order they were declared, without gaps. A dataset with no
//! values has no storage (undefined address), as libhdf5 leaves an unwritten one.

use std::io::{self, Write};

/// Bytes of values the producer fills per call (at least one row).
pub(crate) const CHUNK_BYTES: usize = 64 * 1024;

/// The address of nothing: all bits set (specification, "Undefined Address").
const UNDEFINED: u64 = u64::MAX;

const SIGNATURE: [u8; 8] = *b"\x89HDF\r\n\x1a\n";

/// Superblock version 2 with 8-byte offsets: signature, 4 bytes of version and sizes,
/// four addresses, checksum.
const SUPERBLOCK_LEN: usize = 8 + 4 + 4 * 8 + 4;

/// Header message types used here.
const DATASPACE: u8 = 0x01;
const LINK_INFO: u8 = 0x02;
const DATATYPE: u8 = 0x03;
const FILL_VALUE: u8 = 0x05;
const LINK: u8 = 0x06;
const DATA_LAYOUT: u8 = 0x08;
const GROUP_INFO: u8 = 0x0A;
const ATTRIBUTE: u8 = 0x0C;

/// Longest name of a link or attribute: a Link message's name length is one byte here.
const NAME_MAX: usize = 255;

/// Most dimensions of a dataspace (libhdf5's `H5S_MAX_RANK`).
const RANK_MAX: usize = 32;

/// Header message flag: the message never changes (libhdf5 marks datatype and fill value
/// messages so).
const CONSTANT: u8 = 0x01;

/// Element type of a dataset, stored little-endian.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Element {
    U8,
    U32,
    U64,
    F64,
}

impl Element {
    fn size(self) -> usize {
        match self {
            Element::U8 => 1,
            Element::U32 => 4,
            Element::U64 | Element::F64 => 8,
        }
    }

    /// The Datatype message's body.
    fn datatype(self) -> Vec<u8> {
        match self {
            Element::U8 | Element::U32 | Element::U64 => unsigned_type(self.size()),
            Element::F64 => f64_type(),
        }
    }
}

/// A scalar attribute's value.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Attr {
    F64(f64),
    U64(u64),
    /// ASCII text, stored as a fixed-length string of its length.
    Ascii(String),
}

/// Values for the producer to fill: whole rows of one dataset, in its element type.
#[derive(Debug)]
pub(crate) enum Chunk<'a> {
    U8(&'a mut [u8]),
    U32(&'a mut [u32]),
    U64(&'a mut [u64]),
    F64(&'a mut [f64]),
}

impl Chunk<'_> {
    /// Number of values (rows × values per row).
    #[cfg(test)]
    fn len(&self) -> usize {
        match self {
            Chunk::U8(v) => v.len(),
            Chunk::U32(v) => v.len(),
            Chunk::U64(v) => v.len(),
            Chunk::F64(v) => v.len(),
        }
    }
}

/// A group of a [`FileSpec`]; [`ROOT`] is the root group.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Group(usize);

pub(crate) const ROOT: Group = Group(0);

#[derive(Debug)]
struct GroupSpec {
    name: String,
    parent: usize,
    attrs: Vec<(String, Attr)>,
}

#[derive(Debug)]
struct DatasetSpec {
    name: String,
    parent: usize,
    element: Element,
    shape: Vec<u64>,
    attrs: Vec<(String, Attr)>,
}

/// What a file holds: groups, datasets (shape and type, no values) and attributes.
/// Mistakes (a name used twice, a name HDF5 cannot hold) are reported by
/// [`Self::layout`].
#[derive(Debug)]
pub(crate) struct FileSpec {
    groups: Vec<GroupSpec>,
    datasets: Vec<DatasetSpec>,
}

impl FileSpec {
    /// A file with an empty root group.
    pub(crate) fn new() -> Self {
        Self { groups: vec![GroupSpec { name: String::new(), parent: 0, attrs: Vec::new() }], datasets: Vec::new() }
    }

    /// A new group `name` in `parent`.
    pub(crate) fn group(&mut self, parent: Group, name: &str) -> Group {
        self.groups.push(GroupSpec { name: name.into(), parent: parent.0, attrs: Vec::new() });
        Group(self.groups.len() - 1)
    }

    /// A new dataset `name` in `parent` of `shape` (row-major; `[]` is a scalar); returns
    /// its number, counted from 0 in the order of declaration, by which the producer of
    /// [`Layout::write`] is asked for its values.
    pub(crate) fn dataset(&mut self, parent: Group, name: &str, element: Element, shape: &[u64]) -> usize {
        let attrs = Vec::new();
        self.datasets.push(DatasetSpec { name: name.into(), parent: parent.0, element, shape: shape.to_vec(), attrs });
        self.datasets.len() - 1
    }

    pub(crate) fn group_attr(&mut self, group: Group, name: &str, value: Attr) {
        self.groups[group.0].attrs.push((name.into(), value));
    }

    /// An attribute of dataset number `dataset`.
    pub(crate) fn dataset_attr(&mut self, dataset: usize, name: &str, value: Attr) {
        self.datasets[dataset].attrs.push((name.into(), value));
    }

    /// Checks the names and sizes and lays the file out: every header's bytes and every
    /// dataset's address. Errors are `InvalidInput`.
    pub(crate) fn layout(&self) -> io::Result<Layout> {
        self.check()?;
        let streams = self.datasets.iter().map(Stream::of).collect::<io::Result<Vec<_>>>()?;
        // Header sizes do not depend on the addresses in them: lay out with zeros, then
        // again with the addresses the sizes give.
        let zeros = vec![0; self.groups.len() + self.datasets.len()];
        let unplaced: Vec<(u64, u64)> = streams.iter().map(|s| (0, s.bytes)).collect();
        let sizes: Vec<u64> = self.headers(&zeros, &unplaced)?.iter().map(|h| h.len() as u64).collect();
        let mut headers_at = Vec::with_capacity(sizes.len());
        let mut end = SUPERBLOCK_LEN as u64;
        for size in sizes {
            headers_at.push(end);
            end += size;
        }
        let mut data = Vec::with_capacity(streams.len());
        for s in &streams {
            data.push((if s.bytes == 0 { UNDEFINED } else { end }, s.bytes));
            end += s.bytes;
        }
        let mut metadata = superblock(end, headers_at[0]);
        for header in self.headers(&headers_at, &data)? {
            metadata.extend_from_slice(&header);
        }
        Ok(Layout { metadata, streams })
    }

    /// Every name is printable ASCII of at most [`NAME_MAX`] bytes and unique among its
    /// group's members or its object's attributes; ranks are at most [`RANK_MAX`].
    fn check(&self) -> io::Result<()> {
        if let Some(d) = self.datasets.iter().find(|d| d.shape.len() > RANK_MAX) {
            return Err(invalid(format!("dataset `{}` has more than {RANK_MAX} dimensions", d.name)));
        }
        let mut members: Vec<Vec<&str>> = vec![Vec::new(); self.groups.len()];
        let names = (self.groups.iter().skip(1).map(|g| (&g.name, g.parent, &g.attrs)))
            .chain(self.datasets.iter().map(|d| (&d.name, d.parent, &d.attrs)));
        let usable =
            |name: &str| !name.is_empty() && name.len() <= NAME_MAX && name.bytes().all(|b| b.is_ascii_graphic());
        for (name, parent, _) in names.clone() {
            if !usable(name) || name == "." || name.contains('/') {
                return Err(invalid(format!("`{name}` is not a usable HDF5 link name")));
            }
            if members[parent].contains(&name.as_str()) {
                return Err(invalid(format!("`{name}` is given twice in one group")));
            }
            members[parent].push(name);
        }
        for (object, attrs) in names.map(|(n, _, a)| (n.as_str(), a)).chain([("/", &self.groups[0].attrs)]) {
            for (i, (name, value)) in attrs.iter().enumerate() {
                if !usable(name) {
                    return Err(invalid(format!("`{name}` of `{object}` is not a usable attribute name")));
                }
                if attrs[..i].iter().any(|(n, _)| n == name) {
                    return Err(invalid(format!("attribute `{name}` is given twice to `{object}`")));
                }
                if let Attr::Ascii(s) = value
                    && !s.is_ascii()
                {
                    return Err(invalid(format!("attribute `{name}` of `{object}` is not ASCII")));
                }
            }
        }
        Ok(())
    }

    /// The object headers in file order (groups, then datasets), given every object's
    /// header address (same order) and every dataset's data address and size.
    fn headers(&self, headers_at: &[u64], data: &[(u64, u64)]) -> io::Result<Vec<Vec<u8>>> {
        let dataset_at = |k: usize| headers_at[self.groups.len() + k];
        let mut headers = Vec::with_capacity(headers_at.len());
        for (g, group) in self.groups.iter().enumerate() {
            let mut messages = vec![(LINK_INFO, 0, link_info()), (GROUP_INFO, 0, vec![0, 0])];
            let subgroups = (self.groups.iter().enumerate().skip(1).filter(|(_, s)| s.parent == g))
                .map(|(s, sub)| link(&sub.name, headers_at[s]));
            let datasets = (self.datasets.iter().enumerate().filter(|(_, d)| d.parent == g))
                .map(|(k, d)| link(&d.name, dataset_at(k)));
            messages.extend(subgroups.chain(datasets).map(|l| (LINK, 0, l)));
            messages.extend(group.attrs.iter().map(|(name, value)| (ATTRIBUTE, 0, attribute(name, value))));
            headers.push(object_header(&messages, if g == 0 { "/" } else { &group.name })?);
        }
        for (k, d) in self.datasets.iter().enumerate() {
            let (address, size) = data[k];
            let mut messages = vec![
                (DATASPACE, 0, dataspace(&d.shape)),
                (DATATYPE, CONSTANT, d.element.datatype()),
                (FILL_VALUE, CONSTANT, fill_value()),
                (DATA_LAYOUT, 0, contiguous(address, size)),
            ];
            messages.extend(d.attrs.iter().map(|(name, value)| (ATTRIBUTE, 0, attribute(name, value))));
            headers.push(object_header(&messages, &d.name)?);
        }
        Ok(headers)
    }
}

/// One dataset's values as the writer asks for them: `rows` of `row_len` values (the
/// first dimension, and the product of the others; a scalar is one row of one).
#[derive(Debug)]
struct Stream {
    element: Element,
    rows: usize,
    row_len: usize,
    bytes: u64,
}

impl Stream {
    fn of(d: &DatasetSpec) -> io::Result<Self> {
        let too_large = || invalid(format!("dataset `{}` of shape {:?} is too large", d.name, d.shape));
        let dims = d.shape.iter().map(|&k| usize::try_from(k).map_err(|_| too_large()));
        let mut dims = dims.collect::<io::Result<Vec<usize>>>()?.into_iter();
        let rows = dims.next().unwrap_or(1);
        let row_len = dims.try_fold(1, usize::checked_mul).ok_or_else(too_large)?;
        let bytes = (rows.checked_mul(row_len))
            .and_then(|n| n.checked_mul(d.element.size()))
            .and_then(|n| u64::try_from(n).ok())
            .ok_or_else(too_large)?;
        Ok(Self { element: d.element, rows, row_len, bytes })
    }
}

/// A laid-out file: its metadata bytes and the datasets whose values follow them.
#[derive(Debug)]
pub(crate) struct Layout {
    metadata: Vec<u8>,
    streams: Vec<Stream>,
}

impl Layout {
    /// Bytes of the file.
    #[cfg(test)]
    fn len(&self) -> u64 {
        self.metadata.len() as u64 + self.streams.iter().map(|s| s.bytes).sum::<u64>()
    }

    /// Writes the file into `w`: the metadata, then every dataset's values in the order of
    /// declaration, asking `fill(dataset, first_row, chunk)` for rows `first_row..` of
    /// dataset number `dataset`, a chunk of at most [`CHUNK_BYTES`] (one row if a row is
    /// larger) at a time, rows in order.
    pub(crate) fn write(&self, w: &mut dyn Write, mut fill: impl FnMut(usize, usize, Chunk<'_>)) -> io::Result<()> {
        w.write_all(&self.metadata)?;
        let mut bytes = Vec::new();
        for (dataset, s) in self.streams.iter().enumerate() {
            let mut of_dataset = |first: usize, chunk: Chunk<'_>| fill(dataset, first, chunk);
            match s.element {
                Element::U8 => stream::<u8>(w, s, &mut bytes, &mut of_dataset),
                Element::U32 => stream::<u32>(w, s, &mut bytes, &mut of_dataset),
                Element::U64 => stream::<u64>(w, s, &mut bytes, &mut of_dataset),
                Element::F64 => stream::<f64>(w, s, &mut bytes, &mut of_dataset),
            }?;
        }
        Ok(())
    }
}

/// A Rust type of an [`Element`].
trait Value: Copy + Default {
    fn chunk(values: &mut [Self]) -> Chunk<'_>;
    fn put_le(self, out: &mut Vec<u8>);
}

macro_rules! value {
    ($t:ty, $variant:ident) => {
        impl Value for $t {
            fn chunk(values: &mut [Self]) -> Chunk<'_> {
                Chunk::$variant(values)
            }

            fn put_le(self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
        }
    };
}

value!(u8, U8);
value!(u32, U32);
value!(u64, U64);
value!(f64, F64);

/// Writes a dataset's values, filled `CHUNK_BYTES` of whole rows at a time into one
/// buffer of values and one of their bytes.
fn stream<T: Value>(
    w: &mut dyn Write,
    s: &Stream,
    bytes: &mut Vec<u8>,
    fill: &mut dyn FnMut(usize, Chunk<'_>),
) -> io::Result<()> {
    if s.bytes == 0 {
        return Ok(());
    }
    let rows_per_chunk = (CHUNK_BYTES / (s.row_len * size_of::<T>())).max(1);
    let mut values = vec![T::default(); rows_per_chunk.min(s.rows) * s.row_len];
    let mut first = 0;
    while first < s.rows {
        let rows = rows_per_chunk.min(s.rows - first);
        let chunk = &mut values[..rows * s.row_len];
        fill(first, T::chunk(chunk));
        bytes.clear();
        chunk.iter().for_each(|v| v.put_le(bytes));
        w.write_all(bytes)?;
        first += rows;
    }
    Ok(())
}

fn invalid(message: String) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidInput, message)
}

/// Superblock version 2 of a file of `len` bytes whose root group's header is at `root`.
fn superblock(len: u64, root: u64) -> Vec<u8> {
    let mut b = Vec::with_capacity(SUPERBLOCK_LEN);
    b.extend_from_slice(&SIGNATURE);
    // version, size of offsets, size of lengths, file consistency flags
    b.extend_from_slice(&[2, 8, 8, 0]);
    for address in [0, UNDEFINED, len, root] {
        b.extend_from_slice(&address.to_le_bytes());
    }
    b.extend_from_slice(&lookup3(&b).to_le_bytes());
    debug_assert_eq!(b.len(), SUPERBLOCK_LEN);
    b
}

/// A version 2 object header of one chunk holding `messages` (type, flags, body);
/// `object` names it in errors.
fn object_header(messages: &[(u8, u8, Vec<u8>)], object: &str) -> io::Result<Vec<u8>> {
    let mut chunk = Vec::new();
    for (kind, flags, body) in messages {
        let size = u16::try_from(body.len())
            .map_err(|_| invalid(format!("a header message of `{object}` is larger than 64 KiB")))?;
        chunk.push(*kind);
        chunk.extend_from_slice(&size.to_le_bytes());
        chunk.push(*flags);
        chunk.extend_from_slice(body);
    }
    let mut h = b"OHDR".to_vec();
    h.push(2);
    // flags bits 0-1: the width of the chunk's size field; nothing else is stored
    match chunk.len() {
        n if n <= 0xff => h.extend_from_slice(&[0, n as u8]),
        n if n <= 0xffff => {
            h.push(1);
            h.extend_from_slice(&(n as u16).to_le_bytes());
        }
        n => {
            let n = u32::try_from(n).map_err(|_| invalid(format!("the header of `{object}` is larger than 4 GiB")))?;
            h.push(2);
            h.extend_from_slice(&n.to_le_bytes());
        }
    }
    h.extend_from_slice(&chunk);
    h.extend_from_slice(&lookup3(&h).to_le_bytes());
    Ok(h)
}

/// Link Info message: version 0, no creation order, links stored in the header (no
/// fractal heap, no name index).
fn link_info() -> Vec<u8> {
    let mut b = vec![0, 0];
    b.extend_from_slice(&UNDEFINED.to_le_bytes());
    b.extend_from_slice(&UNDEFINED.to_le_bytes());
    b
}

/// Link message: version 1, a hard link `name` (at most [`NAME_MAX`] bytes) to the object
/// header at `address`.
fn link(name: &str, address: u64) -> Vec<u8> {
    // flags 0: a one-byte name length; no link type (hard), creation order or charset
    let mut b = vec![1, 0, name.len() as u8];
    b.extend_from_slice(name.as_bytes());
    b.extend_from_slice(&address.to_le_bytes());
    b
}

/// Dataspace message version 2: simple of `shape`, or scalar when `shape` is empty; no
/// maximum dimensions (the same as the dimensions).
fn dataspace(shape: &[u64]) -> Vec<u8> {
    let kind = if shape.is_empty() { 0 } else { 1 };
    let mut b = vec![2, shape.len() as u8, 0, kind];
    shape.iter().for_each(|d| b.extend_from_slice(&d.to_le_bytes()));
    b
}

/// Datatype message of a little-endian unsigned integer of `size` bytes: class 0
/// (fixed-point), version 1, no padding, unsigned; bit offset 0, precision 8 × size.
fn unsigned_type(size: usize) -> Vec<u8> {
    let mut b = vec![0x10, 0, 0, 0];
    b.extend_from_slice(&(size as u32).to_le_bytes());
    b.extend_from_slice(&0u16.to_le_bytes());
    b.extend_from_slice(&(8 * size as u16).to_le_bytes());
    b
}

/// Datatype message of an IEEE 754 binary64, little-endian: class 1 (floating-point),
/// version 1, mantissa normalised with an implied leading 1 (bits 4-5 = 2), sign at bit
/// 63; bit offset 0, precision 64, exponent at bit 52 of 11 bits, mantissa at bit 0 of 52
/// bits, exponent bias 1023.
fn f64_type() -> Vec<u8> {
    let mut b = vec![0x11, 0x20, 63, 0];
    b.extend_from_slice(&8u32.to_le_bytes());
    b.extend_from_slice(&0u16.to_le_bytes());
    b.extend_from_slice(&64u16.to_le_bytes());
    b.extend_from_slice(&[52, 11, 0, 52]);
    b.extend_from_slice(&1023u32.to_le_bytes());
    b
}

/// Datatype message of an ASCII string of `len` bytes: class 3, version 1, null-padded
/// (bits 0-3 = 1), ASCII (bits 4-7 = 0).
fn string_type(len: usize) -> Vec<u8> {
    let mut b = vec![0x13, 0x01, 0, 0];
    b.extend_from_slice(&(len as u32).to_le_bytes());
    b
}

/// Fill Value message version 3: space allocated late, fill value written if set (flags
/// 2 | 2 << 2), none set.
fn fill_value() -> Vec<u8> {
    vec![3, 0x0a]
}

/// Data Layout message version 3: contiguous (class 1) `size` bytes at `address`.
fn contiguous(address: u64, size: u64) -> Vec<u8> {
    let mut b = vec![3, 1];
    b.extend_from_slice(&address.to_le_bytes());
    b.extend_from_slice(&size.to_le_bytes());
    b
}

/// Attribute message version 2 (no padding, ASCII name of at most [`NAME_MAX`] bytes): a
/// scalar `value` named `name`.
fn attribute(name: &str, value: &Attr) -> Vec<u8> {
    let (datatype, data) = match value {
        Attr::F64(v) => (f64_type(), v.to_le_bytes().to_vec()),
        Attr::U64(v) => (unsigned_type(8), v.to_le_bytes().to_vec()),
        // HDF5 has no string of 0 bytes: an empty one is one byte of padding
        Attr::Ascii(s) if s.is_empty() => (string_type(1), vec![0]),
        Attr::Ascii(s) => (string_type(s.len()), s.as_bytes().to_vec()),
    };
    let space = dataspace(&[]);
    let mut b = vec![2, 0];
    for size in [name.len() + 1, datatype.len(), space.len()].map(|n| n as u16) {
        b.extend_from_slice(&size.to_le_bytes());
    }
    b.extend_from_slice(name.as_bytes());
    b.push(0);
    b.extend_from_slice(&datatype);
    b.extend_from_slice(&space);
    b.extend_from_slice(&data);
    b
}

/// Bob Jenkins' lookup3 `hashlittle(data, len, 0)` (lookup3.c, 2006), the checksum the
/// specification names for version 2 metadata.
fn lookup3(data: &[u8]) -> u32 {
    fn word(b: &[u8]) -> u32 {
        u32::from_le_bytes([b[0], b[1], b[2], b[3]])
    }
    let start = 0xdead_beef_u32.wrapping_add(data.len() as u32);
    let (mut a, mut b, mut c) = (start, start, start);
    let mut rest = data;
    while rest.len() > 12 {
        a = a.wrapping_add(word(&rest[0..4]));
        b = b.wrapping_add(word(&rest[4..8]));
        c = c.wrapping_add(word(&rest[8..12]));
        // mix(a, b, c)
        a = a.wrapping_sub(c) ^ c.rotate_left(4);
        c = c.wrapping_add(b);
        b = b.wrapping_sub(a) ^ a.rotate_left(6);
        a = a.wrapping_add(c);
        c = c.wrapping_sub(b) ^ b.rotate_left(8);
        b = b.wrapping_add(a);
        a = a.wrapping_sub(c) ^ c.rotate_left(16);
        c = c.wrapping_add(b);
        b = b.wrapping_sub(a) ^ a.rotate_left(19);
        a = a.wrapping_add(c);
        c = c.wrapping_sub(b) ^ b.rotate_left(4);
        b = b.wrapping_add(a);
        rest = &rest[12..];
    }
    if rest.is_empty() {
        return c;
    }
    let mut tail = [0u8; 12];
    tail[..rest.len()].copy_from_slice(rest);
    a = a.wrapping_add(word(&tail[0..4]));
    b = b.wrapping_add(word(&tail[4..8]));
    c = c.wrapping_add(word(&tail[8..12]));
    // final(a, b, c)
    c = (c ^ b).wrapping_sub(b.rotate_left(14));
    a = (a ^ c).wrapping_sub(c.rotate_left(11));
    b = (b ^ a).wrapping_sub(a.rotate_left(25));
    c = (c ^ b).wrapping_sub(b.rotate_left(16));
    a = (a ^ c).wrapping_sub(c.rotate_left(4));
    b = (b ^ a).wrapping_sub(a.rotate_left(14));
    (c ^ b).wrapping_sub(b.rotate_left(24))
}

#[cfg(test)]
mod tests {
    use super::*;
    use hdf5_pure::{AttrValue, DType, File};
    use std::collections::HashMap;

    /// Value `i` (row-major) of dataset number `dataset` of [`sample`].
    fn value(dataset: usize, i: usize) -> f64 {
        match dataset {
            0 => (i % 251) as f64,
            1 | 2 => i as f64,
            _ => 0.5 * i as f64 - 1.0e-3 * (i as f64).sqrt() + dataset as f64,
        }
    }

    /// Values per row of dataset number `dataset` of [`sample`].
    fn row_len(dataset: usize, dim: u64) -> usize {
        if dataset >= 4 { dim as usize } else { 1 }
    }

    /// A file of every element type and attribute kind, `n` rows each, the datasets
    /// numbered: 0 `kind` u8 `[n]`, 1 `xdmf/vertices` u32 `[n]`, 2 `id` u64 `[n]`, 3 `p`
    /// f64 `[n]`, 4 `pos` f64 `[n, dim]`, 5 `xdmf/vel` f64 `[n, dim]`, and 6 `none` f64
    /// `[0, dim]`, empty.
    fn sample(n: u64, dim: u64) -> FileSpec {
        let mut f = FileSpec::new();
        f.group_attr(ROOT, "time", Attr::F64(0.125));
        f.group_attr(ROOT, "step", Attr::U64(42));
        f.group_attr(ROOT, "title", Attr::Ascii("dam break".into()));
        let kind = f.dataset(ROOT, "kind", Element::U8, &[n]);
        f.dataset_attr(kind, "values", Attr::Ascii("0=fluid 1=wall".into()));
        let g = f.group(ROOT, "xdmf");
        f.group_attr(g, "dx", Attr::F64(0.01));
        f.dataset(g, "vertices", Element::U32, &[n]);
        let id = f.dataset(ROOT, "id", Element::U64, &[n]);
        f.dataset_attr(id, "largest", Attr::U64(u64::MAX));
        f.dataset(ROOT, "p", Element::F64, &[n]);
        let pos = f.dataset(ROOT, "pos", Element::F64, &[n, dim]);
        f.dataset_attr(pos, "scale", Attr::F64(-2.5e-300));
        f.dataset(g, "vel", Element::F64, &[n, dim]);
        f.dataset(ROOT, "none", Element::F64, &[0, dim]);
        f
    }

    /// [`sample`] written, its values from [`value`].
    fn sample_bytes(n: u64, dim: u64) -> Vec<u8> {
        let layout = sample(n, dim).layout().unwrap();
        let mut bytes = Vec::new();
        layout
            .write(&mut bytes, |dataset, first, chunk| {
                let at = |j: usize| value(dataset, first * row_len(dataset, dim) + j);
                match chunk {
                    Chunk::U8(v) => v.iter_mut().enumerate().for_each(|(j, o)| *o = at(j) as u8),
                    Chunk::U32(v) => v.iter_mut().enumerate().for_each(|(j, o)| *o = at(j) as u32),
                    Chunk::U64(v) => v.iter_mut().enumerate().for_each(|(j, o)| *o = at(j) as u64),
                    Chunk::F64(v) => v.iter_mut().enumerate().for_each(|(j, o)| *o = at(j)),
                }
            })
            .unwrap();
        assert_eq!(bytes.len() as u64, layout.len());
        let end_of_file = u64::from_le_bytes(bytes[28..36].try_into().unwrap());
        assert_eq!(end_of_file, layout.len(), "the superblock's end-of-file address");
        bytes
    }

    fn values(dataset: usize, len: usize) -> Vec<f64> {
        (0..len).map(|i| value(dataset, i)).collect()
    }

    fn attrs<const N: usize>(list: [(&str, AttrValue); N]) -> HashMap<String, AttrValue> {
        list.into_iter().map(|(k, v)| (k.to_owned(), v)).collect()
    }

    #[test]
    fn every_element_and_attribute_kind_reads_back_exactly() {
        for (n, dim) in [(1, 2), (1, 3), (7, 2), (100_000, 2), (100_000, 3)] {
            let file = File::from_bytes(sample_bytes(n, dim)).unwrap();
            let len = n as usize;
            let root = file.root();
            assert_eq!(
                root.attrs().unwrap(),
                attrs([
                    ("time", AttrValue::F64(0.125)),
                    ("step", AttrValue::U64(42)),
                    ("title", AttrValue::AsciiString("dam break".into()))
                ])
            );
            let mut names = root.datasets().unwrap();
            names.sort();
            assert_eq!(names, ["id", "kind", "none", "p", "pos"]);
            assert_eq!(root.groups().unwrap(), ["xdmf"]);
            assert_eq!(file.group("xdmf").unwrap().attrs().unwrap(), attrs([("dx", AttrValue::F64(0.01))]));

            let kind = file.dataset("kind").unwrap();
            assert_eq!((kind.shape().unwrap(), kind.dtype().unwrap()), (vec![n], DType::U8));
            assert_eq!(kind.read_u8().unwrap(), values(0, len).iter().map(|&v| v as u8).collect::<Vec<_>>());
            assert_eq!(kind.attrs().unwrap(), attrs([("values", AttrValue::AsciiString("0=fluid 1=wall".into()))]));
            let vertices = file.dataset("xdmf/vertices").unwrap();
            assert_eq!((vertices.shape().unwrap(), vertices.dtype().unwrap()), (vec![n], DType::U32));
            assert_eq!(vertices.read_u32().unwrap(), (0..n as u32).collect::<Vec<_>>());
            let id = file.dataset("id").unwrap();
            assert_eq!((id.shape().unwrap(), id.dtype().unwrap()), (vec![n], DType::U64));
            assert_eq!(id.read_u64().unwrap(), (0..n).collect::<Vec<_>>());
            assert_eq!(id.attrs().unwrap(), attrs([("largest", AttrValue::U64(u64::MAX))]));
            let p = file.dataset("p").unwrap();
            assert_eq!((p.shape().unwrap(), p.dtype().unwrap()), (vec![n], DType::F64));
            assert_eq!(p.read_f64().unwrap(), values(3, len));
            let pos = file.dataset("pos").unwrap();
            assert_eq!((pos.shape().unwrap(), pos.dtype().unwrap()), (vec![n, dim], DType::F64));
            assert_eq!(pos.read_f64().unwrap(), values(4, len * dim as usize));
            assert_eq!(pos.attrs().unwrap(), attrs([("scale", AttrValue::F64(-2.5e-300))]));
            let vel = file.dataset("xdmf/vel").unwrap();
            assert_eq!(vel.shape().unwrap(), [n, dim]);
            assert_eq!(vel.read_f64().unwrap(), values(5, len * dim as usize));
            let none = file.dataset("none").unwrap();
            assert_eq!((none.shape().unwrap(), none.dtype().unwrap()), (vec![0, dim], DType::F64));
            assert_eq!(none.read_f64().unwrap(), Vec::<f64>::new());
        }
    }

    #[test]
    fn the_producer_fills_bounded_chunks_of_whole_rows_in_order() {
        /// Counts the bytes written and the largest single write.
        #[derive(Default)]
        struct Sink {
            len: usize,
            largest: usize,
        }
        impl Write for Sink {
            fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
                (self.len, self.largest) = (self.len + buf.len(), self.largest.max(buf.len()));
                Ok(buf.len())
            }
            fn flush(&mut self) -> io::Result<()> {
                Ok(())
            }
        }
        let (n, dim) = (100_000, 3);
        let layout = sample(n, dim).layout().unwrap();
        let sizes = [1, 4, 8, 8, 8, 8];
        let mut calls: Vec<(usize, usize, usize)> = Vec::new();
        let mut sink = Sink::default();
        layout.write(&mut sink, |dataset, first, chunk| calls.push((dataset, first, chunk.len()))).unwrap();
        assert_eq!(sink.len as u64, layout.len());
        assert!(sink.largest <= CHUNK_BYTES, "{} bytes written at once", sink.largest);
        let mut next = (0, 0);
        for &(dataset, first, len) in &calls {
            if next.1 == n as usize {
                next = (next.0 + 1, 0);
            }
            assert_eq!((dataset, first), next, "rows in order, dataset after dataset");
            let per_row = row_len(dataset, dim);
            assert!(len > 0 && len % per_row == 0, "whole rows");
            assert!(len * sizes[dataset] <= CHUNK_BYTES, "{len} values of dataset {dataset} at once");
            next.1 += len / per_row;
        }
        assert_eq!(next, (5, n as usize), "every row of every dataset, nothing of the empty one");
    }

    #[test]
    fn mistakes_are_invalid_input() {
        type Mistake = (&'static str, fn(&mut FileSpec));
        let cases: [Mistake; 10] = [
            ("two datasets of one name", |f| {
                f.dataset(ROOT, "a", Element::U8, &[1]);
                f.dataset(ROOT, "a", Element::U8, &[1]);
            }),
            ("a group and a dataset of one name", |f| {
                f.group(ROOT, "a");
                f.dataset(ROOT, "a", Element::U8, &[1]);
            }),
            ("a path for a name", |f| {
                f.dataset(ROOT, "a/b", Element::U8, &[1]);
            }),
            ("an empty name", |f| {
                f.group(ROOT, "");
            }),
            ("a name of 256 bytes", |f| {
                f.dataset(ROOT, &"a".repeat(256), Element::U8, &[1]);
            }),
            ("an attribute twice", |f| {
                f.group_attr(ROOT, "t", Attr::F64(0.0));
                f.group_attr(ROOT, "t", Attr::U64(0));
            }),
            ("a text that is not ASCII", |f| {
                let d = f.dataset(ROOT, "a", Element::U8, &[1]);
                f.dataset_attr(d, "unit", Attr::Ascii("µm".into()));
            }),
            ("a text larger than a header message", |f| {
                f.group_attr(ROOT, "long", Attr::Ascii("a".repeat(70_000)));
            }),
            ("33 dimensions", |f| {
                f.dataset(ROOT, "a", Element::U8, &[1; 33]);
            }),
            ("more bytes than addresses", |f| {
                f.dataset(ROOT, "a", Element::F64, &[u64::MAX / 4, 2]);
            }),
        ];
        for (what, make) in cases {
            let mut f = FileSpec::new();
            make(&mut f);
            let err = f.layout().unwrap_err();
            assert_eq!(err.kind(), io::ErrorKind::InvalidInput, "{what}: {err}");
        }
        let mut nested = FileSpec::new();
        let g = nested.group(ROOT, "a");
        nested.dataset(g, "a", Element::U8, &[1]);
        assert!(nested.layout().is_ok(), "a name may repeat in another group");
    }

    #[test]
    fn lookup3_is_jenkins_hashlittle() {
        // lookup3.c's driver: hashlittle("", 0, 0) and the "Four score" line
        assert_eq!(lookup3(b""), 0xdead_beef);
        assert_eq!(lookup3(b"Four score and seven years ago"), 0x1777_0551);
    }

    /// The reference library reads what `hdf5_pure` reads, with the interpreter
    /// `EISPH_PYTHON` names (default `python3`), as `tests/hdf5_roundtrip.rs` does for
    /// whole snapshots: no switch skips it (`scripts/test` installs h5py and sets
    /// `EISPH_PYTHON`); without h5py it fails and says so.
    #[test]
    fn h5py_reads_every_dataset_and_attribute() {
        let python = std::env::var_os("EISPH_PYTHON").unwrap_or_else(|| "python3".into());
        let dir = std::env::temp_dir().join(format!("eisph-h5write-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for (n, dim) in [(1, 3), (100_000, 2)] {
            let path = dir.join(format!("sample-{n}-{dim}.h5"));
            std::fs::write(&path, sample_bytes(n, dim)).unwrap();
            let out = std::process::Command::new(&python)
                .args(["-c", H5PY_CHECK, path.to_str().unwrap(), &n.to_string(), &dim.to_string()])
                .output()
                .unwrap_or_else(|e| {
                    panic!("{python:?} (EISPH_PYTHON, an interpreter with h5py; scripts/test sets it): {e}")
                });
            assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// [`sample`] as h5py must read it: `python -c H5PY_CHECK path n dim`.
    const H5PY_CHECK: &str = r#"
import sys, h5py, numpy as np
path, n, dim = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
i = np.arange(n * dim, dtype=np.float64)
def value(d, k):
    return 0.5 * i[:k] - 1.0e-3 * np.sqrt(i[:k]) + d
with h5py.File(path, "r") as f:
    assert sorted(f.keys()) == ["id", "kind", "none", "p", "pos", "xdmf"], list(f.keys())
    assert dict(f.attrs) == {"time": 0.125, "step": 42, "title": b"dam break"}, dict(f.attrs)
    assert f.attrs["time"].dtype == np.float64 and f.attrs["step"].dtype == np.uint64
    assert f.attrs["title"].dtype == np.dtype("S9")
    expect = {
        "kind": (np.uint8, (n,), np.arange(n) % 251),
        "xdmf/vertices": (np.uint32, (n,), np.arange(n)),
        "id": (np.uint64, (n,), np.arange(n)),
        "p": (np.float64, (n,), value(3, n)),
        "pos": (np.float64, (n, dim), value(4, n * dim).reshape(n, dim)),
        "xdmf/vel": (np.float64, (n, dim), value(5, n * dim).reshape(n, dim)),
        "none": (np.float64, (0, dim), np.zeros((0, dim))),
    }
    for name, (dtype, shape, values) in expect.items():
        d = f[name]
        assert d.dtype == np.dtype(dtype).newbyteorder("<"), (name, d.dtype)
        assert d.shape == shape, (name, d.shape)
        assert np.array_equal(d[()], values.astype(dtype)), name
    assert dict(f["kind"].attrs) == {"values": b"0=fluid 1=wall"}
    assert dict(f["id"].attrs) == {"largest": np.uint64(2**64 - 1)}
    assert dict(f["pos"].attrs) == {"scale": -2.5e-300}
    assert dict(f["xdmf"].attrs) == {"dx": 0.01}
    assert dict(f["p"].attrs) == {} and dict(f["xdmf/vel"].attrs) == {}
"#;
}
