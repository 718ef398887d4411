//! A uniform 2-D grid over the xy-plane holding the static prisms, walked with a DDA: the
//! any-origin ray kernel and the nearest-surface search.
//!
//! Every prism is listed in each cell its footprint's axis-aligned bounds overlap, with its
//! kernel data copied into the cell's list so that a cell's prisms lie next to each other in
//! memory. A ray visits cells in the order it crosses them and stops at the first cell it
//! leaves after its best hit: prisms listed only in later cells can only be entered later.
//!
//! Rays are cast a block of [`BLOCK`] at a time: their clip to the grid, start cell and first
//! boundary times are computed for the whole block in branch-free lane loops the compiler
//! vectorises, then each ray walks alone. Cell lists are padded to [`LANES`] slots and kept
//! as structure of arrays for the circumradius rejection, so one vector compare rejects a
//! group of a cell's prisms and only the survivors (about one per ray) get the slab test.
//! Measured with `examples/profile.rs` (minima, one thread, reference frame): the one-ray
//! walk cost 60 ns/ray, of which the per-ray set-up (branchy clip, start cell, step signs)
//! and the per-prism rejection branches were each about a quarter; this layout 46 ns/ray.

use crate::prism::{Prism, PrismKernel, fmax, fmin};

/// Most cells along one axis; larger worlds get larger cells.
const MAX_CELLS_PER_AXIS: usize = 1024;
/// Prisms listed per cell the grid aims at.
const ENTRIES_PER_CELL: f32 = 4.0;

/// Cell lists are padded to a multiple of this many slots, so that one vector compare rejects
/// a group of a cell's prisms at once (SSE width, baseline on x86-64).
pub(crate) const LANES: usize = 4;
/// Rays whose walks are set up together, lane by lane (the set-up vectorises; the walks do not).
pub(crate) const BLOCK: usize = 16;

/// The slot of a padded cell list that no ray tests: its rejection radius is -inf.
const PAD_RADIUS_SQ: f32 = f32::NEG_INFINITY;

/// A prism's footprint circumradius, squared and slightly enlarged so float32 rounding never
/// rejects a ray that touches the box.
fn rejection_radius_sq(k: &PrismKernel) -> f32 {
    (k.hx * k.hx + k.hy * k.hy) * (1.0 + 1e-4) + 1e-8
}

#[derive(Debug, Clone)]
pub(crate) struct UniformGrid {
    x0: f32,
    y0: f32,
    cell: f32,
    inv_cell: f32,
    nx: usize,
    ny: usize,
    /// CSR offsets into the slot arrays, nx * ny + 1 of them, cell (i, j) at j * nx + i; every
    /// cell's list is padded to a multiple of [`LANES`] slots.
    offsets: Vec<u32>,
    /// Kernel data of each slot. A padding slot repeats a real prism of its cell (harmless for
    /// the distance search, and never tested by rays: see `radius_sq`).
    kernels: Vec<PrismKernel>,
    /// Structure of arrays for the rejection test of each slot: the prism's axis (x, y) and
    /// its squared circumradius, -inf for padding.
    axis_x: Vec<f32>,
    axis_y: Vec<f32>,
    radius_sq: Vec<f32>,
    /// Every prism once, for points far outside the grid.
    all: Vec<PrismKernel>,
    /// The z span of all prisms: rays outside it in z cannot hit any.
    z_min: f32,
    z_max: f32,
}

/// Walk state of a block of rays, one lane per ray, set up together.
struct BlockSetup {
    t0: [f32; BLOCK],
    t1: [f32; BLOCK],
    i: [i32; BLOCK],
    j: [i32; BLOCK],
    next_x: [f32; BLOCK],
    next_y: [f32; BLOCK],
    dt_x: [f32; BLOCK],
    dt_y: [f32; BLOCK],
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
                kernels: Vec::new(),
                axis_x: Vec::new(),
                axis_y: Vec::new(),
                radius_sq: Vec::new(),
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
        // side s lists density x (s + diagonal)^2 of them. Rays mostly cross empty space in these
        // forests, and the cheap circumradius rejection makes a listed prism cost less
        // than a cell step: measured with examples/profile.rs on the reference forest, 1.25
        // diagonals per cell cast at 85 ns/ray, 4 at 67; this rule with 2, 3, 4, 6, 8 entries
        // per cell at 67, 65, 63, 69, 66. With the 4-lane rejection (minima of the same
        // example): 3, 4, 6, 8 entries at 49, 46, 54, 50 ns/ray; 8 lanes
        // with 4 or 8 entries at 49 and 51.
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
            kernels: Vec::new(),
            axis_x: Vec::new(),
            axis_y: Vec::new(),
            radius_sq: Vec::new(),
            all: prisms.iter().map(PrismKernel::from).collect(),
            z_min,
            z_max,
        };
        let ranges: Vec<_> = prisms.iter().map(|p| grid.cell_range(p)).collect();
        let mut counts = vec![0u32; nx * ny];
        for &(i0, j0, i1, j1) in &ranges {
            for j in j0..=j1 {
                for i in i0..=i1 {
                    counts[j * nx + i] += 1;
                }
            }
        }
        for (c, &n) in counts.iter().enumerate() {
            grid.offsets[c + 1] = grid.offsets[c] + n.next_multiple_of(LANES as u32);
        }
        let total = grid.offsets[nx * ny] as usize;
        grid.kernels = vec![PrismKernel::from(&prisms[0]); total];
        grid.axis_x = vec![0.0; total];
        grid.axis_y = vec![0.0; total];
        grid.radius_sq = vec![PAD_RADIUS_SQ; total];
        let mut fill = grid.offsets.clone();
        for (p, &(i0, j0, i1, j1)) in prisms.iter().zip(&ranges) {
            let k = PrismKernel::from(p);
            for j in j0..=j1 {
                for i in i0..=i1 {
                    let slot = &mut fill[j * nx + i];
                    let s = *slot as usize;
                    grid.kernels[s] = k;
                    grid.axis_x[s] = k.cx;
                    grid.axis_y[s] = k.cy;
                    grid.radius_sq[s] = rejection_radius_sq(&k);
                    *slot += 1;
                }
            }
        }
        // Padding slots repeat their cell's first prism (distance search) and keep -inf.
        for (c, &filled) in fill.iter().enumerate().take(nx * ny) {
            let (first, end) = (grid.offsets[c] as usize, grid.offsets[c + 1] as usize);
            for s in filled as usize..end {
                grid.kernels[s] = grid.kernels[first];
                grid.axis_x[s] = grid.axis_x[first];
                grid.axis_y[s] = grid.axis_y[first];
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
    fn cell_kernels(&self, i: usize, j: usize) -> &[PrismKernel] {
        let c = j * self.nx + i;
        &self.kernels[self.offsets[c] as usize..self.offsets[c + 1] as usize]
    }

    /// Cast a block of at most [`BLOCK`] unit rays: `best[k]` (the ground or the range limit,
    /// set by the caller) becomes the entry time into the nearest prism where that is lower.
    /// `inv[k]` is (1/dx, 1/dy, 1/dz) of ray k. The walks are set up lane by lane for the
    /// whole block first (straight-line float code the compiler vectorises), then walked one
    /// ray at a time.
    pub fn cast_block(
        &self,
        origins: &[[f32; 3]],
        dirs: &[[f32; 3]],
        inv: &[[f32; 3]],
        best: &mut [f32],
    ) {
        let n = best.len();
        assert!(n <= BLOCK && origins.len() == n && dirs.len() == n && inv.len() == n);
        if self.nx == 0 {
            return;
        }
        let mut s = BlockSetup {
            t0: [0.0; BLOCK],
            t1: [0.0; BLOCK],
            i: [0; BLOCK],
            j: [0; BLOCK],
            next_x: [0.0; BLOCK],
            next_y: [0.0; BLOCK],
            dt_x: [0.0; BLOCK],
            dt_y: [0.0; BLOCK],
        };
        self.set_up(origins, dirs, inv, best, &mut s);
        for k in 0..n {
            if s.t0[k] <= s.t1[k] {
                best[k] = self.walk(origins[k], dirs[k], inv[k][2], best[k], &s, k);
            }
        }
    }

    /// The walk state of every ray of a block; branch-free so that it vectorises. The clip and
    /// the first boundaries are computed exactly as a one-ray DDA would.
    #[inline(always)]
    fn set_up(
        &self,
        origins: &[[f32; 3]],
        dirs: &[[f32; 3]],
        inv: &[[f32; 3]],
        best: &[f32],
        s: &mut BlockSetup,
    ) {
        let lo = [self.x0, self.y0, self.z_min];
        let hi = [
            self.x0 + self.nx as f32 * self.cell,
            self.y0 + self.ny as f32 * self.cell,
            self.z_max,
        ];
        let (max_i, max_j) = ((self.nx - 1) as f32, (self.ny - 1) as f32);
        for k in 0..best.len() {
            let (o, d, iv) = (origins[k], dirs[k], inv[k]);
            // Clip the ray to the grid's slab in x, y and the prisms' span in z. A NaN slab
            // time (origin on a face, parallel ray) is dropped by the outer select: that slab
            // is passed.
            let mut t0 = 0.0f32;
            let mut t1 = best[k];
            for a in 0..3 {
                let ta = (lo[a] - o[a]) * iv[a];
                let tb = (hi[a] - o[a]) * iv[a];
                t0 = fmax(fmin(ta, tb), t0);
                t1 = fmin(fmax(ta, tb), t1);
            }
            s.t0[k] = t0;
            s.t1[k] = t1;
            // The start cell, clamped in float (a truncation of the non-negative value is its
            // floor); a ray that misses (t0 > t1) is never walked, whatever lands here.
            let px = o[0] + t0 * d[0];
            let py = o[1] + t0 * d[1];
            let ci = fmin(fmax((px - self.x0) * self.inv_cell, 0.0), max_i) as i32;
            let cj = fmin(fmax((py - self.y0) * self.inv_cell, 0.0), max_j) as i32;
            s.i[k] = ci;
            s.j[k] = cj;
            // Time of the next cell boundary along x and y, and between boundaries.
            let bx = self.x0 + (ci + i32::from(d[0] > 0.0)) as f32 * self.cell;
            let by = self.y0 + (cj + i32::from(d[1] > 0.0)) as f32 * self.cell;
            s.next_x[k] = if d[0] != 0.0 {
                (bx - o[0]) * iv[0]
            } else {
                f32::INFINITY
            };
            s.next_y[k] = if d[1] != 0.0 {
                (by - o[1]) * iv[1]
            } else {
                f32::INFINITY
            };
            s.dt_x[k] = self.cell * iv[0].abs();
            s.dt_y[k] = self.cell * iv[1].abs();
        }
    }

    /// The DDA walk of ray `k` of a set-up block: the entry time into the nearest prism if
    /// below `t_best`, else `t_best`.
    #[inline(always)]
    fn walk(
        &self,
        o: [f32; 3],
        d: [f32; 3],
        inv_z: f32,
        t_best: f32,
        s: &BlockSetup,
        k: usize,
    ) -> f32 {
        let (nx, ny) = (self.nx, self.ny);
        let (mut i, mut j) = (s.i[k] as usize, s.j[k] as usize);
        let si = if d[0] > 0.0 { 1 } else { usize::MAX };
        let sj = if d[1] > 0.0 { 1 } else { usize::MAX };
        let (mut next_x, mut next_y) = (s.next_x[k], s.next_y[k]);
        let (dt_x, dt_y, t1) = (s.dt_x[k], s.dt_y[k], s.t1[k]);
        let mut best = t_best;
        let horizontal_sq = d[0] * d[0] + d[1] * d[1];
        loop {
            let c = j * nx + i;
            let (start, end) = (self.offsets[c] as usize, self.offsets[c + 1] as usize);
            let mut g = start;
            while g < end {
                // Cheap rejection, LANES prisms at once: the ray's line passes farther from
                // the prism's axis than its footprint's circumradius (no division).
                let mut hits = self.near_axis(g, o, d, horizontal_sq);
                while hits != 0 {
                    let e = g + hits.trailing_zeros() as usize;
                    hits &= hits - 1;
                    let t = self.kernels[e].hit_upright(o, d, inv_z);
                    if t < best {
                        best = t;
                    }
                }
                g += LANES;
            }
            // Step along x or y without a branch (which way is close to a coin toss).
            let along_x = next_x < next_y;
            let t_exit = if along_x { next_x } else { next_y };
            if best <= t_exit || t_exit > t1 {
                return best;
            }
            // A step of -1 is a wrapping add of usize::MAX: leaving the grid below 0 wraps
            // to a huge index, caught by the bounds check like leaving it above.
            i = i.wrapping_add(if along_x { si } else { 0 });
            j = j.wrapping_add(if along_x { 0 } else { sj });
            next_x += if along_x { dt_x } else { 0.0 };
            next_y += if along_x { 0.0 } else { dt_y };
            // Rounding can step out a cell before t1 says so.
            if i >= nx || j >= ny {
                return best;
            }
        }
    }

    /// Bit l set when slot g + l may be hit by the ray (its line passes within the prism's
    /// circumradius of its axis); padding slots never are.
    #[inline(always)]
    fn near_axis(&self, g: usize, o: [f32; 3], d: [f32; 3], horizontal_sq: f32) -> u32 {
        let ax: &[f32; LANES] = self.axis_x[g..g + LANES].try_into().unwrap();
        let ay: &[f32; LANES] = self.axis_y[g..g + LANES].try_into().unwrap();
        let r2: &[f32; LANES] = self.radius_sq[g..g + LANES].try_into().unwrap();
        let mut bits = 0u32;
        for l in 0..LANES {
            let cross = d[0] * (ay[l] - o[1]) - d[1] * (ax[l] - o[0]);
            bits |= u32::from(cross * cross <= r2[l] * horizontal_sq) << l;
        }
        bits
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
            self.visit_ring(ci, cj, ring, |k| {
                let d = k.distance(p);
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

    fn visit_ring(&self, ci: i64, cj: i64, ring: i64, mut f: impl FnMut(&PrismKernel)) {
        let (nx, ny) = (self.nx as i64, self.ny as i64);
        let mut cell = |i: i64, j: i64| {
            if (0..nx).contains(&i) && (0..ny).contains(&j) {
                for k in self.cell_kernels(i as usize, j as usize) {
                    f(k);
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
