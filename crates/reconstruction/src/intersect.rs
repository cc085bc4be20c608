//! Intersections of rays from different spotters (thesis chapter 5.3.2).
//!
//! Both implementations enumerate the pairs of rays (from different
//! spotters) whose closest points lie within the pair threshold and whose
//! midpoint lies inside the capture volume; everything after that (threeway
//! triples, merging, twoway points, final positions) is shared code, so the
//! two find the same points whenever they find the same pairs.
//!
//! - [`Method::Reference`]: the thesis's O(n^2) loop over every pair of rays.
//! - [`Method::Production`]: per camera pair, rays sorted by their epipolar
//!   angle about the baseline; a ray of camera A is only tested against the
//!   rays of camera B whose angle lies within a window that provably holds
//!   every ray it can meet within the threshold inside the volume.

use nalgebra::{Matrix3, Point3, Unit, Vector3};

/// One observed ray.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayObs {
    /// The spotter that saw it.
    pub spotter_id: u16,
    /// Camera centre, world metres.
    pub origin_m: Point3<f64>,
    /// Unit direction, world frame.
    pub direction: Unit<Vector3<f64>>,
}

/// How a point's final position is computed from its rays.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PointEstimate {
    /// The thesis: centroid of the pairwise closest-point midpoints.
    Centroid,
    /// The point nearest (least squares) to all of the point's rays.
    LeastSquares,
}

/// Which pair enumeration to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// The thesis's every-pair loop (the oracle).
    Reference,
    /// Epipolar-angle windows per camera pair.
    Production,
}

/// Thresholds (the thesis's values are the defaults).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IntersectConfig {
    /// Threeway: rays of three spotters agree within this distance, metres (thesis: 1 cm).
    pub threeway_threshold_m: f64,
    /// Threeway points closer than this are merged, metres (thesis: 1 cm).
    pub merge_distance_m: f64,
    /// Twoway: two rays pass within this distance, metres (thesis: 7 mm).
    pub twoway_threshold_m: f64,
    /// Final position of a point.
    pub estimate: PointEstimate,
    /// Capture volume (world metres): intersections outside are ignored.
    pub volume_min_m: [f64; 3],
    /// Capture volume (world metres), upper corner.
    pub volume_max_m: [f64; 3],
    /// Intersections nearer than this to a camera are ignored, metres.
    pub min_range_m: f64,
}

impl Default for IntersectConfig {
    /// Thesis thresholds, least-squares positions, a volume of 4 x 4 m
    /// around the built-in rigs' studio centre (0.605, 0.4235) from 10 cm
    /// below the floor to 2.5 m, nothing nearer than 30 cm to a camera.
    fn default() -> Self {
        IntersectConfig {
            threeway_threshold_m: 0.01,
            merge_distance_m: 0.01,
            twoway_threshold_m: 0.007,
            estimate: PointEstimate::LeastSquares,
            volume_min_m: [-1.395, -1.5765, -0.1],
            volume_max_m: [2.605, 2.4235, 2.5],
            min_range_m: 0.3,
        }
    }
}

/// A reconstructed point.
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    /// Position, world metres.
    pub position_m: Point3<f64>,
    /// Indices (into the frame's ray list) of the rays that made it.
    pub rays: Vec<usize>,
}

/// A frame's intersections.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Intersections {
    /// Seen by three or more spotters.
    pub threeway: Vec<Point>,
    /// Seen by two spotters (only from rays no threeway point used).
    pub twoway: Vec<Point>,
}

/// Closest approach of two rays, with both ray parameters (t >= 0 is in front).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Approach {
    /// Parameter on the first ray, metres.
    pub t1: f64,
    /// Parameter on the second ray, metres.
    pub t2: f64,
    /// Distance between the two closest points, metres.
    pub distance: f64,
    /// Midpoint of the two closest points.
    pub midpoint: Point3<f64>,
}

/// Closest points of two rays (Graphics Gems, as in the thesis);
/// `None` for (nearly) parallel rays.
pub fn approach(a: &RayObs, b: &RayObs) -> Option<Approach> {
    let d1 = a.direction.into_inner();
    let d2 = b.direction.into_inner();
    let c = d1.cross(&d2);
    let c2 = c.norm_squared();
    if c2 < 1e-14 {
        return None;
    }
    let w = b.origin_m - a.origin_m;
    // t1 = det[o2-o1, d2, d1xd2] / |d1xd2|^2, t2 = det[o2-o1, d1, d1xd2] / |d1xd2|^2
    let t1 = Matrix3::from_columns(&[w, d2, c]).determinant() / c2;
    let t2 = Matrix3::from_columns(&[w, d1, c]).determinant() / c2;
    let p1 = a.origin_m + d1 * t1;
    let p2 = b.origin_m + d2 * t2;
    Some(Approach {
        t1,
        t2,
        distance: (p1 - p2).norm(),
        midpoint: Point3::from((p1.coords + p2.coords) / 2.0),
    })
}

/// A pair of rays that meet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pair {
    /// Lower ray index.
    pub a: usize,
    /// Higher ray index.
    pub b: usize,
    /// Their closest approach.
    pub approach: Approach,
}

fn inside(p: &Point3<f64>, cfg: &IntersectConfig) -> bool {
    (0..3).all(|i| p[i] >= cfg.volume_min_m[i] && p[i] <= cfg.volume_max_m[i])
}

fn accept(rays: &[RayObs], i: usize, j: usize, cfg: &IntersectConfig) -> Option<Pair> {
    // Always lower index first, so `t1` belongs to `Pair::a`.
    let (i, j) = (i.min(j), i.max(j));
    let limit = cfg.threeway_threshold_m.max(cfg.twoway_threshold_m);
    // Cheap rejection first: the lines' distance is |w . (d1 x d2)| / |d1 x d2|.
    let c = rays[i].direction.cross(&rays[j].direction);
    let c2 = c.norm_squared();
    if c2 >= 1e-14 {
        let wc = (rays[j].origin_m - rays[i].origin_m).dot(&c);
        let slack = limit * 1.001;
        if wc * wc > slack * slack * c2 {
            return None;
        }
    }
    let ap = approach(&rays[i], &rays[j])?;
    (ap.t1 > cfg.min_range_m
        && ap.t2 > cfg.min_range_m
        && ap.distance < limit
        && inside(&ap.midpoint, cfg))
    .then_some(Pair {
        a: i.min(j),
        b: i.max(j),
        approach: ap,
    })
}

/// The thesis's enumeration: every pair of rays from different spotters.
pub fn pairs_reference(rays: &[RayObs], cfg: &IntersectConfig) -> Vec<Pair> {
    let mut out = Vec::new();
    for i in 0..rays.len() {
        for j in i + 1..rays.len() {
            if rays[i].spotter_id != rays[j].spotter_id
                && let Some(p) = accept(rays, i, j, cfg)
            {
                out.push(p);
            }
        }
    }
    out
}

/// Entry and exit parameters of a ray in an axis-aligned box.
fn box_span(o: &Point3<f64>, d: &Vector3<f64>, lo: &[f64; 3], hi: &[f64; 3]) -> Option<(f64, f64)> {
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for i in 0..3 {
        if d[i].abs() < 1e-15 {
            if o[i] < lo[i] || o[i] > hi[i] {
                return None;
            }
        } else {
            let a = (lo[i] - o[i]) / d[i];
            let b = (hi[i] - o[i]) / d[i];
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
    }
    (t0 <= t1).then_some((t0, t1))
}

/// Epipolar enumeration: per pair of spotters, rays sorted by the angle of
/// their epipolar half-plane about the baseline.
pub fn pairs_production(rays: &[RayObs], cfg: &IntersectConfig) -> Vec<Pair> {
    // Group ray indices by spotter (sorted, so the output order is stable).
    let mut by_spotter: Vec<(u16, Vec<usize>)> = Vec::new();
    let mut order: Vec<usize> = (0..rays.len()).collect();
    order.sort_by_key(|&i| (rays[i].spotter_id, i));
    for i in order {
        match by_spotter.last_mut() {
            Some((id, v)) if *id == rays[i].spotter_id => v.push(i),
            _ => by_spotter.push((rays[i].spotter_id, vec![i])),
        }
    }
    let d = cfg.threeway_threshold_m.max(cfg.twoway_threshold_m);
    // Midpoints inside the volume put each closest point within d/2 of it.
    let lo = cfg.volume_min_m.map(|v| v - d);
    let hi = cfg.volume_max_m.map(|v| v + d);
    // Where each ray enters the (grown) volume; rays that miss it meet nothing.
    let t_in: Vec<Option<f64>> = rays
        .iter()
        .map(|r| box_span(&r.origin_m, &r.direction, &lo, &hi).map(|s| s.0))
        .collect();
    let mut out = Vec::new();
    let mut angles_b: Vec<(f64, usize)> = Vec::new();
    for ia in 0..by_spotter.len() {
        for ib in ia + 1..by_spotter.len() {
            let (a_rays, b_rays) = (&by_spotter[ia].1, &by_spotter[ib].1);
            // All rays of one spotter share its centre; use the first.
            let oa = rays[a_rays[0]].origin_m;
            let ob = rays[b_rays[0]].origin_m;
            let base = ob - oa;
            let same_origins = a_rays
                .iter()
                .all(|&i| (rays[i].origin_m - oa).norm() < 1e-9)
                && b_rays
                    .iter()
                    .all(|&i| (rays[i].origin_m - ob).norm() < 1e-9);
            if base.norm() < 1e-6 || !same_origins {
                // Degenerate geometry: test every pair, as the reference does.
                for &i in a_rays {
                    for &j in b_rays {
                        if let Some(p) = accept(rays, i, j, cfg) {
                            out.push(p);
                        }
                    }
                }
                continue;
            }
            let u = base.normalize();
            let e1 = if u.x.abs() < 0.9 {
                Vector3::x()
            } else {
                Vector3::y()
            };
            let e1 = (e1 - u * e1.dot(&u)).normalize();
            let e2 = u.cross(&e1);
            let angle = |v: &Vector3<f64>| pseudo_angle(v.dot(&e1), v.dot(&e2));
            angles_b.clear();
            angles_b.extend(
                b_rays
                    .iter()
                    .filter(|&&j| t_in[j].is_some())
                    .map(|&j| (angle(&rays[j].direction), j)),
            );
            angles_b.sort_unstable_by(|x, y| x.0.total_cmp(&y.0));
            for &i in a_rays {
                let Some(t_enter) = t_in[i] else { continue };
                let da = rays[i].direction.into_inner();
                // Distance of the ray's points from the baseline grows with t.
                let rho_min = t_enter.max(cfg.min_range_m - d) * da.cross(&u).norm();
                let mut scan = |from: f64, to: f64| {
                    let start = angles_b.partition_point(|x| x.0 < from);
                    for &(ang, j) in &angles_b[start..] {
                        if ang > to {
                            break;
                        }
                        if let Some(p) = accept(rays, i, j, cfg) {
                            out.push(p);
                        }
                    }
                };
                if rho_min <= d {
                    scan(0.0, 4.0);
                    continue;
                }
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
        }
    }
    out
}

/// A stand-in for `atan2(y, x)` in [0, 4): the same order of angles
/// (counter-clockwise from +x), without trigonometry.
fn pseudo_angle(x: f64, y: f64) -> f64 {
    let sum = x.abs() + y.abs();
    if sum == 0.0 {
        return 0.0;
    }
    let r = x / sum;
    if y >= 0.0 { 1.0 - r } else { 3.0 + r }
}

/// The least-squares point of a set of rays.
pub fn least_squares_point(rays: &[RayObs], indices: &[usize]) -> Option<Point3<f64>> {
    let mut m = Matrix3::zeros();
    let mut v = Vector3::zeros();
    for &i in indices {
        let d = rays[i].direction.into_inner();
        let p = Matrix3::identity() - d * d.transpose();
        m += p;
        v += p * rays[i].origin_m.coords;
    }
    m.try_inverse().map(|inv| Point3::from(inv * v))
}

/// A ray's intersections: (t on this ray, midpoint, other ray), sorted by t.
type RayLists = Vec<Vec<(f64, Point3<f64>, usize)>>;

fn ray_lists(rays: &[RayObs], pairs: &[Pair], thr: f64) -> RayLists {
    let mut lists: RayLists = vec![Vec::new(); rays.len()];
    for p in pairs.iter().filter(|p| p.approach.distance < thr) {
        lists[p.a].push((p.approach.t1, p.approach.midpoint, p.b));
        lists[p.b].push((p.approach.t2, p.approach.midpoint, p.a));
    }
    for l in &mut lists {
        l.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.2.cmp(&y.2)));
    }
    lists
}

/// Candidate triples on ray `r`: two of its intersections, with rays of two
/// other spotters, within the threshold of each other; `r` is the lowest
/// index of the three, so each triple is seen once. Calls `f(p1, p2, s1, s2)`.
///
/// `known[x]` (empty: none) marks entries whose ray already shares `r`'s one
/// point: a pair of two such entries adds no ray and is passed over.
fn candidate_triples(
    rays: &[RayObs],
    list: &[(f64, Point3<f64>, usize)],
    known: &[bool],
    r: usize,
    thr: f64,
    mut f: impl FnMut(Point3<f64>, Point3<f64>, usize, usize),
) {
    let known_at = |x: usize| known.get(x).copied().unwrap_or(false);
    for x in 0..list.len() {
        let (t1, p1, s1) = list[x];
        if s1 < r {
            continue;
        }
        let x_known = known_at(x);
        for (y, &(t2, p2, s2)) in list.iter().enumerate().skip(x + 1) {
            // Midpoints lie within thr/2 of the ray, so their t values
            // differ by at most their distance plus thr.
            if t2 - t1 > 2.0 * thr {
                break;
            }
            if s2 < r || (x_known && known_at(y)) {
                continue;
            }
            let (sp_r, sp1, sp2) = (rays[r].spotter_id, rays[s1].spotter_id, rays[s2].spotter_id);
            if sp1 == sp2 || sp1 == sp_r || sp2 == sp_r || (p1 - p2).norm() >= thr {
                continue;
            }
            f(p1, p2, s1, s2);
        }
    }
}

/// The third side of a triple: the two other rays meet there too. Returns
/// the triple's point (centroid of the three midpoints).
fn confirm_triple(
    rays: &[RayObs],
    p1: Point3<f64>,
    p2: Point3<f64>,
    s1: usize,
    s2: usize,
    thr: f64,
) -> Option<Point3<f64>> {
    let ap = approach(&rays[s1], &rays[s2])?;
    if ap.distance >= thr || (ap.midpoint - p1).norm() >= thr || (ap.midpoint - p2).norm() >= thr {
        return None;
    }
    Some(Point3::from(
        (p1.coords + p2.coords + ap.midpoint.coords) / 3.0,
    ))
}

/// A merged threeway point under construction.
#[derive(Debug, Clone)]
struct Cluster {
    sum: Vector3<f64>,
    n: usize,
    rays: Vec<usize>,
}

impl Cluster {
    fn centroid(&self) -> Vector3<f64> {
        self.sum / self.n as f64
    }
}

/// Final points from the merged clusters, and the twoway points from the
/// rays no threeway point used (shared by both methods).
fn finish(
    rays: &[RayObs],
    pairs: &[Pair],
    clusters: Vec<Cluster>,
    cfg: &IntersectConfig,
) -> Intersections {
    let mut used = vec![false; rays.len()];
    let mut threeway = Vec::with_capacity(clusters.len());
    for k in clusters {
        let centroid = Point3::from(k.centroid());
        let mut ids = k.rays;
        ids.sort_unstable();
        ids.dedup();
        // One ray per spotter: the one passing closest to the point.
        let dist = |i: usize| {
            let v = centroid - rays[i].origin_m;
            (v - rays[i].direction.into_inner() * v.dot(&rays[i].direction)).norm()
        };
        ids.sort_by(|&x, &y| {
            rays[x]
                .spotter_id
                .cmp(&rays[y].spotter_id)
                .then(dist(x).total_cmp(&dist(y)))
        });
        ids.dedup_by(|x, y| rays[*x].spotter_id == rays[*y].spotter_id);
        ids.sort_unstable();
        let position_m = match cfg.estimate {
            PointEstimate::Centroid => centroid,
            PointEstimate::LeastSquares => least_squares_point(rays, &ids).unwrap_or(centroid),
        };
        for &i in &ids {
            used[i] = true;
        }
        threeway.push(Point {
            position_m,
            rays: ids,
        });
    }
    let mut twoway: Vec<Point> = pairs
        .iter()
        .filter(|p| p.approach.distance < cfg.twoway_threshold_m && !used[p.a] && !used[p.b])
        .map(|p| Point {
            position_m: p.approach.midpoint,
            rays: vec![p.a, p.b],
        })
        .collect();
    // In ray order, whatever order the pairs came in.
    twoway.sort_unstable_by(|x, y| x.rays.cmp(&y.rays));
    Intersections { threeway, twoway }
}

/// The thesis's threeway step, straightforwardly: every triple, then each
/// merged into the first point whose running centroid lies within the merge
/// distance (a scan over all points so far).
pub fn intersections_from_pairs(
    rays: &[RayObs],
    pairs: &[Pair],
    cfg: &IntersectConfig,
) -> Intersections {
    let thr = cfg.threeway_threshold_m;
    let lists = ray_lists(rays, pairs, thr);
    let mut triples: Vec<(Point3<f64>, [usize; 3])> = Vec::new();
    for (r, list) in lists.iter().enumerate() {
        candidate_triples(rays, list, &[], r, thr, |p1, p2, s1, s2| {
            if let Some(c) = confirm_triple(rays, p1, p2, s1, s2, thr) {
                let mut ids = [r, s1, s2];
                ids.sort_unstable();
                triples.push((c, ids));
            }
        });
    }
    triples.sort_by_key(|a| a.1);
    let mut clusters: Vec<Cluster> = Vec::new();
    for (c, ids) in &triples {
        match clusters
            .iter_mut()
            .find(|k| (k.centroid() - c.coords).norm() < cfg.merge_distance_m)
        {
            Some(k) => {
                k.sum += c.coords;
                k.n += 1;
                k.rays.extend_from_slice(ids);
            }
            None => clusters.push(Cluster {
                sum: c.coords,
                n: 1,
                rays: ids.to_vec(),
            }),
        }
    }
    finish(rays, pairs, clusters, cfg)
}

/// The production threeway step: the same triples and merging, but a triple
/// whose three rays already belong to one point is not confirmed again (it
/// adds no ray), and points are found through a grid of merge-distance
/// cells instead of a scan. With least-squares positions the points equal
/// the reference's; with centroids they differ by far less than the noise.
pub fn intersections_from_pairs_fast(
    rays: &[RayObs],
    pairs: &[Pair],
    cfg: &IntersectConfig,
) -> Intersections {
    use std::collections::HashMap;
    let thr = cfg.threeway_threshold_m;
    let d = cfg.merge_distance_m;
    let n = rays.len();
    // Every ray's intersections in one buffer (offsets per ray), sorted by t.
    let mut offsets = vec![0usize; n + 1];
    for p in pairs.iter().filter(|p| p.approach.distance < thr) {
        offsets[p.a + 1] += 1;
        offsets[p.b + 1] += 1;
    }
    for i in 0..n {
        offsets[i + 1] += offsets[i];
    }
    let mut fill = offsets.clone();
    let mut entries = vec![(0.0, Point3::origin(), 0usize); offsets[n]];
    for p in pairs.iter().filter(|p| p.approach.distance < thr) {
        entries[fill[p.a]] = (p.approach.t1, p.approach.midpoint, p.b);
        fill[p.a] += 1;
        entries[fill[p.b]] = (p.approach.t2, p.approach.midpoint, p.a);
        fill[p.b] += 1;
    }
    for r in 0..n {
        entries[offsets[r]..offsets[r + 1]]
            .sort_unstable_by(|x, y| x.0.total_cmp(&y.0).then(x.2.cmp(&y.2)));
    }
    let mut clusters: Vec<Cluster> = Vec::new();
    // Up to three clusters of each ray (more only happens with ghosts; the
    // skip test then just skips less), and clusters by the cell of their
    // first centroid.
    const NONE: u32 = u32::MAX;
    let mut of_ray: Vec<[u32; 3]> = vec![[NONE; 3]; n];
    let mut grid: HashMap<u64, Vec<usize>, std::hash::BuildHasherDefault<CellHasher>> =
        HashMap::default();
    // Cells of twice the merge distance, so a centroid that drifted up to one
    // merge distance from where its cluster was filed is still found among
    // the 27 neighbours. A cell is packed into one u64 key.
    let cell_size = 2.0 * d;
    let cell = |p: &Vector3<f64>| {
        [
            (p.x / cell_size).floor() as i64,
            (p.y / cell_size).floor() as i64,
            (p.z / cell_size).floor() as i64,
        ]
    };
    let key = |c: [i64; 3]| {
        let part = |v: i64| (v.wrapping_add(1 << 20) as u64) & 0x1f_ffff;
        (part(c[0]) << 42) | (part(c[1]) << 21) | part(c[2])
    };
    // Triples in the reference's order: by lowest ray, then the other two.
    let mut local: Vec<([usize; 3], Point3<f64>, Point3<f64>)> = Vec::new();
    let mut known: Vec<bool> = Vec::new();
    for r in 0..n {
        local.clear();
        let list = &entries[offsets[r]..offsets[r + 1]];
        // With `r` in exactly one point, its entries whose rays are in that
        // point too pair up to triples that would be skipped below.
        known.clear();
        if let [k0, NONE, NONE] = of_ray[r]
            && k0 != NONE
        {
            known.extend(list.iter().map(|e| of_ray[e.2].contains(&k0)));
        }
        candidate_triples(rays, list, &known, r, thr, |p1, p2, s1, s2| {
            // Keep (p1, p2) in the orientation of the sorted ids.
            if s1 < s2 {
                local.push(([r, s1, s2], p1, p2));
            } else {
                local.push(([r, s2, s1], p2, p1));
            }
        });
        local.sort_unstable_by_key(|c| c.0);
        for &(ids, pa, pb) in &local {
            let [_, s1, s2] = ids;
            // A triple whose rays all belong to one point adds nothing.
            if of_ray[r]
                .iter()
                .any(|&k| k != NONE && of_ray[s1].contains(&k) && of_ray[s2].contains(&k))
            {
                continue;
            }
            let Some(c) = confirm_triple(rays, pa, pb, s1, s2, thr) else {
                continue;
            };
            let home = cell(&c.coords);
            let mut found: Option<usize> = None;
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        let Some(ks) = grid.get(&key([home[0] + dx, home[1] + dy, home[2] + dz]))
                        else {
                            continue;
                        };
                        for &k in ks {
                            if (clusters[k].centroid() - c.coords).norm() < d
                                && found.is_none_or(|f| k < f)
                            {
                                found = Some(k);
                            }
                        }
                    }
                }
            }
            let k = match found {
                Some(k) => {
                    clusters[k].sum += c.coords;
                    clusters[k].n += 1;
                    clusters[k].rays.extend_from_slice(&ids);
                    k
                }
                None => {
                    clusters.push(Cluster {
                        sum: c.coords,
                        n: 1,
                        rays: ids.to_vec(),
                    });
                    grid.entry(key(home)).or_default().push(clusters.len() - 1);
                    clusters.len() - 1
                }
            };
            let k = k as u32;
            for i in ids {
                let slots = &mut of_ray[i];
                if !slots.contains(&k)
                    && let Some(free) = slots.iter_mut().find(|x| **x == NONE)
                {
                    *free = k;
                }
            }
        }
    }
    finish(rays, pairs, clusters, cfg)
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

/// Threeway and twoway points of one frame's rays.
pub fn intersect(rays: &[RayObs], cfg: &IntersectConfig, method: Method) -> Intersections {
    match method {
        Method::Reference => intersections_from_pairs(rays, &pairs_reference(rays, cfg), cfg),
        Method::Production => {
            intersections_from_pairs_fast(rays, &pairs_production(rays, cfg), cfg)
        }
    }
}
