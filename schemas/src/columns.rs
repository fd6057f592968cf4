//! Building Arrow record batches column by column from typed rows, and reading them back with
//! errors that name the table and column instead of panicking on a wrong type.

use std::collections::HashMap;
use std::sync::Arc;

use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, UInt16Type, UInt32Type, UInt8Type};
use arrow_array::{
    Array, ArrayRef, BinaryArray, BooleanArray, FixedSizeBinaryArray, FixedSizeListArray, Float32Array, ListArray, RecordBatch,
    StringArray, UInt16Array, UInt32Array, UInt8Array,
};
use arrow_buffer::{Buffer, OffsetBuffer};
use arrow_schema::{DataType, Field, FieldRef, Schema};
use half::f16;

use crate::cells::{Background, CellValues};
use crate::SchemaError;

/// A value stored in raster blobs: little-endian, fixed width.
pub trait RasterValue: Copy {
    const BYTES: usize;
    /// Writes the little-endian bytes into `out`, which is `BYTES` long.
    fn put(self, out: &mut [u8]);
    fn get(b: &[u8]) -> Self;
}

impl RasterValue for u8 {
    const BYTES: usize = 1;
    fn put(self, out: &mut [u8]) {
        out[0] = self;
    }
    fn get(b: &[u8]) -> Self {
        b[0]
    }
}

impl RasterValue for f32 {
    const BYTES: usize = 4;
    fn put(self, out: &mut [u8]) {
        out.copy_from_slice(&self.to_le_bytes());
    }
    fn get(b: &[u8]) -> Self {
        f32::from_le_bytes([b[0], b[1], b[2], b[3]])
    }
}

impl RasterValue for f16 {
    const BYTES: usize = 2;
    fn put(self, out: &mut [u8]) {
        out.copy_from_slice(&self.to_le_bytes());
    }
    fn get(b: &[u8]) -> Self {
        f16::from_le_bytes([b[0], b[1]])
    }
}

/// A row of a raster column: its number of values and their little-endian bytes.
pub trait RasterRow<T: RasterValue> {
    /// Number of values.
    fn value_count(&self) -> usize;
    /// Writes the row into `out`, `value_count() * T::BYTES` long.
    fn write_le(&self, out: &mut [u8]);
}

impl<T: RasterValue> RasterRow<T> for &[T] {
    fn value_count(&self) -> usize {
        <[T]>::len(self)
    }

    fn write_le(&self, out: &mut [u8]) {
        // Fixed-width chunks of a sized buffer: no length update per value, so the copy
        // vectorises.
        for (o, &x) in out.chunks_exact_mut(T::BYTES).zip(self.iter()) {
            x.put(o);
        }
    }
}

impl<T: RasterValue> RasterRow<T> for &CellValues<T> {
    fn value_count(&self) -> usize {
        CellValues::len(self)
    }

    /// The background, then the values on the cells.
    fn write_le(&self, out: &mut [u8]) {
        match self.background() {
            Background::Uniform(x) => out.chunks_exact_mut(T::BYTES).for_each(|o| x.put(o)),
            Background::Shared(b) => out.chunks_exact_mut(T::BYTES).zip(b.iter()).for_each(|(o, &x)| x.put(o)),
        }
        let width_bytes = self.width() * T::BYTES;
        for (&cell, values) in self.cells().cells().iter().zip(CellValues::values(self).chunks_exact(self.width())) {
            let at = cell as usize * width_bytes;
            out[at..at + width_bytes].chunks_exact_mut(T::BYTES).zip(values).for_each(|(o, &x)| x.put(o));
        }
    }
}

/// Accumulates named columns; `finish` makes the batch with the given schema metadata.
#[derive(Default)]
pub struct Cols {
    fields: Vec<Field>,
    arrays: Vec<ArrayRef>,
}

fn item(dt: DataType) -> FieldRef {
    Arc::new(Field::new("item", dt, false))
}

fn fixed(values: ArrayRef, dt: DataType, n: usize) -> FixedSizeListArray {
    // Lengths are guaranteed by construction (every row contributes exactly n values).
    FixedSizeListArray::new(item(dt), n as i32, values, None)
}

impl Cols {
    fn push(&mut self, name: &str, array: ArrayRef, nullable: bool) {
        self.fields.push(Field::new(name, array.data_type().clone(), nullable));
        self.arrays.push(array);
    }

    pub fn str<'a>(&mut self, name: &str, v: impl Iterator<Item = &'a str>) {
        self.push(name, Arc::new(StringArray::from_iter_values(v)), false);
    }
    pub fn opt_str<'a>(&mut self, name: &str, v: impl Iterator<Item = Option<&'a str>>) {
        self.push(name, Arc::new(v.collect::<StringArray>()), true);
    }
    pub fn binary<'a>(&mut self, name: &str, v: impl Iterator<Item = &'a [u8]>) {
        self.push(name, Arc::new(BinaryArray::from_iter_values(v)), false);
    }
    pub fn bool(&mut self, name: &str, v: impl Iterator<Item = bool>) {
        self.push(name, Arc::new(v.map(Some).collect::<BooleanArray>()), false);
    }
    pub fn u8(&mut self, name: &str, v: impl Iterator<Item = u8>) {
        self.push(name, Arc::new(UInt8Array::from_iter_values(v)), false);
    }
    pub fn opt_u8(&mut self, name: &str, v: impl Iterator<Item = Option<u8>>) {
        self.push(name, Arc::new(v.collect::<UInt8Array>()), true);
    }
    pub fn u16(&mut self, name: &str, v: impl Iterator<Item = u16>) {
        self.push(name, Arc::new(UInt16Array::from_iter_values(v)), false);
    }
    pub fn opt_u16(&mut self, name: &str, v: impl Iterator<Item = Option<u16>>) {
        self.push(name, Arc::new(v.collect::<UInt16Array>()), true);
    }
    pub fn u32(&mut self, name: &str, v: impl Iterator<Item = u32>) {
        self.push(name, Arc::new(UInt32Array::from_iter_values(v)), false);
    }
    pub fn opt_u32(&mut self, name: &str, v: impl Iterator<Item = Option<u32>>) {
        self.push(name, Arc::new(v.collect::<UInt32Array>()), true);
    }
    pub fn f32(&mut self, name: &str, v: impl Iterator<Item = f32>) {
        self.push(name, Arc::new(Float32Array::from_iter_values(v)), false);
    }
    pub fn opt_f32(&mut self, name: &str, v: impl Iterator<Item = Option<f32>>) {
        self.push(name, Arc::new(v.collect::<Float32Array>()), true);
    }

    /// A FixedSizeList<f32, n> column; every row must have exactly n values.
    pub fn fixed_f32<'a>(&mut self, name: &str, n: usize, v: impl Iterator<Item = &'a [f32]>) -> Result<(), SchemaError> {
        let flat = flatten(name, n, v)?;
        self.push(name, Arc::new(fixed(Arc::new(Float32Array::from(flat)), DataType::Float32, n)), false);
        Ok(())
    }
    /// A raster column: one FixedSizeBinary(n * width) blob per row holding the row's n values
    /// little-endian, row-major. (Parquet writers spend per-value work on list leaves; a blob
    /// is one value per row, and readers reshape it with the geometry in the metadata.) Rows
    /// are dense slices or [`CellValues`] (expanded here).
    pub fn raster<T: RasterValue, R: RasterRow<T>>(&mut self, name: &str, n: usize, v: impl Iterator<Item = R>) -> Result<(), SchemaError> {
        let mut bytes = Vec::new();
        let mut rows = 0usize;
        for row in v {
            if row.value_count() != n {
                return Err(SchemaError::Shape { column: name.to_string(), expected: n, got: row.value_count() });
            }
            let start = bytes.len();
            bytes.resize(start + n * T::BYTES, 0);
            row.write_le(&mut bytes[start..]);
            rows += 1;
        }
        let width = (n * T::BYTES) as i32;
        debug_assert_eq!(bytes.len(), rows * n * T::BYTES);
        self.push(name, Arc::new(FixedSizeBinaryArray::new(width, Buffer::from_vec(bytes), None)), false);
        Ok(())
    }

    /// A List<FixedSizeList<f32, N>> column (a variable-length list of points).
    pub fn list_points<'a, const N: usize>(&mut self, name: &str, v: impl Iterator<Item = &'a [[f32; N]]>) {
        let mut flat = Vec::new();
        let mut lens = Vec::new();
        for pts in v {
            lens.push(pts.len());
            flat.extend(pts.iter().flatten().copied());
        }
        let inner = fixed(Arc::new(Float32Array::from(flat)), DataType::Float32, N);
        let inner_dt = inner.data_type().clone();
        let list = ListArray::new(item(inner_dt), OffsetBuffer::from_lengths(lens), Arc::new(inner), None);
        self.push(name, Arc::new(list), false);
    }

    /// A List<Utf8> column.
    pub fn list_str<'a>(&mut self, name: &str, v: impl Iterator<Item = &'a [String]>) {
        let mut flat: Vec<&str> = Vec::new();
        let mut lens = Vec::new();
        for items in v {
            lens.push(items.len());
            flat.extend(items.iter().map(String::as_str));
        }
        let values = StringArray::from_iter_values(flat);
        let list = ListArray::new(item(DataType::Utf8), OffsetBuffer::from_lengths(lens), Arc::new(values), None);
        self.push(name, Arc::new(list), false);
    }

    pub fn finish(self, metadata: HashMap<String, String>) -> Result<RecordBatch, SchemaError> {
        let schema = Arc::new(Schema::new_with_metadata(self.fields, metadata));
        RecordBatch::try_new(schema, self.arrays).map_err(|e| SchemaError::Arrow(e.to_string()))
    }
}

fn flatten<'a, T: Copy + 'a>(name: &str, n: usize, v: impl Iterator<Item = &'a [T]>) -> Result<Vec<T>, SchemaError> {
    let mut flat = Vec::new();
    for row in v {
        if row.len() != n {
            return Err(SchemaError::Shape { column: name.to_string(), expected: n, got: row.len() });
        }
        flat.extend_from_slice(row);
    }
    Ok(flat)
}

/// Typed access to the columns of one batch of a named table.
pub struct ColReader<'a> {
    pub batch: &'a RecordBatch,
    pub table: &'static str,
}

macro_rules! getter {
    ($fn:ident, $ty:ty, $conv:ident $(::<$g:ty>)?) => {
        pub fn $fn(&self, name: &str) -> Result<&'a $ty, SchemaError> {
            self.column(name)?.$conv$(::<$g>)?().ok_or_else(|| self.wrong(name))
        }
    };
}

impl<'a> ColReader<'a> {
    pub fn new(batch: &'a RecordBatch, table: &'static str) -> Self {
        Self { batch, table }
    }

    pub fn column(&self, name: &str) -> Result<&'a ArrayRef, SchemaError> {
        self.batch
            .column_by_name(name)
            .ok_or_else(|| SchemaError::MissingColumn { table: self.table.to_string(), column: name.to_string() })
    }

    fn wrong(&self, name: &str) -> SchemaError {
        let dt = self.batch.column_by_name(name).map(|c| c.data_type().to_string()).unwrap_or_default();
        SchemaError::WrongType { table: self.table.to_string(), column: name.to_string(), found: dt }
    }

    getter!(str, StringArray, as_string_opt::<i32>);
    getter!(binary, BinaryArray, as_binary_opt::<i32>);
    getter!(bool, BooleanArray, as_boolean_opt);
    getter!(u8, UInt8Array, as_primitive_opt::<UInt8Type>);
    getter!(u16, UInt16Array, as_primitive_opt::<UInt16Type>);
    getter!(u32, UInt32Array, as_primitive_opt::<UInt32Type>);
    getter!(f32, Float32Array, as_primitive_opt::<Float32Type>);

    /// Values of a FixedSizeList<T, n> column as one flat slice (row i at `i*n..(i+1)*n`).
    fn fixed_values(&self, name: &str, n: usize) -> Result<&'a ArrayRef, SchemaError> {
        let list = self.column(name)?.as_fixed_size_list_opt().ok_or_else(|| self.wrong(name))?;
        if list.value_length() as usize != n || list.offset() != 0 {
            return Err(SchemaError::Shape { column: name.to_string(), expected: n, got: list.value_length() as usize });
        }
        Ok(list.values())
    }

    pub fn fixed_f32(&self, name: &str, n: usize) -> Result<&'a [f32], SchemaError> {
        let v = self.fixed_values(name, n)?;
        Ok(v.as_primitive_opt::<Float32Type>().ok_or_else(|| self.wrong(name))?.values())
    }
    /// The rows of a raster column of n values each.
    pub fn raster<T: RasterValue>(&self, name: &str, n: usize) -> Result<Vec<Vec<T>>, SchemaError> {
        let col = self.column(name)?.as_fixed_size_binary_opt().ok_or_else(|| self.wrong(name))?;
        if col.value_length() as usize != n * T::BYTES {
            return Err(SchemaError::Shape { column: name.to_string(), expected: n * T::BYTES, got: col.value_length() as usize });
        }
        Ok((0..col.len()).map(|i| col.value(i).chunks_exact(T::BYTES).map(T::get).collect()).collect())
    }

    /// A List<FixedSizeList<f32, N>> column, row by row.
    pub fn list_points<const N: usize>(&self, name: &str) -> Result<Vec<Vec<[f32; N]>>, SchemaError> {
        let list = self.column(name)?.as_list_opt::<i32>().ok_or_else(|| self.wrong(name))?;
        let inner = list.values().as_fixed_size_list_opt().ok_or_else(|| self.wrong(name))?;
        if inner.value_length() as usize != N {
            return Err(SchemaError::Shape { column: name.to_string(), expected: N, got: inner.value_length() as usize });
        }
        let vals = inner.values().as_primitive_opt::<Float32Type>().ok_or_else(|| self.wrong(name))?.values();
        let offsets = list.value_offsets();
        Ok((0..list.len())
            .map(|i| {
                let (a, b) = (offsets[i] as usize + inner.offset(), offsets[i + 1] as usize + inner.offset());
                (a..b).map(|p| std::array::from_fn(|k| vals[p * N + k])).collect()
            })
            .collect())
    }

    pub fn list_str(&self, name: &str) -> Result<Vec<Vec<String>>, SchemaError> {
        let list = self.column(name)?.as_list_opt::<i32>().ok_or_else(|| self.wrong(name))?;
        let vals = list.values().as_string_opt::<i32>().ok_or_else(|| self.wrong(name))?;
        let offsets = list.value_offsets();
        Ok((0..list.len()).map(|i| (offsets[i] as usize..offsets[i + 1] as usize).map(|p| vals.value(p).to_string()).collect()).collect())
    }
}

/// Option accessors for nullable primitive columns.
pub fn opt<T: arrow_array::ArrowPrimitiveType>(a: &arrow_array::PrimitiveArray<T>, i: usize) -> Option<T::Native> {
    if a.is_null(i) {
        None
    } else {
        Some(a.value(i))
    }
}

pub fn opt_str(a: &StringArray, i: usize) -> Option<String> {
    if a.is_null(i) {
        None
    } else {
        Some(a.value(i).to_string())
    }
}

/// Copies row `i` of a flat fixed-size buffer into an array.
pub fn row_array<T: Copy + Default, const N: usize>(flat: &[T], i: usize) -> [T; N] {
    std::array::from_fn(|k| flat[i * N + k])
}
