//! One spotter's rays indexed by direction, so a gather looks up the rays
//! passing near a point in O(1).

use nalgebra::{Point3, Vector3};

use super::windows::{Group, perpendiculars};
use crate::intersect::RayObs;

/// One spotter's rays indexed by direction: the gnomonic (central)
/// projection about their mean direction, binned in a grid of about one
/// ray a cell, so a lookup is O(1).
#[derive(Debug)]
pub(super) struct Fan<'g> {
    origin: Point3<f64>,
    axis: Vector3<f64>,
    e1: Vector3<f64>,
    e2: Vector3<f64>,
    /// (first, second coordinate, ray), cell by cell.
    binned: Vec<(f64, f64, usize)>,
    /// Where each cell (row-major, `cols` a row) starts in `binned`, and
    /// one more entry for the end.
    starts: Vec<u32>,
    cols: usize,
    rows: usize,
    min: [f64; 2],
    per_cell: [f64; 2],
    /// The smallest squared cosine of a projected ray from the axis.
    cos2_min: f64,
    /// Rays too far off the axis to project, or all of them when the
    /// spotter's rays do not share one origin: always candidates.
    rest: Vec<usize>,
    all: &'g [usize],
}

/// Rays further than this from the fan's axis are not projected (cosine).
const FAN_MIN_COS: f64 = 0.2;

impl<'g> Fan<'g> {
    pub(super) fn new(rays: &[RayObs], g: &'g Group) -> Fan<'g> {
        let sum: Vector3<f64> = g.rays.iter().map(|&i| rays[i].direction.into_inner()).sum();
        let axis = if sum.norm() > 1e-9 {
            sum.normalize()
        } else {
            Vector3::z()
        };
        let (e1, e2) = perpendiculars(&axis);
        let mut projected = Vec::with_capacity(g.rays.len());
        let mut rest = Vec::new();
        let mut cos2_min = 1.0f64;
        let (mut min, mut max) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for &i in &g.rays {
            let d = rays[i].direction.into_inner();
            let z = d.dot(&axis);
            if g.same_origin && z >= FAN_MIN_COS {
                let inv_z = 1.0 / z;
                let uv = [d.dot(&e1) * inv_z, d.dot(&e2) * inv_z];
                for k in 0..2 {
                    min[k] = min[k].min(uv[k]);
                    max[k] = max[k].max(uv[k]);
                }
                projected.push((uv[0], uv[1], i));
                cos2_min = cos2_min.min(z * z);
            } else {
                rest.push(i);
            }
        }
        let n = projected.len().max(1);
        if projected.is_empty() {
            (min, max) = ([0.0; 2], [0.0; 2]);
        }
        // Square cells of about one ray each, at most n a side.
        let span = [max[0] - min[0], max[1] - min[1]];
        let cell = ((span[0].max(1e-9) * span[1].max(1e-9)) / n as f64).sqrt();
        let count = |s: f64| ((s / cell).ceil() as usize).clamp(1, n);
        let (cols, rows) = (count(span[0]), count(span[1]));
        let per_cell = [
            cols as f64 / span[0].max(1e-12),
            rows as f64 / span[1].max(1e-12),
        ];
        let at = |u: f64, v: f64| {
            let c = (((u - min[0]) * per_cell[0]) as usize).min(cols - 1);
            let r = (((v - min[1]) * per_cell[1]) as usize).min(rows - 1);
            r * cols + c
        };
        // Counting sort into the cells.
        let mut starts = vec![0u32; cols * rows + 1];
        for &(u, v, _) in &projected {
            starts[at(u, v) + 1] += 1;
        }
        for k in 0..cols * rows {
            starts[k + 1] += starts[k];
        }
        // Each cell filled from its start, which then ends up at the next
        // cell's start: shifted back by one, the starts again.
        let mut binned = vec![(0.0, 0.0, 0usize); projected.len()];
        for &(u, v, i) in &projected {
            let k = at(u, v);
            binned[starts[k] as usize] = (u, v, i);
            starts[k] += 1;
        }
        starts.rotate_right(1);
        starts[0] = 0;
        Fan {
            origin: g.origin,
            axis,
            e1,
            e2,
            binned,
            starts,
            cols,
            rows,
            min,
            per_cell,
            cos2_min,
            rest,
            all: &g.rays,
        }
    }

    /// Adds to `out` every ray that may pass within `radius` of `p` (a
    /// superset; the caller tests).
    pub(super) fn near(&self, p: &Point3<f64>, radius: f64, out: &mut Vec<usize>) {
        let q = p - self.origin;
        let (d2, r2) = (q.norm_squared(), radius * radius);
        let z = q.dot(&self.axis);
        // A ray within theta of q's direction (sin theta = radius / |q|)
        // has projected coordinates within tan(theta) / cos^2(phi) of q's,
        // phi the largest angle from the axis along the arc between them:
        // at most q's own or the widest projected ray's (caps are convex).
        let cos2 = if z * z < self.cos2_min * d2 {
            z * z / d2
        } else {
            self.cos2_min
        };
        if d2 <= r2 * 1.002 || z <= 0.0 || cos2 < FAN_MIN_COS * FAN_MIN_COS {
            out.extend_from_slice(self.all);
            return;
        }
        let bound = (r2 / (d2 - r2)).sqrt() / cos2;
        let inv_z = 1.0 / z;
        let (u, v) = (q.dot(&self.e1) * inv_z, q.dot(&self.e2) * inv_z);
        // Saturating casts: below the first cell is the first cell.
        let index = |x: f64, k: usize, last: usize| {
            (((x - self.min[k]) * self.per_cell[k]) as usize).min(last)
        };
        let (c0, c1) = (
            index(u - bound, 0, self.cols - 1),
            index(u + bound, 0, self.cols - 1),
        );
        let (r0, r1) = (
            index(v - bound, 1, self.rows - 1),
            index(v + bound, 1, self.rows - 1),
        );
        for r in r0..=r1 {
            let from = self.starts[r * self.cols + c0] as usize;
            let to = self.starts[r * self.cols + c1 + 1] as usize;
            for &(eu, ev, i) in &self.binned[from..to] {
                if (eu - u).abs() <= bound && (ev - v).abs() <= bound {
                    out.push(i);
                }
            }
        }
        out.extend_from_slice(&self.rest);
    }
}
