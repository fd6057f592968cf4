//! A synthetic scene: its levels (storeys, one grid each, all with the same grid geometry, floors
//! in increasing height), its regions and objects, and its export to `semantic.json`.
//!
//! Ids are dense and 1-based: region `r` is `regions[r - 1]`, object `o` is `objects[o - 1]`.
//! Every region lies on one level and owns three objects (its floor, its walls, its ceiling,
//! categories "floor", "wall", "ceiling"), so that what a semantic image shows always maps to a
//! region. A staircase is an object of category "stairs" whose cells are the treads.

use cofls_bundle::semantic::{Aabb, SceneSemantics, SemanticObject, SemanticRegion};

use crate::grid::{CellRect, Grid};
use crate::palette;

/// Ceiling height above a level's floor.
pub(crate) const CEILING_M: f64 = 2.6;
/// Thickness of the slab between a ceiling and the floor above it.
pub(crate) const SLAB_M: f64 = 0.2;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum ObjectKind {
    Floor,
    Wall,
    Ceiling,
    Furniture,
    Stairs,
}

#[derive(Debug, Clone)]
pub(crate) struct RegionInfo {
    pub id: u16,
    pub level: usize,
    pub category: String,
    pub floor_obj: u16,
    pub wall_obj: u16,
    pub ceiling_obj: u16,
}

#[derive(Debug, Clone)]
pub(crate) struct ObjectInfo {
    pub id: u16,
    pub category: String,
    pub region: u16,
    pub kind: ObjectKind,
    /// Base colour in 0..=1, before shading.
    pub rgb: [f32; 3],
    /// Vertical extent above the level's floor (furniture and stairs; structure uses the cells).
    pub bottom_m: f64,
    pub top_m: f64,
}

/// One storey.
#[derive(Debug, Clone)]
pub(crate) struct Level {
    pub grid: Grid,
    /// World Y of the floor.
    pub floor_y: f64,
}

#[derive(Debug, Clone)]
pub(crate) struct Scene {
    pub name: String,
    /// Floors in increasing height, at least one.
    pub levels: Vec<Level>,
    pub ceiling_m: f64,
    pub regions: Vec<RegionInfo>,
    pub objects: Vec<ObjectInfo>,
}

/// Too many objects for 16-bit semantic ids.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct IdsExhausted;

impl Scene {
    /// A one-level scene.
    pub(crate) fn new(name: &str, grid: Grid, floor_y: f64) -> Self {
        Self {
            name: name.to_string(),
            levels: vec![Level { grid, floor_y }],
            ceiling_m: CEILING_M,
            regions: Vec::new(),
            objects: Vec::new(),
        }
    }

    /// Adds a level (empty, same grid geometry) with its floor at `floor_y`; returns its index.
    pub(crate) fn add_level(&mut self, floor_y: f64) -> usize {
        let g = &self.levels[0].grid;
        let grid = Grid::new(g.nx, g.nz, g.origin_x, g.origin_z, g.cell_m);
        self.levels.push(Level { grid, floor_y });
        self.levels.len() - 1
    }

    /// The grid geometry every level shares (level 0's grid).
    pub(crate) fn geometry(&self) -> &Grid {
        &self.levels[0].grid
    }

    pub(crate) fn grid(&self, level: usize) -> &Grid {
        &self.levels[level].grid
    }

    pub(crate) fn grid_mut(&mut self, level: usize) -> &mut Grid {
        &mut self.levels[level].grid
    }

    pub(crate) fn region(&self, id: u16) -> Option<&RegionInfo> {
        id.checked_sub(1).and_then(|k| self.regions.get(usize::from(k)))
    }

    pub(crate) fn object(&self, id: u16) -> Option<&ObjectInfo> {
        id.checked_sub(1).and_then(|k| self.objects.get(usize::from(k)))
    }

    fn push_object(
        &mut self,
        category: &str,
        region: u16,
        kind: ObjectKind,
        rgb: [f32; 3],
        extent_m: [f64; 2],
    ) -> Result<u16, IdsExhausted> {
        let id = u16::try_from(self.objects.len() + 1).map_err(|_| IdsExhausted)?;
        self.objects.push(ObjectInfo { id, category: category.to_string(), region, kind, rgb, bottom_m: extent_m[0], top_m: extent_m[1] });
        Ok(id)
    }

    /// Adds a region on `level` with its floor, wall and ceiling objects; returns its id.
    pub(crate) fn add_region(&mut self, category: &str, level: usize) -> Result<u16, IdsExhausted> {
        let id = u16::try_from(self.regions.len() + 1).map_err(|_| IdsExhausted)?;
        let (floor_rgb, wall_rgb) = structure_colours(category, id);
        let ceiling = self.ceiling_m;
        let floor_obj = self.push_object("floor", id, ObjectKind::Floor, floor_rgb, [0.0, 0.0])?;
        let wall_obj = self.push_object("wall", id, ObjectKind::Wall, wall_rgb, [0.0, ceiling])?;
        let ceiling_obj = self.push_object("ceiling", id, ObjectKind::Ceiling, palette::category_rgb("ceiling"), [ceiling, ceiling])?;
        self.regions.push(RegionInfo { id, level, category: category.to_string(), floor_obj, wall_obj, ceiling_obj });
        Ok(id)
    }

    /// Adds a staircase object of `region` rising `rise_m` above its level's floor.
    pub(crate) fn add_stairs(&mut self, region: u16, rise_m: f64) -> Result<u16, IdsExhausted> {
        let rgb = jitter(palette::category_rgb("stairs"), self.objects.len() as u32);
        self.push_object("stairs", region, ObjectKind::Stairs, rgb, [0.0, rise_m])
    }

    /// Adds a furniture box over `rect` of `level` from `bottom_m` to `top_m` above the floor,
    /// overwriting the solids of those cells (callers check that the cells are free).
    pub(crate) fn add_furniture(
        &mut self,
        level: usize,
        category: &str,
        region: u16,
        rect: CellRect,
        extent_m: [f64; 2],
    ) -> Result<u16, IdsExhausted> {
        let rgb = jitter(palette::category_rgb(category), self.objects.len() as u32);
        let id = self.push_object(category, region, ObjectKind::Furniture, rgb, extent_m)?;
        let grid = self.grid_mut(level);
        for (i, j) in rect.cells() {
            let c = grid.cell_mut(i, j);
            c.solid = id;
            c.bottom_m = extent_m[0] as f32;
            c.top_m = extent_m[1] as f32;
        }
        Ok(id)
    }

    /// Takes out the furniture added last, over `rect` of `level` (placed only on empty cells,
    /// so the cells become empty again).
    pub(crate) fn remove_last_furniture(&mut self, level: usize, rect: CellRect) {
        if self.objects.last().is_some_and(|o| o.kind == ObjectKind::Furniture) {
            self.objects.pop();
            let grid = self.grid_mut(level);
            for (i, j) in rect.cells() {
                let c = grid.cell_mut(i, j);
                (c.solid, c.bottom_m, c.top_m) = (0, 0.0, 0.0);
            }
        }
    }

    /// Makes cell (i, j) of `level` a wall of its region from `bottom_m` to the ceiling.
    pub(crate) fn set_wall(&mut self, level: usize, i: usize, j: usize, bottom_m: f64) {
        self.set_wall_extent(level, i, j, [bottom_m, self.ceiling_m]);
    }

    /// Makes cell (i, j) of `level` a wall of its region over `extent_m`.
    pub(crate) fn set_wall_extent(&mut self, level: usize, i: usize, j: usize, extent_m: [f64; 2]) {
        let region = self.grid(level).cell(i, j).region;
        let Some(wall) = self.region(region).map(|r| r.wall_obj) else {
            return;
        };
        let c = self.grid_mut(level).cell_mut(i, j);
        c.solid = wall;
        c.bottom_m = extent_m[0] as f32;
        c.top_m = extent_m[1] as f32;
    }

    /// The `semantic.json` content: AABBs in the world frame from the cells each id covers.
    pub(crate) fn semantics(&self) -> SceneSemantics {
        let g = self.geometry();
        let mut region_box = vec![CellBox::EMPTY; self.regions.len()];
        let mut object_box = vec![CellBox::EMPTY; self.objects.len()];
        let mut stair_rise = vec![0.0f64; self.objects.len()];
        for level in &self.levels {
            let lg = &level.grid;
            for j in 0..g.nz {
                for i in 0..g.nx {
                    let c = lg.cell(i, j);
                    if let Some(b) = usize::from(c.region).checked_sub(1).and_then(|k| region_box.get_mut(k)) {
                        b.add(i, j);
                    }
                    if let Some(b) = usize::from(c.solid).checked_sub(1).and_then(|k| object_box.get_mut(k)) {
                        b.add(i, j);
                    }
                    if let Some(k) = usize::from(c.floor_obj).checked_sub(1) {
                        if let Some(b) = object_box.get_mut(k) {
                            b.add(i, j);
                            stair_rise[k] = stair_rise[k].max(f64::from(c.tread_m));
                        }
                    }
                }
            }
        }
        let level_y = |region: u16| self.region(region).map_or(self.levels[0].floor_y, |r| self.levels[r.level].floor_y);
        let regions = self
            .regions
            .iter()
            .zip(&region_box)
            .map(|(r, b)| SemanticRegion {
                id: u32::from(r.id),
                category: r.category.clone(),
                aabb: b.aabb(g, self.levels[r.level].floor_y, [0.0, self.ceiling_m]),
            })
            .collect();
        let objects = self
            .objects
            .iter()
            .zip(&object_box)
            .zip(&stair_rise)
            .map(|((o, b), &rise)| {
                let region_cells = usize::from(o.region).checked_sub(1).and_then(|k| region_box.get(k)).copied().unwrap_or(CellBox::EMPTY);
                let (cells, extent) = match o.kind {
                    ObjectKind::Floor => (region_cells, [0.0, 0.0]),
                    ObjectKind::Ceiling => (region_cells, [self.ceiling_m, self.ceiling_m]),
                    ObjectKind::Wall => (if b.is_empty() { region_cells } else { *b }, [0.0, self.ceiling_m]),
                    ObjectKind::Furniture => (*b, [o.bottom_m, o.top_m]),
                    ObjectKind::Stairs => (*b, [0.0, rise]),
                };
                SemanticObject {
                    id: u32::from(o.id),
                    category: o.category.clone(),
                    region: (o.region != 0).then_some(u32::from(o.region)),
                    aabb: cells.aabb(g, level_y(o.region), extent),
                }
            })
            .collect();
        SceneSemantics { objects, regions }
    }
}

/// Bounding box of a set of cells, inclusive cell indices.
#[derive(Debug, Clone, Copy, PartialEq)]
struct CellBox {
    lo: [usize; 2],
    hi: [usize; 2],
}

impl CellBox {
    const EMPTY: CellBox = CellBox { lo: [usize::MAX; 2], hi: [0; 2] };

    fn is_empty(&self) -> bool {
        self.lo[0] > self.hi[0]
    }

    fn add(&mut self, i: usize, j: usize) {
        self.lo = [self.lo[0].min(i), self.lo[1].min(j)];
        self.hi = [self.hi[0].max(i), self.hi[1].max(j)];
    }

    fn aabb(&self, g: &Grid, floor_y: f64, extent_m: [f64; 2]) -> Aabb {
        let (lo, hi) = if self.is_empty() {
            ([0.0, 0.0], [0.0, 0.0])
        } else {
            (g.corner(self.lo[0], self.lo[1]), g.corner(self.hi[0] + 1, self.hi[1] + 1))
        };
        Aabb {
            center: [0.5 * (lo[0] + hi[0]), floor_y + 0.5 * (extent_m[0] + extent_m[1]), 0.5 * (lo[1] + hi[1])],
            size: [hi[0] - lo[0], extent_m[1] - extent_m[0], hi[1] - lo[1]],
        }
    }
}

/// Floor and wall colours of a region: the mpcat40 floor/wall colours blended with a tint per
/// region kind, so that a person can tell rooms apart in the RGB.
fn structure_colours(category: &str, region: u16) -> ([f32; 3], [f32; 3]) {
    let tint: [f32; 3] = match palette::region_words(category) {
        "bedroom" => [0.80, 0.62, 0.52],
        "bathroom" => [0.78, 0.86, 0.92],
        "kitchen" => [0.85, 0.82, 0.70],
        "living room" | "family room" => [0.66, 0.50, 0.36],
        "dining room" => [0.60, 0.44, 0.32],
        "office" => [0.55, 0.58, 0.62],
        "hallway" | "entryway" => [0.72, 0.68, 0.60],
        _ => [0.65, 0.65, 0.65],
    };
    let floor = blend(palette::category_rgb("floor"), tint, 0.55);
    let wall = jitter(blend(palette::category_rgb("wall"), [tint[0] * 1.2, tint[1] * 1.2, tint[2] * 1.2], 0.3), u32::from(region));
    (floor, wall)
}

fn blend(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    [0, 1, 2].map(|k| (a[k] * (1.0 - t) + b[k] * t).clamp(0.0, 1.0))
}

/// A small deterministic brightness change so that neighbouring objects of one colour differ.
fn jitter(rgb: [f32; 3], salt: u32) -> [f32; 3] {
    let f = 0.9 + 0.2 * ((salt.wrapping_mul(2_654_435_761) >> 24) as f32 / 255.0);
    rgb.map(|c| (c * f).clamp(0.0, 1.0))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn semantics_cover_regions_and_objects_with_world_boxes() {
        let mut s = Scene::new("t", Grid::new(20, 10, -1.0, 2.0, 0.1), 0.5);
        let r = s.add_region("family room/lounge", 0).unwrap();
        for j in 0..10 {
            for i in 0..20 {
                s.grid_mut(0).cell_mut(i, j).region = r;
            }
        }
        s.set_wall(0, 0, 0, 0.0);
        let sofa = s.add_furniture(0, "sofa", r, CellRect { i0: 2, j0: 3, i1: 6, j1: 5 }, [0.0, 0.8]).unwrap();
        let sem = s.semantics();
        sem.validate().unwrap();
        assert_eq!(sem.objects.len(), 4);
        assert_eq!(sem.regions[0].category, "family room/lounge");
        let o = sem.objects.iter().find(|o| o.id == u32::from(sofa)).unwrap();
        assert_eq!(o.region, Some(u32::from(r)));
        let (lo, hi) = (o.aabb.min(), o.aabb.max());
        assert!((lo[0] + 0.8).abs() < 1e-9 && (hi[0] + 0.4).abs() < 1e-9, "{lo:?} {hi:?}");
        assert!((lo[1] - 0.5).abs() < 1e-9 && (hi[1] - 1.3).abs() < 1e-9);
        assert!((lo[2] - 2.3).abs() < 1e-9 && (hi[2] - 2.5).abs() < 1e-9);
        let floor = sem.objects.iter().find(|o| o.category == "floor").unwrap();
        assert!((floor.aabb.size[0] - 2.0).abs() < 1e-9 && floor.aabb.center[1] == 0.5);
    }
}
