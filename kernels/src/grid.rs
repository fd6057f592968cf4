//! Small 8-connected grid utilities.
//!
//! Inputs: row-major `rows x cols` boolean masks. Outputs: masks of the same shape written into
//! caller-provided slices (every cell is overwritten). Invariant: two cells are neighbours when
//! their rows and columns each differ by at most one (8-connectivity, no corner-cutting rule);
//! cells outside the grid do not exist (they are neither passable nor set).

/// 8-connected flood fill from `start` over passable cells; `out[i]` = reachable. Returns the
/// number of reachable cells. A `start` that is out of range or not passable reaches nothing
/// (returns 0, `out` all false).
///
/// # Panics
/// If a slice length differs from `rows * cols`.
pub fn reachable_from(passable: &[bool], rows: usize, cols: usize, start: usize, out: &mut [bool]) -> usize {
    let cells = rows * cols;
    assert_eq!(passable.len(), cells, "passable length");
    assert_eq!(out.len(), cells, "out length");
    out.fill(false);
    if start >= cells || !passable[start] {
        return 0;
    }
    let mut stack = vec![start];
    out[start] = true;
    let mut count = 1;
    while let Some(i) = stack.pop() {
        let (r, c) = (i / cols, i % cols);
        for nr in r.saturating_sub(1)..=(r + 1).min(rows - 1) {
            for nc in c.saturating_sub(1)..=(c + 1).min(cols - 1) {
                let j = nr * cols + nc;
                if passable[j] && !out[j] {
                    out[j] = true;
                    count += 1;
                    stack.push(j);
                }
            }
        }
    }
    count
}

/// 3x3 (8-neighbour) binary dilation: `out[i]` is true when `mask` is true at `i` or at one of its
/// in-grid neighbours.
///
/// # Panics
/// If a slice length differs from `rows * cols`.
pub fn dilate8(mask: &[bool], rows: usize, cols: usize, out: &mut [bool]) {
    let cells = rows * cols;
    assert_eq!(mask.len(), cells, "mask length");
    assert_eq!(out.len(), cells, "out length");
    if cells == 0 {
        return;
    }
    // Separable: a horizontal 3-wide OR per row, then a vertical 3-tall OR of those rows.
    let mut horizontal = vec![false; cells];
    for (src, dst) in mask.chunks_exact(cols).zip(horizontal.chunks_exact_mut(cols)) {
        dilate_row3(src, dst);
    }
    for r in 0..rows {
        let first = r.saturating_sub(1);
        let last = (r + 1).min(rows - 1);
        let dst = &mut out[r * cols..(r + 1) * cols];
        dst.copy_from_slice(&horizontal[first * cols..(first + 1) * cols]);
        for src_row in first + 1..=last {
            let src = &horizontal[src_row * cols..(src_row + 1) * cols];
            for (d, &s) in dst.iter_mut().zip(src) {
                *d |= s;
            }
        }
    }
}

/// `dst[c] = src[c-1] | src[c] | src[c+1]` within the row.
fn dilate_row3(src: &[bool], dst: &mut [bool]) {
    let n = src.len();
    for c in 0..n {
        let left = c > 0 && src[c - 1];
        let right = c + 1 < n && src[c + 1];
        dst[c] = left | src[c] | right;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_rng::SplitMix64;
    use std::collections::VecDeque;

    fn neighbours(i: usize, rows: usize, cols: usize) -> Vec<usize> {
        let (r, c) = ((i / cols) as i64, (i % cols) as i64);
        let mut out = Vec::new();
        for dr in -1..=1i64 {
            for dc in -1..=1i64 {
                let (nr, nc) = (r + dr, c + dc);
                if (dr, dc) != (0, 0) && nr >= 0 && nc >= 0 && nr < rows as i64 && nc < cols as i64 {
                    out.push(nr as usize * cols + nc as usize);
                }
            }
        }
        out
    }

    fn reference_bfs(passable: &[bool], rows: usize, cols: usize, start: usize) -> Vec<bool> {
        let mut seen = vec![false; rows * cols];
        if start >= rows * cols || !passable[start] {
            return seen;
        }
        let mut queue = VecDeque::from([start]);
        seen[start] = true;
        while let Some(i) = queue.pop_front() {
            for j in neighbours(i, rows, cols) {
                if passable[j] && !seen[j] {
                    seen[j] = true;
                    queue.push_back(j);
                }
            }
        }
        seen
    }

    fn reference_dilation(mask: &[bool], rows: usize, cols: usize) -> Vec<bool> {
        (0..rows * cols).map(|i| mask[i] || neighbours(i, rows, cols).into_iter().any(|j| mask[j])).collect()
    }

    const SIZES: [(usize, usize); 9] = [(1, 1), (1, 7), (6, 1), (2, 2), (5, 9), (16, 16), (23, 41), (40, 3), (31, 37)];

    #[test]
    fn flood_fill_matches_reference_bfs() {
        let mut rng = SplitMix64::new(11);
        for &(rows, cols) in &SIZES {
            for density in [0.0, 0.3, 0.45, 0.6, 0.8, 1.0] {
                for _ in 0..4 {
                    let passable: Vec<bool> = (0..rows * cols).map(|_| rng.chance(density)).collect();
                    let start = rng.below(rows * cols);
                    let mut out = vec![true; rows * cols];
                    let count = reachable_from(&passable, rows, cols, start, &mut out);
                    let want = reference_bfs(&passable, rows, cols, start);
                    assert_eq!(out, want, "{rows}x{cols} start {start}");
                    assert_eq!(count, want.iter().filter(|&&b| b).count());
                }
            }
        }
    }

    #[test]
    fn flood_fill_out_of_range_or_blocked_start_reaches_nothing() {
        let passable = [true, false, true, true];
        let mut out = [true; 4];
        assert_eq!(reachable_from(&passable, 2, 2, 1, &mut out), 0);
        assert_eq!(out, [false; 4]);
        assert_eq!(reachable_from(&passable, 2, 2, 9, &mut out), 0);
        // Diagonal moves connect (0,0) to (1,1) even though (0,1) is blocked.
        assert_eq!(reachable_from(&passable, 2, 2, 0, &mut out), 3);
    }

    #[test]
    fn dilation_matches_brute_force() {
        let mut rng = SplitMix64::new(12);
        for &(rows, cols) in &SIZES {
            for density in [0.0, 0.02, 0.1, 0.5, 1.0] {
                let mask: Vec<bool> = (0..rows * cols).map(|_| rng.chance(density)).collect();
                let mut out = vec![false; rows * cols];
                dilate8(&mask, rows, cols, &mut out);
                assert_eq!(out, reference_dilation(&mask, rows, cols), "{rows}x{cols}");
            }
        }
    }
}
