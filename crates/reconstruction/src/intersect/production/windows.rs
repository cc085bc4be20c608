//! The seeds' windows: rays grouped by spotter, and for a pair of
//! spotters, each ray's window of the other's rays that may meet it inside
//! the volume, by the angle of their epipolar half-planes about the
//! baseline.

use nalgebra::{Point3, Vector3};

use crate::intersect::{IntersectConfig, RayObs, box_span, lines_within, pseudo_angle};

/// One spotter's rays.
#[derive(Debug)]
pub(super) struct Group {
    /// Ray indices, ascending.
    pub(super) rays: Vec<usize>,
    /// The spotter's centre (its first ray's origin).
    pub(super) origin: Point3<f64>,
    /// Whether all its rays share that origin (else no windows and no fan).
    pub(super) same_origin: bool,
}

/// Rays grouped by spotter (ascending id), with where each enters the
/// volume grown by `grow_m` (`None`: it misses it and meets nothing).
#[derive(Debug)]
pub(super) struct Groups {
    pub(super) groups: Vec<Group>,
    t_in: Vec<Option<f64>>,
    /// The largest distance any window must allow, metres.
    pub(super) grow_m: f64,
    min_range_m: f64,
}

impl Groups {
    pub(super) fn new(rays: &[RayObs], cfg: &IntersectConfig) -> Groups {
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
pub(super) fn scan_pair(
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
pub(super) fn perpendiculars(u: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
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
pub(super) struct Scratch {
    angles: Vec<(f64, usize)>,
    window: Vec<usize>,
}
