//! Building Arrow record batches column by column from typed rows, and reading them back with
//! errors that name the table and column instead of panicking on a wrong type.

use std::collections::HashMap;
use std::sync::Arc;

use arrow_array::cast::AsArray;
use arrow_array::types::{Float16Type, Float32Type, UInt16Type, UInt32Type, UInt8Type};
use arrow_array::{
    Array, ArrayRef, ArrowPrimitiveType, BinaryArray, BooleanArray, FixedSizeListArray, Float32Array, ListArray, PrimitiveArray,
    RecordBatch, StringArray, UInt16Array, UInt32Array, UInt8Array,
};
use arrow_buffer::{ArrowNativeType, OffsetBuffer, ScalarBuffer};
use arrow_schema::{DataType, Field, FieldRef, Schema};
use half::f16;

use crate::cells::{Background, CellValues};
use crate::SchemaError;

/// A value of a raster column: an Arrow primitive (the column is a fixed-size list of them).
pub trait RasterValue: ArrowNativeType + Copy {
    type Arrow: ArrowPrimitiveType<Native = Self>;
}

impl RasterValue for u8 {
    type Arrow = UInt8Type;
}

impl RasterValue for f32 {
    type Arrow = Float32Type;
}

impl RasterValue for f16 {
    type Arrow = Float16Type;
}

/// A row of a raster column: its number of values, written into a slice of that length.
pub trait RasterRow<T: RasterValue> {
    /// Number of values.
    fn value_count(&self) -> usize;
    /// Writes the row's values, row-major, into `out`, which is `value_count()` long.
    fn write_into(&self, out: &mut [T]);
}

impl<T: RasterValue> RasterRow<T> for &[T] {
    fn value_count(&self) -> usize {
        <[T]>::len(self)
    }

    fn write_into(&self, out: &mut [T]) {
        out.copy_from_slice(self);
    }
}

impl<T: RasterValue> RasterRow<T> for &CellValues<T> {
    fn value_count(&self) -> usize {
        CellValues::len(self)
    }

    /// The background, then the values on the cells.
    fn write_into(&self, out: &mut [T]) {
        match self.background() {
            Background::Uniform(x) => out.fill(*x),
            Background::Shared(b) => out.copy_from_slice(b),
        }
        let width = self.width();
        for (&cell, values) in self.cells().cells().iter().zip(CellValues::values(self).chunks_exact(width)) {
            let at = cell as usize * width;
            out[at..at + width].copy_from_slice(values);
        }
    }
}

/// The shape of one row of a raster column, in the canonical Arrow extension
/// `arrow.fixed_shape_tensor`: the dimension sizes (row-major) and their names.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TensorShape {
    pub shape: Vec<usize>,
    pub dim_names: Vec<&'static str>,
}

/// Field metadata key of an Arrow extension type's name, and of its parameters.
pub const EXTENSION_NAME_KEY: &str = "ARROW:extension:name";
pub const EXTENSION_METADATA_KEY: &str = "ARROW:extension:metadata";
/// The canonical extension of raster columns.
pub const FIXED_SHAPE_TENSOR: &str = "arrow.fixed_shape_tensor";

impl TensorShape {
    pub fn new(shape: &[usize], dim_names: &[&'static str]) -> Self {
        Self { shape: shape.to_vec(), dim_names: dim_names.to_vec() }
    }

    /// Number of values of one row.
    pub fn values(&self) -> usize {
        self.shape.iter().product()
    }

    /// The extension's parameters as JSON, e.g. `{"shape":[51,101],"dim_names":["x_fwd","y_lft"]}`.
    pub fn metadata_json(&self) -> String {
        let shape: Vec<String> = self.shape.iter().map(usize::to_string).collect();
        let names: Vec<String> = self.dim_names.iter().map(|n| format!("{n:?}")).collect();
        format!("{{\"shape\":[{}],\"dim_names\":[{}]}}", shape.join(","), names.join(","))
    }

    fn field_metadata(&self) -> HashMap<String, String> {
        HashMap::from([
            (EXTENSION_NAME_KEY.to_string(), FIXED_SHAPE_TENSOR.to_string()),
            (EXTENSION_METADATA_KEY.to_string(), self.metadata_json()),
        ])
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
    /// A raster column: a FixedSizeList of the shape's values per row, row-major, marked as the
    /// canonical `arrow.fixed_shape_tensor` extension with its shape and dimension names (so
    /// pyarrow reads an ndarray, polars an Array and DuckDB a list, with no decoding by hand).
    /// Rows are dense slices or [`CellValues`] (expanded here).
    pub fn raster<T: RasterValue, R: RasterRow<T>>(
        &mut self,
        name: &str,
        shape: &TensorShape,
        v: impl Iterator<Item = R>,
    ) -> Result<(), SchemaError> {
        let n = shape.values();
        let mut values: Vec<T> = Vec::new();
        for row in v {
            if row.value_count() != n {
                return Err(SchemaError::Shape { column: name.to_string(), expected: n, got: row.value_count() });
            }
            let start = values.len();
            values.resize(start + n, T::default());
            row.write_into(&mut values[start..]);
        }
        let flat = PrimitiveArray::<T::Arrow>::new(ScalarBuffer::from(values), None);
        // The extension's storage is a list of nullable items (pyarrow ignores the extension on
        // non-nullable ones); no value is null.
        let item = Arc::new(Field::new("item", T::Arrow::DATA_TYPE, true));
        let list = FixedSizeListArray::new(item, n as i32, Arc::new(flat), None);
        let field = Field::new(name, list.data_type().clone(), false).with_metadata(shape.field_metadata());
        self.fields.push(field);
        self.arrays.push(Arc::new(list));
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
        let list = self.column(name)?.as_fixed_size_list_opt().ok_or_else(|| self.wrong(name))?;
        if list.value_length() as usize != n {
            return Err(SchemaError::Shape { column: name.to_string(), expected: n, got: list.value_length() as usize });
        }
        let values = list.values().as_primitive_opt::<T::Arrow>().ok_or_else(|| self.wrong(name))?.values();
        let first = list.offset() * n;
        Ok((0..list.len()).map(|i| values[first + i * n..first + (i + 1) * n].to_vec()).collect())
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
