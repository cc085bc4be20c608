//! The production intersection search: seed, gather, and only then pairs.
//!
//! The reference tests every pair of rays and then every triple of pairs;
//! almost all of that work re-finds a marker that one pair of its rays
//! already showed. Here:
//!
//! 1. Seeds: per pair of spotters, rays sorted by the angle of their
//!    epipolar half-plane about the baseline, so a ray is only tested
//!    against the window of rays that can meet it within the threshold
//!    inside the volume ([`scan_pair`]). A pair whose two rays already
//!    belong to points is passed over without a test, so once every marker
//!    is found the remaining spotter pairs cost next to nothing.
//! 2. Gather: a seed that meets is completed at once. Every spotter's rays
//!    are indexed by direction ([`Fan`]), so the rays passing near the
//!    seed's midpoint are looked up, and those forming a threeway triple
//!    with the seed (the reference's test, side by side) join it; one more
//!    round admits rays that form a triple with two members. The point is
//!    merged with an earlier one within the merge distance, as the
//!    reference merges its triples.
//! 3. Twoway points: the epipolar windows again, over the rays no threeway
//!    point used only.
//!
//! What it leaves out: a point whose every ray already belongs to other
//! points (a chance meeting of rays that other markers explain, which the
//! reference finds by testing every pair, and a false candidate for the
//! labelling). Otherwise its points are the reference's on every test
//! scenario; in principle the reference's merge by running centroid and
//! this one could also part or join markers closer than about 2 cm
//! differently. `benches/README.md` says how many points each finds in the
//! dense random bench scenes.

use std::collections::HashMap;

use nalgebra::{Point3, Vector3};

use super::{
    Approach, Cluster, IntersectConfig, Intersections, Pair, RayObs, accept, approach, box_span,
    finish_threeway, inside, line_distance_squared, lines_within, pseudo_angle, twoway_points,
};

/// One spotter's rays.
#[derive(Debug)]
struct Group {
    /// Ray indices, ascending.
    rays: Vec<usize>,
    /// The spotter's centre (its first ray's origin).
    origin: Point3<f64>,
    /// Whether all its rays share that origin (else no windows and no fan).
    same_origin: bool,
}

/// Rays grouped by spotter (ascending id), with where each enters the
/// volume grown by `grow_m` (`None`: it misses it and meets nothing).
#[derive(Debug)]
struct Groups {
    groups: Vec<Group>,
    t_in: Vec<Option<f64>>,
    /// The largest distance any window must allow, metres.
    grow_m: f64,
    min_range_m: f64,
}

impl Groups {
    fn new(rays: &[RayObs], cfg: &IntersectConfig) -> Groups {
        let mut order: Vec<usize> = (0..rays.len()).collect();
        // Frames come grouped by spotter; sort only when they are not.
        if !rays.is_sorted_by_key(|r| r.spotter_id) {
            order.sort_by_key(|&i| (rays[i].spotter_id, i));
        }
        let mut groups: Vec<Group> = Vec::new();
        let mut last_id = None;
        for i in order {
            if last_id != Some(rays[i].spotter_id) {
                last_id = Some(rays[i].spotter_id);
                groups.push(Group {
                    rays: Vec::new(),
                    origin: rays[i].origin_m,
                    same_origin: true,
                });
            }
            if let Some(g) = groups.last_mut() {
                g.same_origin &= (rays[i].origin_m - g.origin).norm() < 1e-9;
                g.rays.push(i);
            }
        }
        let grow_m = cfg.threeway_threshold_m.max(cfg.twoway_threshold_m);
        // Midpoints inside the volume put each closest point within d/2 of it.
        let lo = cfg.volume_min_m.map(|v| v - grow_m);
        let hi = cfg.volume_max_m.map(|v| v + grow_m);
        let t_in = rays
            .iter()
            .map(|r| box_span(&r.origin_m, &r.direction, &lo, &hi).map(|s| s.0))
            .collect();
        Groups {
            groups,
            t_in,
            grow_m,
            min_range_m: cfg.min_range_m,
        }
    }
}

/// Calls `f(i, window)` for rays `i` of one side with the rays of the
/// other that may pass within `d` (at most the groups' `grow_m`) of it
/// inside the volume (a superset of those that do), for every such pair
/// of a ray of `a_side` (rays of group `ga`) and one of `b_side` (of
/// `gb`), in either role: through epipolar-angle windows, the smaller side
/// sorted.
fn scan_pair(
    rays: &[RayObs],
    groups: &Groups,
    (ga, gb): (&Group, &Group),
    (a_side, b_side): (&[usize], &[usize]),
    d: f64,
    scratch: &mut Scratch,
    f: &mut impl FnMut(usize, &[usize]),
) {
    if a_side.is_empty() || b_side.is_empty() {
        return;
    }
    let Scratch { angles, window } = scratch;
    let base = gb.origin - ga.origin;
    if a_side.len().min(b_side.len()) <= FEW
        || base.norm() < 1e-6
        || !ga.same_origin
        || !gb.same_origin
    {
        // A few rays on one side (cheaper than sorting the other), or
        // degenerate geometry: every pair, by the lines' distance.
        for &i in a_side {
            window.clear();
            window.extend(
                b_side
                    .iter()
                    .filter(|&&j| lines_within(&rays[i], &rays[j], d)),
            );
            if !window.is_empty() {
                f(i, window);
            }
        }
        return;
    }
    // Sort the smaller side; each ray of the other looks up its window.
    let ((ga, gb), (a_side, b_side)) = if b_side.len() > a_side.len() {
        ((gb, ga), (b_side, a_side))
    } else {
        ((ga, gb), (a_side, b_side))
    };
    let base = gb.origin - ga.origin;
    let u = base.normalize();
    let (e1, e2) = perpendiculars(&u);
    let angle = |v: &Vector3<f64>| pseudo_angle(v.dot(&e1), v.dot(&e2));
    angles.clear();
    angles.extend(
        b_side
            .iter()
            .filter(|&&j| groups.t_in[j].is_some())
            .map(|&j| (angle(&rays[j].direction), j)),
    );
    angles.sort_unstable_by(|x, y| x.0.total_cmp(&y.0));
    let angles = &angles[..];
    for &i in a_side {
        let Some(t_enter) = groups.t_in[i] else {
            continue;
        };
        let da = rays[i].direction.into_inner();
        // Distance of the ray's points from the baseline grows with t.
        let rho_min = t_enter.max(groups.min_range_m - groups.grow_m) * da.cross(&u).norm();
        window.clear();
        let mut scan = |from: f64, to: f64| {
            let start = angles.partition_point(|x| x.0 < from);
            window.extend(
                angles[start..]
                    .iter()
                    .take_while(|x| x.0 <= to)
                    .map(|x| x.1),
            );
        };
        if rho_min <= d {
            scan(0.0, 4.0);
        } else {
            // The window of angles within w of the ray's own, as
            // pseudo-angles of its rotated ends (it may wrap past 0).
            let sin_w = d / rho_min;
            let cos_w = (1.0 - sin_w * sin_w).sqrt();
            let (x, y) = (da.dot(&e1), da.dot(&e2));
            let norm = x.hypot(y);
            let (c, s) = (x / norm, y / norm);
            let from = pseudo_angle(c * cos_w + s * sin_w, s * cos_w - c * sin_w);
            let to = pseudo_angle(c * cos_w - s * sin_w, s * cos_w + c * sin_w);
            if from <= to {
                scan(from, to);
            } else {
                scan(from, 4.0);
                scan(0.0, to);
            }
        }
        if !window.is_empty() {
            f(i, window);
        }
    }
}

/// Two unit vectors that make a right-handed orthonormal frame with the
/// unit vector `u`.
fn perpendiculars(u: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let seed = if u.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let e1 = (seed - u * seed.dot(u)).normalize();
    (e1, u.cross(&e1))
}

/// Up to this many rays on one side, [`scan_pair`] tests every pair.
const FEW: usize = 8;

/// Buffers [`scan_pair`] reuses.
#[derive(Debug, Default)]
struct Scratch {
    angles: Vec<(f64, usize)>,
    window: Vec<usize>,
}

/// One spotter's rays indexed by direction: the gnomonic (central)
/// projection about their mean direction, binned in a grid of about one
/// ray a cell, so a lookup is O(1).
#[derive(Debug)]
struct Fan<'g> {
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
    fn new(rays: &[RayObs], g: &'g Group) -> Fan<'g> {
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
    fn near(&self, p: &Point3<f64>, radius: f64, out: &mut Vec<usize>) {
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

/// Two rays' approach (lower index first, as the reference computes it),
/// if it is within the threeway threshold.
fn meets(rays: &[RayObs], a: usize, b: usize, thr: f64) -> Option<Approach> {
    approach(&rays[a.min(b)], &rays[a.max(b)]).filter(|ap| ap.distance < thr)
}

/// The reference's threeway test of three rays from three spotters, given
/// their sides (each within the threshold; `sides[k]` is the side opposite
/// `rays3[k]`): the two sides from the lowest ray must be accepted pairs
/// (in front, inside the volume), and the three midpoints within the
/// threshold of each other. Returns the triple's centroid.
fn triple(cfg: &IntersectConfig, rays3: [usize; 3], sides: [&Approach; 3]) -> Option<Point3<f64>> {
    let thr = cfg.threeway_threshold_m;
    let low = (0..3).min_by_key(|&k| rays3[k]).unwrap_or(0);
    let accepted = |ap: &Approach| {
        ap.t1 > cfg.min_range_m && ap.t2 > cfg.min_range_m && inside(&ap.midpoint, cfg)
    };
    let [m0, m1, m2] = sides.map(|s| s.midpoint);
    if !accepted(sides[(low + 1) % 3])
        || !accepted(sides[(low + 2) % 3])
        || (m0 - m1).norm() >= thr
        || (m0 - m2).norm() >= thr
        || (m1 - m2).norm() >= thr
    {
        return None;
    }
    Some(Point3::from((m0.coords + m1.coords + m2.coords) / 3.0))
}

/// Whether three rays come from three spotters.
fn three_spotters(rays: &[RayObs], [a, b, c]: [usize; 3]) -> bool {
    let (sa, sb, sc) = (rays[a].spotter_id, rays[b].spotter_id, rays[c].spotter_id);
    sa != sb && sa != sc && sb != sc
}

/// Clusters filed by the cell of their first centroid, a cell packed into
/// one u64. Cells are four merge distances wide, so the 2 x 2 x 2 cells
/// around a query hold every cluster filed within two merge distances: a
/// centroid that drifted up to one merge distance from where it was filed
/// is still found. Each cell holds the head of a list threaded through
/// `next`, so filing allocates nothing per cell.
#[derive(Debug, Default)]
struct Grid {
    heads: HashMap<u64, u32, std::hash::BuildHasherDefault<CellHasher>>,
    next: Vec<u32>,
    size: f64,
}

const END: u32 = u32::MAX;

/// `floor` as an integer without the libm call.
fn floor_i64(x: f64) -> i64 {
    let t = x as i64;
    if (t as f64) > x { t - 1 } else { t }
}

impl Grid {
    fn cell(&self, p: &Vector3<f64>) -> [i64; 3] {
        [
            floor_i64(p.x / self.size),
            floor_i64(p.y / self.size),
            floor_i64(p.z / self.size),
        ]
    }

    fn key(c: [i64; 3]) -> u64 {
        let part = |v: i64| (v.wrapping_add(1 << 20) as u64) & 0x1f_ffff;
        (part(c[0]) << 42) | (part(c[1]) << 21) | part(c[2])
    }

    /// The earliest cluster whose running centroid lies within `d` of `c`.
    fn find(&self, clusters: &[Cluster], c: &Vector3<f64>, d: f64) -> Option<usize> {
        let home = self.cell(&c.add_scalar(-2.0 * d));
        let mut found: Option<usize> = None;
        for dx in 0..=1 {
            for dy in 0..=1 {
                for dz in 0..=1 {
                    let key = Grid::key([home[0] + dx, home[1] + dy, home[2] + dz]);
                    let mut k = self.heads.get(&key).copied().unwrap_or(END);
                    while k != END {
                        let ku = k as usize;
                        if (clusters[ku].centroid() - c).norm() < d && found.is_none_or(|f| ku < f)
                        {
                            found = Some(ku);
                        }
                        k = self.next[ku];
                    }
                }
            }
        }
        found
    }

    /// Files cluster `k` (the next one: clusters are filed in order).
    fn file(&mut self, c: &Vector3<f64>, k: usize) {
        let key = Grid::key(self.cell(c));
        let head = self.heads.entry(key).or_insert(END);
        self.next.push(*head);
        *head = k as u32;
    }
}

/// Fibonacci hashing of the packed cell key: grid lookups are the hot
/// path, and the keys come from our own arithmetic, so no DoS-resistant
/// hash is needed.
#[derive(Debug, Default)]
struct CellHasher(u64);

impl std::hash::Hasher for CellHasher {
    fn finish(&self) -> u64 {
        self.0
    }

    fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 = (self.0 ^ u64::from(*b)).wrapping_mul(0x9e37_79b9_7f4a_7c15);
        }
    }

    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0 ^ v).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    }
}

/// The threeway search's state while seeds come in.
struct Search<'a, 'g> {
    rays: &'a [RayObs],
    cfg: &'a IntersectConfig,
    fans: Vec<Fan<'g>>,
    /// Rays that belong to a cluster.
    claimed: Vec<bool>,
    clusters: Vec<Cluster>,
    grid: Grid,
    near: Vec<usize>,
    /// Per entry of `near`: it joined the seed.
    joined: Vec<bool>,
    members: Vec<usize>,
    close: Vec<(usize, Approach)>,
    partners: Vec<(Approach, usize)>,
    deferred: Vec<(usize, usize, Approach)>,
}

impl Search<'_, '_> {
    /// Ray `i` and the window of rays that may meet it: the pairs that
    /// meet within the threshold, and whose rays do not both belong to
    /// points already, are seeds. Those of two free rays are tried at once,
    /// closest first (a ray's true partner is nearly always its closest);
    /// the others wait for [`Search::deferred_seeds`], by when most are
    /// pairs of two members and are passed over.
    fn seeds(&mut self, i: usize, window: &[usize]) {
        let (rays, cfg) = (self.rays, self.cfg);
        let thr = cfg.threeway_threshold_m;
        self.partners.clear();
        for &j in window {
            if self.claimed[i] && self.claimed[j] {
                continue;
            }
            if let Some(p) = accept(rays, i, j, cfg).filter(|p| p.approach.distance < thr) {
                self.partners.push((p.approach, j));
            }
        }
        let mut partners = std::mem::take(&mut self.partners);
        partners.sort_unstable_by(|x, y| x.0.distance.total_cmp(&y.0.distance));
        for (ap, j) in &partners {
            if !self.claimed[i] && !self.claimed[*j] {
                self.gather(i, *j, ap);
            } else if !(self.claimed[i] && self.claimed[*j]) {
                self.deferred.push((i, *j, *ap));
            }
        }
        self.partners = partners;
    }

    /// The seeds [`Search::seeds`] put off, unless both rays now belong to
    /// points.
    fn deferred_seeds(&mut self) {
        let deferred = std::mem::take(&mut self.deferred);
        for (i, j, ap) in &deferred {
            if !(self.claimed[*i] && self.claimed[*j]) {
                self.gather(*i, *j, ap);
            }
        }
        self.deferred = deferred;
        self.deferred.clear();
    }

    /// The seed `(i, j)`, meeting as `ab`: its point, if it has one.
    fn gather(&mut self, i: usize, j: usize, ab: &Approach) {
        let (rays, cfg) = (self.rays, self.cfg);
        let thr = cfg.threeway_threshold_m;
        // A ray of a triple with the seed passes within thr / 2 of a
        // midpoint within thr of the seed's. A ray of a triple with two
        // members passes within thr / 2 of a midpoint within 2/3 thr of
        // that triple's centroid, which lies within the merge distance of
        // the point's, itself within 2/3 thr of the seed's midpoint.
        let radius = 2.0 * thr + cfg.merge_distance_m;
        self.near.clear();
        for fan in &self.fans {
            fan.near(&ab.midpoint, radius, &mut self.near);
        }
        let r2 = radius * radius;
        self.near
            .retain(|&x| x != i && x != j && line_distance_squared(&rays[x], &ab.midpoint) <= r2);
        self.members.clear();
        self.members.extend([i, j]);
        self.joined.clear();
        let (mut sum, mut n) = (Vector3::zeros(), 0usize);
        for &x in &self.near {
            let c = three_spotters(rays, [i, j, x])
                .then(|| {
                    let (ix, jx) = (meets(rays, i, x, thr)?, meets(rays, j, x, thr)?);
                    triple(cfg, [i, j, x], [&jx, &ix, ab])
                })
                .flatten();
            self.joined.push(c.is_some());
            if let Some(c) = c {
                self.members.push(x);
                sum += c.coords;
                n += 1;
            }
        }
        if n == 0 {
            return;
        }
        // Rays meeting two members, not the seed's pair itself. A triple's
        // midpoints lie within 2/3 of the threshold of its centroid, and
        // that within the merge distance of the point's: only members met
        // that near the point can make one.
        let seed_members = self.members.len();
        let reach = thr + cfg.merge_distance_m;
        for idx in 0..self.near.len() {
            if self.joined[idx] {
                continue;
            }
            let z = self.near[idx];
            let centroid = Point3::from(sum / n as f64);
            self.close.clear();
            for &m in &self.members[..seed_members] {
                if let Some(ap) = meets(rays, m, z, thr)
                    && (ap.midpoint - centroid).norm() < reach
                {
                    self.close.push((m, ap));
                }
            }
            if self.close.len() < 2 {
                continue;
            }
            let close = &self.close;
            let joins = (0..close.len()).find_map(|p| {
                (p + 1..close.len()).find_map(|q| {
                    let ((x, zx), (y, zy)) = (&close[p], &close[q]);
                    if !three_spotters(rays, [z, *x, *y])
                        || (zx.midpoint - zy.midpoint).norm() >= thr
                    {
                        return None;
                    }
                    let xy = meets(rays, *x, *y, thr)?;
                    let c = triple(cfg, [z, *x, *y], [&xy, zy, zx])?;
                    ((c - centroid).norm() < cfg.merge_distance_m).then_some(c)
                })
            });
            if let Some(c) = joins {
                self.members.push(z);
                sum += c.coords;
                n += 1;
            }
        }
        let centroid = sum / n as f64;
        match self
            .grid
            .find(&self.clusters, &centroid, cfg.merge_distance_m)
        {
            Some(k) => {
                let cl = &mut self.clusters[k];
                cl.sum += sum;
                cl.n += n;
                cl.rays.extend_from_slice(&self.members);
            }
            None => {
                self.clusters.push(Cluster {
                    sum,
                    n,
                    rays: self.members.clone(),
                });
                self.grid.file(&centroid, self.clusters.len() - 1);
            }
        }
        for &x in &self.members {
            self.claimed[x] = true;
        }
    }
}

/// Threeway and twoway points of one frame's rays, the production way.
pub(super) fn intersect(rays: &[RayObs], cfg: &IntersectConfig) -> Intersections {
    let groups = Groups::new(rays, cfg);
    let mut search = Search {
        rays,
        cfg,
        fans: groups.groups.iter().map(|g| Fan::new(rays, g)).collect(),
        claimed: vec![false; rays.len()],
        clusters: Vec::new(),
        grid: Grid {
            heads: HashMap::with_capacity_and_hasher(rays.len() / 4, Default::default()),
            next: Vec::new(),
            size: 4.0 * cfg.merge_distance_m,
        },
        near: Vec::new(),
        joined: Vec::new(),
        members: Vec::new(),
        close: Vec::new(),
        partners: Vec::new(),
        deferred: Vec::new(),
    };
    let thr = cfg.threeway_threshold_m;
    let mut scratch = Scratch::default();
    let (mut free_a, mut taken_a, mut free_b) = (Vec::new(), Vec::new(), Vec::new());
    let gs = &groups.groups;
    for ia in 0..gs.len() {
        for gb in &gs[ia + 1..] {
            // The pairs with a ray free when the spotter pair starts.
            free_a.clear();
            taken_a.clear();
            for &i in &gs[ia].rays {
                if search.claimed[i] {
                    taken_a.push(i);
                } else {
                    free_a.push(i);
                }
            }
            free_b.clear();
            free_b.extend(gb.rays.iter().filter(|&&j| !search.claimed[j]));
            let mut seeds = |i, window: &[usize]| search.seeds(i, window);
            let pair = (&gs[ia], gb);
            scan_pair(
                rays,
                &groups,
                pair,
                (&free_a, &gb.rays),
                thr,
                &mut scratch,
                &mut seeds,
            );
            scan_pair(
                rays,
                &groups,
                pair,
                (&taken_a, &free_b),
                thr,
                &mut scratch,
                &mut seeds,
            );
            search.deferred_seeds();
        }
    }
    let (threeway, used) = finish_threeway(rays, search.clusters, cfg);
    let tw = cfg.twoway_threshold_m;
    let mut pairs = Vec::new();
    for ia in 0..gs.len() {
        free_a.clear();
        free_a.extend(gs[ia].rays.iter().filter(|&&i| !used[i]));
        for gb in &gs[ia + 1..] {
            free_b.clear();
            free_b.extend(gb.rays.iter().filter(|&&j| !used[j]));
            let mut test = |i, window: &[usize]| {
                pairs.extend(window.iter().filter_map(|&j| accept(rays, i, j, cfg)));
            };
            let sides = (&free_a[..], &free_b[..]);
            scan_pair(
                rays,
                &groups,
                (&gs[ia], gb),
                sides,
                tw,
                &mut scratch,
                &mut test,
            );
        }
    }
    Intersections {
        threeway,
        twoway: twoway_points(&pairs, &used, cfg),
    }
}

/// Every pair of rays from different spotters that meets (as
/// [`super::pairs_reference`], in another order), through the windows.
pub(super) fn pairs(rays: &[RayObs], cfg: &IntersectConfig) -> Vec<Pair> {
    let groups = Groups::new(rays, cfg);
    let mut out = Vec::new();
    let mut scratch = Scratch::default();
    let gs = &groups.groups;
    for ia in 0..gs.len() {
        for gb in &gs[ia + 1..] {
            let mut test = |i, window: &[usize]| {
                out.extend(window.iter().filter_map(|&j| accept(rays, i, j, cfg)));
            };
            let sides = (&gs[ia].rays[..], &gb.rays[..]);
            scan_pair(
                rays,
                &groups,
                (&gs[ia], gb),
                sides,
                groups.grow_m,
                &mut scratch,
                &mut test,
            );
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::intersect::pairs_reference;
    use nalgebra::Unit;
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// `markers` random markers in the studio cylinder seen by a ring of
    /// `cameras` (3 m out, 2.2 m up), 0.3 mm of noise on each ray, plus
    /// `ghosts` random rays per camera; the last camera's rays start a
    /// millimetre apart (no shared centre) when `scattered`.
    fn scene(
        cameras: usize,
        markers: usize,
        ghosts: usize,
        scattered: bool,
        seed: u64,
    ) -> Vec<RayObs> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let c = Point3::new(0.605, 0.4235, 0.0);
        let points: Vec<Point3<f64>> = (0..markers)
            .map(|_| {
                let (r, a) = (
                    rng.random::<f64>().sqrt(),
                    rng.random::<f64>() * std::f64::consts::TAU,
                );
                c + Vector3::new(r * a.cos(), r * a.sin(), 0.1 + 1.9 * rng.random::<f64>())
            })
            .collect();
        let mut rays = Vec::new();
        for k in 0..cameras {
            let a = k as f64 / cameras as f64 * std::f64::consts::TAU;
            let origin = c + Vector3::new(3.0 * a.cos(), 3.0 * a.sin(), 2.2);
            let jitter = |rng: &mut ChaCha8Rng, s: f64| {
                Vector3::new(
                    rng.random::<f64>() - 0.5,
                    rng.random::<f64>() - 0.5,
                    rng.random::<f64>() - 0.5,
                ) * s
            };
            let mut push = |o: Point3<f64>, d: Vector3<f64>| {
                rays.push(RayObs {
                    spotter_id: k as u16 + 1,
                    origin_m: o,
                    direction: Unit::new_normalize(d),
                });
            };
            for p in &points {
                let o = if scattered && k + 1 == cameras {
                    origin + jitter(&mut rng, 0.002)
                } else {
                    origin
                };
                push(o, (p + jitter(&mut rng, 0.0006)) - o);
            }
            for _ in 0..ghosts {
                let target = c + Vector3::new(0.0, 0.0, 1.0) + jitter(&mut rng, 2.0);
                push(origin, target - origin);
            }
        }
        rays
    }

    fn pair_set(pairs: &[Pair]) -> Vec<(usize, usize, Approach)> {
        let mut v: Vec<_> = pairs.iter().map(|p| (p.a, p.b, p.approach)).collect();
        v.sort_by_key(|x| (x.0, x.1));
        v
    }

    #[test]
    fn the_windows_find_every_pair_the_reference_finds() {
        let cfg = IntersectConfig::default();
        for (cameras, markers, ghosts, scattered) in [
            (6, 13, 0, false),
            (6, 80, 3, false),
            (16, 40, 2, false),
            (4, 30, 0, true),
            // Few rays a spotter: every pair by the lines' distance.
            (8, 3, 1, false),
        ] {
            for seed in 0..3 {
                let rays = scene(cameras, markers, ghosts, scattered, seed);
                let reference = pair_set(&pairs_reference(&rays, &cfg));
                assert!(reference.len() >= markers, "a scene with meeting rays");
                assert_eq!(
                    pair_set(&pairs(&rays, &cfg)),
                    reference,
                    "{cameras} cameras, {markers} markers, seed {seed}"
                );
            }
        }
    }

    #[test]
    fn production_finds_the_references_points_on_clean_scenes() {
        let cfg = IntersectConfig::default();
        for (cameras, markers) in [(6, 13), (12, 30), (16, 13)] {
            let rays = scene(cameras, markers, 0, false, 5);
            let a = super::super::intersect(&rays, &cfg, super::super::Method::Reference);
            let b = intersect(&rays, &cfg);
            let case = format!("{cameras} cameras, {markers} markers");
            assert_eq!(a.twoway, b.twoway, "{case}");
            assert!(b.threeway.iter().all(|p| a.threeway.contains(p)), "{case}");
            // Left out only: chance meetings of rays of other points.
            for p in a.threeway.iter().filter(|p| !b.threeway.contains(p)) {
                assert!(
                    p.rays
                        .iter()
                        .all(|r| b.threeway.iter().any(|q| q.rays.contains(r))),
                    "{case}: {p:?} left out"
                );
            }
            let markers_found = b
                .threeway
                .iter()
                .filter(|p| p.rays.len() == cameras)
                .count();
            assert_eq!(markers_found, markers, "{case}");
        }
    }

    proptest! {
        #[test]
        fn a_fan_finds_every_ray_that_passes_near_a_point(
            seed in 0u64..1000,
            rays_n in 1usize..60,
            px in -1.5f64..2.5, py in -1.5f64..2.5, pz in -0.5f64..2.5,
            radius in 0.001f64..0.2,
        ) {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let origin = Point3::new(3.0, 0.5, 2.2);
            let rays: Vec<RayObs> = (0..rays_n)
                .map(|_| {
                    let target = Point3::new(
                        rng.random::<f64>() * 4.0 - 1.5,
                        rng.random::<f64>() * 4.0 - 1.5,
                        rng.random::<f64>() * 3.0 - 0.5,
                    );
                    RayObs { spotter_id: 1, origin_m: origin, direction: Unit::new_normalize(target - origin) }
                })
                .collect();
            let group = Group { rays: (0..rays_n).collect(), origin, same_origin: true };
            let fan = Fan::new(&rays, &group);
            let p = Point3::new(px, py, pz);
            let mut found = Vec::new();
            fan.near(&p, radius, &mut found);
            for (i, r) in rays.iter().enumerate() {
                let v = p - r.origin_m;
                let along = v.dot(&r.direction);
                let off = (v - r.direction.into_inner() * along).norm();
                if along > 0.0 && off <= radius {
                    prop_assert!(found.contains(&i), "ray {} passes {} m from the point", i, off);
                }
            }
        }
    }
}
