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
    Approach, Cluster, IntersectConfig, Intersections, Pair, RayObs, accept, approach,
    finish_threeway, inside, line_distance_squared, twoway_points,
};

mod fan;
mod grid;
#[cfg(test)]
mod tests;
mod windows;

use fan::Fan;
use grid::Grid;
use windows::{Groups, Scratch, scan_pair};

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
