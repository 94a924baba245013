//! Rectangles of pixels: render tiles, crops, and the parts that `rt merge` assembles.

/// A rectangle of pixels: columns `x0..x1`, rows `y0..y1`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct PixelRect {
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

impl PixelRect {
    pub fn width(&self) -> u32 {
        self.x1 - self.x0
    }

    pub fn height(&self) -> u32 {
        self.y1 - self.y0
    }

    pub fn pixel_count(&self) -> usize {
        self.width() as usize * self.height() as usize
    }
}

/// Splits a `width × height` image into tiles of `size × size` pixels, row by row.
pub fn tiles(width: u32, height: u32, size: u32) -> Vec<PixelRect> {
    let mut out = Vec::new();
    for y0 in (0..height).step_by(size as usize) {
        for x0 in (0..width).step_by(size as usize) {
            out.push(PixelRect { x0, y0, x1: (x0 + size).min(width), y1: (y0 + size).min(height) });
        }
    }
    out
}

/// The tiles of [`tiles`]`(width, height, size)` clipped to `region`, those left empty dropped:
/// what a partial image (`--tile`, `--crop`) renders, in the full image's grid.
pub fn tiles_in(width: u32, height: u32, size: u32, region: &PixelRect) -> Vec<PixelRect> {
    tiles(width, height, size)
        .into_iter()
        .filter_map(|t| {
            let c = PixelRect {
                x0: t.x0.max(region.x0),
                y0: t.y0.max(region.y0),
                x1: t.x1.min(region.x1),
                y1: t.y1.min(region.y1),
            };
            (c.x0 < c.x1 && c.y0 < c.y1).then_some(c)
        })
        .collect()
}

/// A row-major image of `region` that several threads fill at once, a tile each: tile `i` of the
/// list is written once, whole, by [`TileWriter::write`], which refuses a second write of it, so
/// no two threads write the same pixel and the tiles need no assembly afterwards.
///
/// Invariant (checked by [`TileWriter::new`]): every tile lies in `region` and in one cell of
/// the grid of `cell × cell` pixels from the image's origin, and no two tiles share a cell; so
/// the tiles are disjoint.
pub struct TileWriter<'a, T> {
    pixels: *mut T,
    region: PixelRect,
    tiles: &'a [PixelRect],
    written: Box<[std::sync::atomic::AtomicBool]>,
    _pixels: std::marker::PhantomData<&'a mut [T]>,
}

// SAFETY: a `TileWriter` hands out each tile's pixels to one `write` call only (`written`), and
// the tiles are disjoint, so threads sharing it write disjoint parts of a buffer it borrows
// mutably; `T: Send` lets the values move to those threads.
unsafe impl<T: Send> Sync for TileWriter<'_, T> {}

impl<'a, T: Copy> TileWriter<'a, T> {
    /// The writer of `tiles` into `pixels`, the row-major image of `region`. Panics unless
    /// `pixels` holds `region` and the tiles keep the invariant above.
    pub fn new(pixels: &'a mut [T], region: PixelRect, tiles: &'a [PixelRect], cell: u32) -> Self {
        assert_eq!(pixels.len(), region.pixel_count(), "the buffer holds the region");
        assert!(cell > 0, "a grid of cells of at least one pixel");
        let (cx0, cy0) = (region.x0 / cell, region.y0 / cell);
        let columns = (region.x1.div_ceil(cell) - cx0) as usize;
        let rows = (region.y1.div_ceil(cell) - cy0) as usize;
        let mut used = vec![false; columns * rows];
        for t in tiles {
            assert!(region.x0 <= t.x0 && t.x0 < t.x1 && t.x1 <= region.x1, "tile {t:?} within {region:?}");
            assert!(region.y0 <= t.y0 && t.y0 < t.y1 && t.y1 <= region.y1, "tile {t:?} within {region:?}");
            let (cx, cy) = (t.x0 / cell, t.y0 / cell);
            assert!((t.x1 - 1) / cell == cx && (t.y1 - 1) / cell == cy, "tile {t:?} in one cell");
            let c = (cy - cy0) as usize * columns + (cx - cx0) as usize;
            assert!(!used[c], "tile {t:?} alone in its cell");
            used[c] = true;
        }
        TileWriter {
            pixels: pixels.as_mut_ptr(),
            region,
            tiles,
            written: tiles.iter().map(|_| std::sync::atomic::AtomicBool::new(false)).collect(),
            _pixels: std::marker::PhantomData,
        }
    }

    /// Writes tile `index` from `src`, its pixels row-major. Panics if the tile was written
    /// before or `src` is not its size.
    pub fn write(&self, index: usize, src: &[T]) {
        let t = self.tiles[index];
        assert_eq!(src.len(), t.pixel_count(), "a whole tile");
        let first = self.written[index].swap(true, std::sync::atomic::Ordering::Relaxed);
        assert!(!first, "tile {index} written once");
        let (w, stride) = (t.width() as usize, self.region.width() as usize);
        for (row, line) in src.chunks_exact(w).enumerate() {
            let start =
                (t.y0 - self.region.y0) as usize * stride + row * stride + (t.x0 - self.region.x0) as usize;
            // SAFETY: `start..start + w` is one row of tile `index` inside the region (the
            // invariant), so inside the borrowed buffer; no other call writes this tile, and the
            // tiles are disjoint, so nothing else reads or writes these pixels meanwhile.
            unsafe { std::ptr::copy_nonoverlapping(line.as_ptr(), self.pixels.add(start), w) };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{PixelRect, TileWriter, tiles, tiles_in};

    #[test]
    fn tiles_written_at_once_make_the_image() {
        let region = PixelRect { x0: 3, y0: 5, x1: 45, y1: 30 };
        let grid = tiles_in(50, 40, 8, &region);
        let mut image = vec![(0u32, 0u32); region.pixel_count()];
        let writer = TileWriter::new(&mut image, region, &grid, 8);
        std::thread::scope(|s| {
            for half in [0, 1] {
                let (writer, grid) = (&writer, &grid);
                s.spawn(move || {
                    for (i, t) in grid.iter().enumerate().filter(|(i, _)| i % 2 == half) {
                        let px: Vec<(u32, u32)> =
                            (t.y0..t.y1).flat_map(|y| (t.x0..t.x1).map(move |x| (x, y))).collect();
                        writer.write(i, &px);
                    }
                });
            }
        });
        let want: Vec<(u32, u32)> =
            (region.y0..region.y1).flat_map(|y| (region.x0..region.x1).map(move |x| (x, y))).collect();
        assert_eq!(image, want);
    }

    #[test]
    #[should_panic(expected = "written once")]
    fn a_tile_is_written_once() {
        let region = PixelRect { x0: 0, y0: 0, x1: 4, y1: 4 };
        let grid = tiles(4, 4, 2);
        let mut image = vec![0u8; 16];
        let writer = TileWriter::new(&mut image, region, &grid, 2);
        writer.write(1, &[1; 4]);
        writer.write(1, &[2; 4]);
    }

    #[test]
    #[should_panic(expected = "alone in its cell")]
    fn overlapping_tiles_are_refused() {
        let region = PixelRect { x0: 0, y0: 0, x1: 4, y1: 4 };
        let grid = [PixelRect { x0: 0, y0: 0, x1: 2, y1: 2 }, PixelRect { x0: 1, y0: 1, x1: 2, y1: 2 }];
        let mut image = vec![0u8; 16];
        TileWriter::new(&mut image, region, &grid, 2);
    }

    #[test]
    #[should_panic(expected = "in one cell")]
    fn a_tile_across_cells_is_refused() {
        let region = PixelRect { x0: 0, y0: 0, x1: 4, y1: 4 };
        let grid = [PixelRect { x0: 1, y0: 0, x1: 3, y1: 2 }];
        let mut image = vec![0u8; 16];
        TileWriter::new(&mut image, region, &grid, 2);
    }
}
