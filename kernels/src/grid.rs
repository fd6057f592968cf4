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
/// Scanline fill: each maximal run of reachable cells of a row is marked in one pass, and the
/// rows above and below are searched over the run widened by one cell on each side (diagonal
/// moves), so the work is a few operations per cell plus a stack entry per run, instead of eight
/// neighbour tests per cell.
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
    // Pending searches: row, and the column range [lo, hi] in which to look for runs.
    let mut stack: Vec<(usize, usize, usize)> = Vec::with_capacity(64);
    let (r0, c0) = (start / cols, start % cols);
    stack.push((r0, c0, c0));
    let mut count = 0;
    while let Some((r, lo, hi)) = stack.pop() {
        let row_passable = &passable[r * cols..(r + 1) * cols];
        let row_out = &mut out[r * cols..(r + 1) * cols];
        let mut c = lo;
        while c <= hi {
            if !row_passable[c] || row_out[c] {
                c += 1;
                continue;
            }
            // A new run through c: widen it to both sides, mark it.
            let mut first = c;
            while first > 0 && row_passable[first - 1] && !row_out[first - 1] {
                first -= 1;
            }
            let mut last = c;
            while last + 1 < cols && row_passable[last + 1] && !row_out[last + 1] {
                last += 1;
            }
            row_out[first..=last].fill(true);
            count += last + 1 - first;
            let (wide_lo, wide_hi) = (first.saturating_sub(1), (last + 1).min(cols - 1));
            if r > 0 {
                stack.push((r - 1, wide_lo, wide_hi));
            }
            if r + 1 < rows {
                stack.push((r + 1, wide_lo, wide_hi));
            }
            c = last + 2;
        }
    }
    count
}

/// 3x3 (8-neighbour) binary dilation: `out[i]` is true when `mask` is true at `i` or at one of its
/// in-grid neighbours.
///
/// Separable, without a scratch grid: a vertical 3-tall OR of the rows into `out`, then a
/// horizontal 3-wide OR of each row in place (through one row buffer); both loops are
/// branch-free, so they vectorise.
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
    for r in 0..rows {
        let dst = &mut out[r * cols..(r + 1) * cols];
        let (above, below) = (r.saturating_sub(1), (r + 1).min(rows - 1));
        let (a, m, b) = (&mask[above * cols..(above + 1) * cols], &mask[r * cols..(r + 1) * cols], &mask[below * cols..(below + 1) * cols]);
        for (((d, &x), &y), &z) in dst.iter_mut().zip(a).zip(m).zip(b) {
            *d = x | y | z;
        }
    }
    let mut row = vec![false; cols];
    for dst in out.chunks_exact_mut(cols) {
        row.copy_from_slice(dst);
        dilate_row3(&row, dst);
    }
}

/// `dst[c] = src[c-1] | src[c] | src[c+1]` within the row (`dst.len() == src.len()`).
fn dilate_row3(src: &[bool], dst: &mut [bool]) {
    let n = src.len();
    if n < 2 {
        dst.copy_from_slice(src);
        return;
    }
    dst[0] = src[0] | src[1];
    dst[n - 1] = src[n - 2] | src[n - 1];
    for (((d, &l), &m), &r) in dst[1..n - 1].iter_mut().zip(&src[..n - 2]).zip(&src[1..n - 1]).zip(&src[2..]) {
        *d = l | m | r;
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
                // Stale `true`s: every cell must be written, not only the dilated ones.
                let mut out = vec![true; rows * cols];
                dilate8(&mask, rows, cols, &mut out);
                assert_eq!(out, reference_dilation(&mask, rows, cols), "{rows}x{cols}");
            }
        }
    }
}
