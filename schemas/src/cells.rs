//! Rasters held in memory by the cells where a row has its own values: a background (one value
//! everywhere, or a raster shared by several rows) overridden on a set of cells shared by the
//! same rows. The slots of a frame share their reachable set, and off it their geodesic rasters
//! are constant and their fields equal, so a slot keeps only its reachable cells' values; the
//! stored (Parquet) form is the dense raster, expanded when written.
//!
//! Invariants: a [`CellSet`]'s cells are ascending raster indices below its raster size; a
//! [`CellValues`] has `width` values per cell of its set (in the set's order) and a background
//! of `width` values per raster cell; equality is equality of the dense rasters.

use std::sync::Arc;

use crate::SchemaError;

/// A set of cells of a raster of `raster_cells` cells, with the position of each in the set: the
/// ascending cells, and a bit per raster cell with the count of set cells before each 64-cell
/// word (a rank structure: a raster-sized map of u32 positions would be about 20 times larger,
/// and a set is built once per frame).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct CellSet {
    /// Row-major raster indices, ascending.
    cells: Vec<u32>,
    /// Bit `i % 64` of word `i / 64`: cell `i` is in the set.
    bits: Vec<u64>,
    /// Per word, the number of set cells in the words before it.
    ranks: Vec<u32>,
    raster_cells: usize,
}

/// Bit `b` of the word is `flags[b]` (at most 64 flags). Eight flags at a time: a `bool` is the
/// byte 0 or 1, so the eight bytes read as a little-endian word, times the multiplier with byte
/// `k` equal to `1 << (7 - k)`, gather bit 0 of byte `b` into bit `56 + b` without carries.
fn bit_word(flags: &[bool]) -> u64 {
    const GATHER: u64 = 0x0102_0408_1020_4080;
    let mut word = 0u64;
    let eights = flags.chunks_exact(8);
    let tail = eights.remainder();
    for (k, eight) in eights.enumerate() {
        let bytes = u64::from_le_bytes(std::array::from_fn(|b| u8::from(eight[b])));
        word |= (bytes.wrapping_mul(GATHER) >> 56) << (8 * k);
    }
    let done = flags.len() - tail.len();
    tail.iter().enumerate().fold(word, |w, (b, &flag)| w | u64::from(flag) << (done + b))
}

impl CellSet {
    /// The cells where `mask` is true.
    pub fn from_mask(mask: &[bool]) -> Self {
        let words = mask.len().div_ceil(64);
        let (mut bits, mut ranks) = (Vec::with_capacity(words), Vec::with_capacity(words));
        let mut count = 0u32;
        for chunk in mask.chunks(64) {
            let word = bit_word(chunk);
            bits.push(word);
            ranks.push(count);
            count += word.count_ones();
        }
        let mut cells = Vec::with_capacity(count as usize);
        for (w, &word) in bits.iter().enumerate() {
            let mut rest = word;
            while rest != 0 {
                cells.push((w * 64) as u32 + rest.trailing_zeros());
                rest &= rest - 1;
            }
        }
        Self { cells, bits, ranks, raster_cells: mask.len() }
    }

    /// The empty set of a raster of `raster_cells` cells.
    pub fn empty(raster_cells: usize) -> Self {
        let words = raster_cells.div_ceil(64);
        Self { cells: Vec::new(), bits: vec![0; words], ranks: vec![0; words], raster_cells }
    }

    /// The cells, ascending.
    #[inline]
    pub fn cells(&self) -> &[u32] {
        &self.cells
    }

    #[inline]
    pub fn contains(&self, cell: usize) -> bool {
        self.bits.get(cell / 64).is_some_and(|&word| word >> (cell % 64) & 1 == 1)
    }

    /// The position of `cell` in [`CellSet::cells`], if it is in the set.
    #[inline]
    pub fn position(&self, cell: usize) -> Option<usize> {
        let (w, b) = (cell / 64, cell % 64);
        let word = *self.bits.get(w)?;
        if word >> b & 1 == 0 {
            return None;
        }
        let before = (word & ((1u64 << b) - 1)).count_ones();
        self.ranks.get(w).map(|&rank| (rank + before) as usize)
    }

    #[inline]
    pub fn len(&self) -> usize {
        self.cells.len()
    }

    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }

    /// Size of the raster the set is a subset of.
    #[inline]
    pub fn raster_cells(&self) -> usize {
        self.raster_cells
    }
}

/// What a [`CellValues`] holds off its cell set.
#[derive(Debug, Clone)]
pub enum Background<T> {
    /// The same value everywhere.
    Uniform(T),
    /// A raster (`width` values per cell) shared by several rows.
    Shared(Arc<Vec<T>>),
}

/// A raster of `width` values per cell: `background`, with `values` on the cells of `cells`.
#[derive(Debug, Clone)]
pub struct CellValues<T> {
    background: Background<T>,
    cells: Arc<CellSet>,
    /// Shared, so that rasters with equal values (slots of a frame with one goal cell) hold one
    /// buffer, and a consumer can tell them apart from merely equal ones by pointer.
    values: Arc<Vec<T>>,
    width: usize,
}

impl<T: Copy> CellValues<T> {
    /// Checks that `values` has `width` values per cell of `cells` and a shared background
    /// `width` per raster cell.
    pub fn new(background: Background<T>, cells: Arc<CellSet>, values: Vec<T>, width: usize) -> Result<Self, SchemaError> {
        Self::new_shared(background, cells, Arc::new(values), width)
    }

    /// [`CellValues::new`] with values that other rasters may hold too.
    pub fn new_shared(background: Background<T>, cells: Arc<CellSet>, values: Arc<Vec<T>>, width: usize) -> Result<Self, SchemaError> {
        let shape_ok = width > 0
            && values.len() == width * cells.len()
            && match &background {
                Background::Uniform(_) => true,
                Background::Shared(b) => b.len() == width * cells.raster_cells(),
            };
        if !shape_ok {
            return Err(SchemaError::Invalid(format!(
                "cell values: {} values of width {width} on {} of {} cells do not fit",
                values.len(),
                cells.len(),
                cells.raster_cells()
            )));
        }
        Ok(Self { background, cells, values, width })
    }

    /// `fill` everywhere but on `cells`, which hold `values` (one per cell).
    pub fn on_cells(fill: T, cells: &Arc<CellSet>, values: Vec<T>) -> Result<Self, SchemaError> {
        Self::new(Background::Uniform(fill), cells.clone(), values, 1)
    }

    /// [`CellValues::on_cells`] with values that other rasters may hold too.
    pub fn on_cells_shared(fill: T, cells: &Arc<CellSet>, values: Arc<Vec<T>>) -> Result<Self, SchemaError> {
        Self::new_shared(Background::Uniform(fill), cells.clone(), values, 1)
    }

    /// A dense raster as it is (its own background, on no cells); `width` must divide its length.
    pub fn dense(raster: Vec<T>, width: usize) -> Result<Self, SchemaError> {
        let cells = Arc::new(CellSet::empty(raster.len() / width.max(1)));
        Self::new(Background::Shared(Arc::new(raster)), cells, Vec::new(), width)
    }

    /// `dense` on the cells of `cells`, `fill` elsewhere (which `dense` must hold there: the
    /// error names `column` and the first cell that does not).
    pub fn compact(dense: &[T], cells: Arc<CellSet>, fill: T, column: &str) -> Result<Self, SchemaError>
    where
        T: PartialEq + std::fmt::Debug,
    {
        if dense.len() != cells.raster_cells() {
            return Err(SchemaError::Shape { column: column.to_string(), expected: cells.raster_cells(), got: dense.len() });
        }
        if let Some(i) = dense.iter().enumerate().position(|(i, &x)| x != fill && !cells.contains(i)) {
            return Err(SchemaError::Invalid(format!("{column}: cell {i} holds {:?} where {fill:?} is expected", dense[i])));
        }
        let values = Arc::new(cells.cells().iter().map(|&c| dense[c as usize]).collect());
        Ok(Self { background: Background::Uniform(fill), cells, values, width: 1 })
    }

    /// Values per cell.
    #[inline]
    pub fn width(&self) -> usize {
        self.width
    }

    /// The cells with their own values.
    pub fn cells(&self) -> &Arc<CellSet> {
        &self.cells
    }

    /// The values on the cells, `width` per cell in the set's order.
    #[inline]
    pub fn values(&self) -> &[T] {
        &self.values
    }

    /// The buffer of [`CellValues::values`], which rasters made from one computation share.
    pub fn shared_values(&self) -> &Arc<Vec<T>> {
        &self.values
    }

    /// Length of the dense raster.
    pub fn len(&self) -> usize {
        self.width * self.cells.raster_cells()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Value `k` of raster cell `cell`.
    ///
    /// # Panics
    /// Out of range (`cell` beyond the raster or `k` beyond the width), like indexing the dense
    /// raster.
    #[inline]
    pub fn at(&self, cell: usize, k: usize) -> T {
        assert!(cell < self.cells.raster_cells() && k < self.width, "cell {cell} value {k} out of range");
        match self.cells.position(cell) {
            Some(p) => self.values[p * self.width + k],
            None => match &self.background {
                Background::Uniform(x) => *x,
                Background::Shared(b) => b[cell * self.width + k],
            },
        }
    }

    /// The value at index `i` of the dense raster.
    #[inline]
    pub fn get(&self, i: usize) -> T {
        self.at(i / self.width, i % self.width)
    }

    /// What the raster holds off the cell set.
    pub fn background(&self) -> &Background<T> {
        &self.background
    }

    /// The dense raster.
    pub fn to_dense(&self) -> Vec<T> {
        let mut out = match &self.background {
            Background::Uniform(x) => vec![*x; self.len()],
            Background::Shared(b) => b.to_vec(),
        };
        for (&cell, v) in self.cells.cells().iter().zip(self.values.chunks_exact(self.width)) {
            let start = cell as usize * self.width;
            out[start..start + self.width].copy_from_slice(v);
        }
        out
    }
}

impl<T: Copy + PartialEq> PartialEq for CellValues<T> {
    fn eq(&self, other: &Self) -> bool {
        self.width == other.width && self.len() == other.len() && self.to_dense() == other.to_dense()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set(mask: &[u8]) -> Arc<CellSet> {
        Arc::new(CellSet::from_mask(&mask.iter().map(|&m| m == 1).collect::<Vec<_>>()))
    }

    #[test]
    fn a_cell_set_knows_its_positions() {
        let s = set(&[0, 1, 1, 0, 1]);
        assert_eq!(s.cells(), &[1, 2, 4]);
        assert_eq!((0..6).map(|c| s.position(c)).collect::<Vec<_>>(), [None, Some(0), Some(1), None, Some(2), None]);
        assert_eq!((0..6).map(|c| s.contains(c)).collect::<Vec<_>>(), [false, true, true, false, true, false]);
        assert_eq!((s.len(), s.raster_cells()), (3, 5));
        assert!(CellSet::empty(4).is_empty());
    }

    /// Positions across many 64-cell words agree with counting the mask, on and off the set.
    #[test]
    fn positions_over_many_words_count_the_mask() {
        for n in [0usize, 1, 63, 64, 65, 200, 1000] {
            let mask: Vec<bool> = (0..n).map(|i| (i * 7 + i / 5) % 3 == 0 || i % 64 == 63).collect();
            let s = CellSet::from_mask(&mask);
            let want_cells: Vec<u32> = (0..n as u32).filter(|&i| mask[i as usize]).collect();
            assert_eq!(s.cells(), want_cells.as_slice());
            for i in 0..n + 70 {
                let want = mask.get(i).copied().unwrap_or(false).then(|| mask[..i].iter().filter(|&&m| m).count());
                assert_eq!(s.position(i), want, "n {n} cell {i}");
                assert_eq!(s.contains(i), want.is_some());
            }
            assert_eq!(s, CellSet::from_mask(&mask));
            assert_eq!(CellSet::empty(n), CellSet::from_mask(&vec![false; n]));
        }
    }

    #[test]
    fn bit_words_hold_the_flags_in_order() {
        for n in 0..=64usize {
            for seed in 0..40u64 {
                let flags: Vec<bool> =
                    (0..n).map(|i| (seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> (i % 61)) & 1 == 1 || seed == 1).collect();
                let want = flags.iter().enumerate().fold(0u64, |w, (b, &f)| w | u64::from(f) << b);
                assert_eq!(bit_word(&flags), want, "n {n} seed {seed}");
            }
        }
    }

    #[test]
    fn compact_and_dense_round_trip() {
        let dense = vec![9.0, 1.0, 2.0, 9.0, 3.0];
        let v = CellValues::compact(&dense, set(&[0, 1, 1, 0, 1]), 9.0f32, "x").unwrap();
        assert_eq!(v.values(), &[1.0, 2.0, 3.0]);
        assert_eq!(v.to_dense(), dense);
        assert_eq!((0..5).map(|i| v.get(i)).collect::<Vec<_>>(), dense);
        assert_eq!(v, CellValues::dense(dense.clone(), 1).unwrap());
        assert!(CellValues::dense(dense.clone(), 2).is_err() && CellValues::dense(dense.clone(), 0).is_err());
        let err = CellValues::compact(&dense, set(&[1, 1, 1, 0, 0]), 9.0f32, "x").unwrap_err();
        assert!(err.to_string().contains("x: cell 4 holds 3.0"), "{err}");
        assert!(CellValues::compact(&dense, set(&[1, 1]), 9.0f32, "x").is_err());
    }

    #[test]
    fn a_shared_background_with_two_values_per_cell() {
        let background = Arc::new((0..8).map(|x| x as f32).collect::<Vec<f32>>());
        let v = CellValues::new(Background::Shared(background.clone()), set(&[0, 0, 1, 0]), vec![-1.0, -2.0], 2).unwrap();
        assert_eq!(v.to_dense(), [0.0, 1.0, 2.0, 3.0, -1.0, -2.0, 6.0, 7.0]);
        assert_eq!((v.at(2, 1), v.at(3, 0), v.len()), (-2.0, 6.0, 8));
        assert!(CellValues::new(Background::Shared(background), set(&[0, 1, 1, 0]), vec![-1.0, -2.0], 2).is_err());
        assert!(CellValues::new(Background::Uniform(0.0), set(&[0, 1]), vec![1.0], 0).is_err());
    }

    #[test]
    #[should_panic(expected = "out of range")]
    fn a_cell_beyond_the_raster_panics_as_indexing_would() {
        let v = CellValues::on_cells(255u8, &set(&[0, 1]), vec![3]).unwrap();
        let _ = v.at(2, 0);
    }
}
