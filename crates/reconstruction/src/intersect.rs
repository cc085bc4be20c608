//! Intersections of rays from different spotters (thesis chapter 5.3.2).
//!
//! - [`Method::Reference`]: the thesis's algorithm as written, the oracle of
//!   the tests: every pair of rays from different spotters whose closest
//!   points lie within the pair threshold inside the capture volume, then
//!   every triple of such pairs, merged into points.
//! - [`Method::Production`]: the same tests and thresholds, but a point is
//!   completed from the first pair of its rays that meets (the rays near
//!   that pair's midpoint looked up by direction), and pairs of rays that
//!   both belong to points already are never tested; it scales with the
//!   number of markers and cameras (see the `production` module).
//!
//! Both share the final step (one ray per spotter, least-squares or
//! centroid positions, twoway points from the rays no threeway point used),
//! and both order their points by their rays.

use nalgebra::{Matrix3, Point3, Unit, Vector3};

mod production;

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

/// Which search to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// The thesis's every-pair loop (the oracle).
    Reference,
    /// Seed and gather: epipolar-angle windows per camera pair, rays
    /// looked up by direction.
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

/// Closest points of two rays (Graphics Gems, as in the thesis, with the
/// determinants expanded for unit directions); `None` for (nearly)
/// parallel rays.
pub fn approach(a: &RayObs, b: &RayObs) -> Option<Approach> {
    let d1 = a.direction.into_inner();
    let d2 = b.direction.into_inner();
    let cos = d1.dot(&d2);
    // |d1 x d2|^2 for unit directions.
    let c2 = 1.0 - cos * cos;
    if c2 < 1e-14 {
        return None;
    }
    let w = b.origin_m - a.origin_m;
    let (w1, w2) = (w.dot(&d1), w.dot(&d2));
    // t1 = det[w, d2, d1 x d2] / c2, t2 = det[w, d1, d1 x d2] / c2.
    let t1 = (w1 - cos * w2) / c2;
    let t2 = (cos * w1 - w2) / c2;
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

/// Whether the lines of two rays may pass within `d` of each other: the
/// cheap test before [`approach`], from the lines' distance
/// |w . (d1 x d2)| / |d1 x d2| with a little slack for rounding; (nearly)
/// parallel lines always pass it.
fn lines_within(a: &RayObs, b: &RayObs, d: f64) -> bool {
    let c = a.direction.cross(&b.direction);
    let c2 = c.norm_squared();
    let wc = (b.origin_m - a.origin_m).dot(&c);
    let slack = d * 1.001;
    c2 < 1e-14 || wc * wc <= slack * slack * c2
}

/// Squared distance of `p` from the line of `ray` (both ways along it).
fn line_distance_squared(ray: &RayObs, p: &Point3<f64>) -> f64 {
    let v = p - ray.origin_m;
    (v - ray.direction.into_inner() * v.dot(&ray.direction)).norm_squared()
}

fn accept(rays: &[RayObs], i: usize, j: usize, cfg: &IntersectConfig) -> Option<Pair> {
    // Always lower index first, so `t1` belongs to `Pair::a`.
    let (i, j) = (i.min(j), i.max(j));
    let limit = cfg.threeway_threshold_m.max(cfg.twoway_threshold_m);
    if !lines_within(&rays[i], &rays[j], limit) {
        return None;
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
            let inv = 1.0 / d[i];
            let a = (lo[i] - o[i]) * inv;
            let b = (hi[i] - o[i]) * inv;
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
    }
    (t0 <= t1).then_some((t0, t1))
}

/// Every pair of rays from different spotters that meets, as
/// [`pairs_reference`] finds them (in another order), through per-spotter-pair
/// epipolar windows.
pub fn pairs_production(rays: &[RayObs], cfg: &IntersectConfig) -> Vec<Pair> {
    production::pairs(rays, cfg)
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
    let (threeway, used) = finish_threeway(rays, clusters, cfg);
    Intersections {
        threeway,
        twoway: twoway_points(pairs, &used, cfg),
    }
}

/// A distance that sorts (`total_cmp`).
#[derive(Debug, Clone, Copy, PartialEq)]
struct OrderedDistance(f64);

impl Eq for OrderedDistance {}

impl PartialOrd for OrderedDistance {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for OrderedDistance {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&other.0)
    }
}

/// The threeway points of the merged clusters (one ray per spotter,
/// ordered by their rays), and which rays they use.
fn finish_threeway(
    rays: &[RayObs],
    clusters: Vec<Cluster>,
    cfg: &IntersectConfig,
) -> (Vec<Point>, Vec<bool>) {
    let mut used = vec![false; rays.len()];
    let mut threeway = Vec::with_capacity(clusters.len());
    for k in clusters {
        let centroid = Point3::from(k.centroid());
        let mut ids = k.rays;
        ids.sort_unstable();
        ids.dedup();
        // One ray per spotter: the one passing closest to the point.
        let spotter = |i: usize| rays[i].spotter_id;
        let shared =
            (0..ids.len()).any(|a| ids[a + 1..].iter().any(|&y| spotter(y) == spotter(ids[a])));
        if shared {
            let dist = |i: usize| line_distance_squared(&rays[i], &centroid);
            ids.sort_by_cached_key(|&i| (spotter(i), OrderedDistance(dist(i))));
            ids.dedup_by(|x, y| spotter(*x) == spotter(*y));
            ids.sort_unstable();
        }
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
    // In ray order, whatever order the clusters were made in.
    threeway.sort_unstable_by(|x, y| x.rays.cmp(&y.rays));
    (threeway, used)
}

/// The twoway points: pairs within the twoway threshold whose rays no
/// threeway point used, in ray order.
fn twoway_points(pairs: &[Pair], used: &[bool], cfg: &IntersectConfig) -> Vec<Point> {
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
    twoway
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

/// Threeway and twoway points of one frame's rays.
pub fn intersect(rays: &[RayObs], cfg: &IntersectConfig, method: Method) -> Intersections {
    match method {
        Method::Reference => intersections_from_pairs(rays, &pairs_reference(rays, cfg), cfg),
        Method::Production => production::intersect(rays, cfg),
    }
}
