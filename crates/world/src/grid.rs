//! A uniform 2-D grid over the xy-plane holding the static prisms, walked with a DDA: the
//! any-origin ray kernel and the nearest-surface search.
//!
//! Every prism is listed in each cell its footprint's axis-aligned bounds overlap, with its
//! kernel data copied into the cell's list so that a cell's prisms lie next to each other in
//! memory. A ray visits cells in the order it crosses them and stops at the first cell it
//! leaves after its best hit: prisms listed only in later cells can only be entered later.

use crate::prism::{Prism, PrismKernel};

/// Most cells along one axis; larger worlds get larger cells.
const MAX_CELLS_PER_AXIS: usize = 1024;
/// Prisms listed per cell the grid aims at.
const ENTRIES_PER_CELL: f32 = 4.0;

/// A prism in a cell list: its kernel data and its footprint's squared circumradius.
#[derive(Debug, Clone, Copy)]
struct GridEntry {
    k: PrismKernel,
    radius_sq: f32,
}

impl From<&Prism> for GridEntry {
    fn from(p: &Prism) -> Self {
        let k = PrismKernel::from(p);
        // Slightly enlarged so float32 rounding never rejects a ray that touches the box.
        let radius_sq = (k.hx * k.hx + k.hy * k.hy) * (1.0 + 1e-4) + 1e-8;
        Self { k, radius_sq }
    }
}

#[derive(Debug, Clone)]
pub(crate) struct UniformGrid {
    x0: f32,
    y0: f32,
    cell: f32,
    inv_cell: f32,
    nx: usize,
    ny: usize,
    /// CSR offsets into `entries`, nx * ny + 1 of them, cell (i, j) at j * nx + i.
    offsets: Vec<u32>,
    entries: Vec<GridEntry>,
    /// Every prism once, for points far outside the grid.
    all: Vec<PrismKernel>,
    /// The z span of all prisms: rays outside it in z cannot hit any.
    z_min: f32,
    z_max: f32,
}

impl UniformGrid {
    /// Build over `prisms` (validated). An empty list gives a grid with no cells.
    pub fn new(prisms: &[Prism]) -> Self {
        if prisms.is_empty() {
            return Self {
                x0: 0.0,
                y0: 0.0,
                cell: 1.0,
                inv_cell: 1.0,
                nx: 0,
                ny: 0,
                offsets: vec![0],
                entries: Vec::new(),
                all: Vec::new(),
                z_min: f32::INFINITY,
                z_max: f32::NEG_INFINITY,
            };
        }
        let mut b = [
            f32::INFINITY,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NEG_INFINITY,
        ];
        let (mut z_min, mut z_max) = (f32::INFINITY, f32::NEG_INFINITY);
        let mut diag_sum = 0.0f64;
        for p in prisms {
            let a = p.footprint_aabb();
            b[0] = b[0].min(a[0]);
            b[1] = b[1].min(a[1]);
            b[2] = b[2].max(a[2]);
            b[3] = b[3].max(a[3]);
            let (lo, hi) = p.z_span();
            z_min = z_min.min(lo);
            z_max = z_max.max(hi);
            diag_sum += f64::from(p.size[0]).hypot(f64::from(p.size[1]));
        }
        // Cells sized so that about ENTRIES_PER_CELL prisms are listed in each: a prism is
        // listed in a cell when its centre lies within about half a diagonal of it, so a cell of
        // side s lists density x (s + diagonal)^2 of them. Rays mostly cross empty space in the
        // issue's forests, and the cheap circumradius rejection makes a listed prism cost less
        // than a cell step: measured with examples/profile.rs on the reference forest, 1.25
        // diagonals per cell cast at 85 ns/ray, 4 at 67; this rule with 2, 3, 4, 6, 8 entries
        // per cell at 67, 65, 63, 69, 66.
        let mean_diag = (diag_sum / prisms.len() as f64) as f32;
        let (w, h) = ((b[2] - b[0]).max(1e-3), (b[3] - b[1]).max(1e-3));
        let density = prisms.len() as f32 / (w * h);
        let mut cell = ((ENTRIES_PER_CELL / density).sqrt() - mean_diag)
            .max(mean_diag)
            .max(1e-3);
        let limit = MAX_CELLS_PER_AXIS as f32;
        if w / cell > limit || h / cell > limit {
            cell = w.max(h) / limit;
        }
        let nx = ((w / cell).ceil() as usize).clamp(1, MAX_CELLS_PER_AXIS);
        let ny = ((h / cell).ceil() as usize).clamp(1, MAX_CELLS_PER_AXIS);
        let mut grid = Self {
            x0: b[0],
            y0: b[1],
            cell,
            inv_cell: 1.0 / cell,
            nx,
            ny,
            offsets: vec![0; nx * ny + 1],
            entries: Vec::new(),
            all: prisms.iter().map(PrismKernel::from).collect(),
            z_min,
            z_max,
        };
        let ranges: Vec<_> = prisms.iter().map(|p| grid.cell_range(p)).collect();
        for &(i0, j0, i1, j1) in &ranges {
            for j in j0..=j1 {
                for i in i0..=i1 {
                    grid.offsets[j * nx + i + 1] += 1;
                }
            }
        }
        for k in 1..grid.offsets.len() {
            grid.offsets[k] += grid.offsets[k - 1];
        }
        let total = grid.offsets[nx * ny] as usize;
        let filler = GridEntry::from(&prisms[0]);
        grid.entries = vec![filler; total];
        let mut fill = grid.offsets.clone();
        for (p, &(i0, j0, i1, j1)) in prisms.iter().zip(&ranges) {
            let k = GridEntry::from(p);
            for j in j0..=j1 {
                for i in i0..=i1 {
                    let slot = &mut fill[j * nx + i];
                    grid.entries[*slot as usize] = k;
                    *slot += 1;
                }
            }
        }
        grid
    }

    fn cell_range(&self, p: &Prism) -> (usize, usize, usize, usize) {
        let a = p.footprint_aabb();
        let ci = |v: f32, o: f32, n: usize| {
            (((v - o) * self.inv_cell).floor().max(0.0) as usize).min(n - 1)
        };
        (
            ci(a[0], self.x0, self.nx),
            ci(a[1], self.y0, self.ny),
            ci(a[2], self.x0, self.nx),
            ci(a[3], self.y0, self.ny),
        )
    }

    /// Number of cells along x and y, and the cell side in metres.
    pub fn dims(&self) -> (usize, usize, f32) {
        (self.nx, self.ny, self.cell)
    }

    #[inline(always)]
    fn cell_entries(&self, i: usize, j: usize) -> &[GridEntry] {
        let c = j * self.nx + i;
        &self.entries[self.offsets[c] as usize..self.offsets[c + 1] as usize]
    }

    /// Entry time of the unit ray into the nearest prism, if below `t_best`; else `t_best`.
    #[inline]
    /// `inv` is (1/dx, 1/dy, 1/dz), which the caller has already computed for the ground.
    pub fn cast(&self, o: [f32; 3], d: [f32; 3], inv: [f32; 3], t_best: f32) -> f32 {
        if self.nx == 0 {
            return t_best;
        }
        // Clip the ray to the grid's slab in x, y and the prisms' span in z.
        let lo = [self.x0, self.y0, self.z_min];
        let hi = [
            self.x0 + self.nx as f32 * self.cell,
            self.y0 + self.ny as f32 * self.cell,
            self.z_max,
        ];
        let mut t0 = 0.0f32;
        let mut t1 = t_best;
        for k in 0..3 {
            let a = (lo[k] - o[k]) * inv[k];
            let b = (hi[k] - o[k]) * inv[k];
            // NaN (origin on a face, parallel ray) is dropped by max/min: the slab is passed.
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
        if t0 > t1 {
            return t_best;
        }
        let px = o[0] + t0 * d[0];
        let py = o[1] + t0 * d[1];
        // Truncation is floor for the non-negative values max(0) leaves (and needs no libm
        // call on baseline x86-64).
        let clamp_cell = |v: f32, n: usize| ((v * self.inv_cell).max(0.0) as usize).min(n - 1);
        let i0 = clamp_cell(px - self.x0, self.nx);
        let j0 = clamp_cell(py - self.y0, self.ny);
        // Time at which the ray crosses the next cell boundary along x and along y.
        let (step_i, mut next_x, dt_x) = axis_walk(o[0], d[0], inv[0], self.x0, i0, self.cell);
        let (step_j, mut next_y, dt_y) = axis_walk(o[1], d[1], inv[1], self.y0, j0, self.cell);
        let (nx, ny) = (self.nx as isize, self.ny as isize);
        let (mut i, mut j) = (i0 as isize, j0 as isize);
        let (si, sj) = (step_i as isize, step_j as isize);
        let mut best = t_best;
        let horizontal_sq = d[0] * d[0] + d[1] * d[1];
        loop {
            let c = (j * nx + i) as usize;
            let list = &self.entries[self.offsets[c] as usize..self.offsets[c + 1] as usize];
            for e in list {
                // Cheap rejection: the ray's line passes farther from the prism's axis than
                // its footprint's circumradius (no division).
                let (vx, vy) = (e.k.cx - o[0], e.k.cy - o[1]);
                let cross = d[0] * vy - d[1] * vx;
                if cross * cross > e.radius_sq * horizontal_sq {
                    continue;
                }
                let t = e.k.hit_upright(o, d, inv[2]);
                if t < best {
                    best = t;
                }
            }
            // Step along x or y without a branch (which way is close to a coin toss).
            let along_x = next_x < next_y;
            let t_exit = if along_x { next_x } else { next_y };
            if best <= t_exit || t_exit > t1 {
                return best;
            }
            i += if along_x { si } else { 0 };
            j += if along_x { 0 } else { sj };
            next_x += if along_x { dt_x } else { 0.0 };
            next_y += if along_x { 0.0 } else { dt_y };
            // Rounding can step out a cell before t1 says so.
            if (i as usize) >= nx as usize || (j as usize) >= ny as usize {
                return best;
            }
        }
    }

    /// Distance from `p` to the nearest prism if below `best`, else `best`: cells are searched
    /// in square rings around p's cell until a ring lies farther than the best found.
    pub fn distance(&self, p: [f32; 3], mut best: f32) -> f32 {
        if self.nx == 0 || best <= 0.0 {
            return best.max(0.0);
        }
        // A point below or above the prisms' z span is at least that far from any of them.
        let dz = (self.z_min - p[2]).max(p[2] - self.z_max).max(0.0);
        if dz >= best {
            return best;
        }
        let ci = ((p[0] - self.x0) * self.inv_cell).floor();
        let cj = ((p[1] - self.y0) * self.inv_cell).floor();
        // Rings around a far-away point: clamp the centre cell, then start at the ring that
        // first reaches the grid (its cells are at least (ring - 1) cells away).
        let (nx, ny) = (self.nx as f32, self.ny as f32);
        let ci = ci.clamp(-1.0e6, 1.0e6) as i64;
        let cj = cj.clamp(-1.0e6, 1.0e6) as i64;
        let gap_i = (-ci).max(ci - (nx as i64 - 1)).max(0);
        let gap_j = (-cj).max(cj - (ny as i64 - 1)).max(0);
        let first = gap_i.max(gap_j);
        if first > 2 {
            // Far outside: the rings would be mostly empty cells.
            for e in &self.all {
                best = best.min(e.distance(p));
            }
            return best;
        }
        let last = (ci.max(nx as i64 - 1 - ci))
            .max(cj.max(ny as i64 - 1 - cj))
            .max(first);
        let mut ring = first;
        while ring <= last {
            if (ring - 1) as f32 * self.cell > best {
                break;
            }
            self.visit_ring(ci, cj, ring, |e| {
                let d = e.k.distance(p);
                if d < best {
                    best = d;
                }
            });
            if best == 0.0 {
                break;
            }
            ring += 1;
        }
        best
    }

    fn visit_ring(&self, ci: i64, cj: i64, ring: i64, mut f: impl FnMut(&GridEntry)) {
        let (nx, ny) = (self.nx as i64, self.ny as i64);
        let mut cell = |i: i64, j: i64| {
            if (0..nx).contains(&i) && (0..ny).contains(&j) {
                for e in self.cell_entries(i as usize, j as usize) {
                    f(e);
                }
            }
        };
        if ring == 0 {
            cell(ci, cj);
            return;
        }
        for i in (ci - ring)..=(ci + ring) {
            cell(i, cj - ring);
            cell(i, cj + ring);
        }
        for j in (cj - ring + 1)..=(cj + ring - 1) {
            cell(ci - ring, j);
            cell(ci + ring, j);
        }
    }
}

/// DDA set-up along one axis: (step sign, time of the next boundary, time between boundaries).
#[inline(always)]
fn axis_walk(
    o: f32,
    d: f32,
    inv: f32,
    origin: f32,
    cell_index: usize,
    cell: f32,
) -> (i32, f32, f32) {
    if d > 0.0 {
        let boundary = origin + (cell_index + 1) as f32 * cell;
        (1, (boundary - o) * inv, cell * inv)
    } else if d < 0.0 {
        let boundary = origin + cell_index as f32 * cell;
        (-1, (boundary - o) * inv, -cell * inv)
    } else {
        (0, f32::INFINITY, f32::INFINITY)
    }
}
