//! Labelling: runs of bright pixels joined to the previous row's as they
//! come (8-connected), each component's sums at its union-find root.

use crate::{Component, Detector, Run};

pub(crate) fn find(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        let p = parent[x as usize];
        parent[x as usize] = parent[p as usize];
        x = p;
    }
    x
}

impl Detector {
    /// The runs of one mask: bit i is column `x + i` of row `y`, `n`
    /// columns valid. A run open from the mask before goes on only if
    /// that mask ended right here.
    pub(crate) fn take_runs(&mut self, row: &[u8], y: u32, x: u32, n: u32, mask: u64) {
        if let Some(x0) = self.open
            && self.last_end != x
        {
            self.add_run(row, y, x0, self.last_end);
            self.open = None;
        }
        let valid = if n == 64 { u64::MAX } else { (1u64 << n) - 1 };
        let mut from = 0u32;
        loop {
            let candidates = match self.open {
                Some(_) => !mask & valid,
                None => mask,
            } & (u64::MAX << from);
            if candidates == 0 {
                break;
            }
            let j = candidates.trailing_zeros();
            match self.open {
                Some(x0) => {
                    self.add_run(row, y, x0, x + j);
                    self.open = None;
                }
                None => self.open = Some(x + j),
            }
            from = j;
        }
        self.last_end = x + n;
    }

    /// A new run `x0..x1` of `row` (row `y`), summed while the row is in
    /// cache and joined at once with the previous row's runs it touches
    /// (8-connected: columns overlapping with one pixel of slack). A run
    /// below exactly one run, the usual case, only adds to that label.
    pub(crate) fn add_run(&mut self, row: &[u8], y: u32, x0: u32, x1: u32) {
        let sum = row[x0 as usize..x1 as usize]
            .iter()
            .fold(0u64, |a, &v| a + u64::from(v));
        let mut label: Option<u32> = None;
        // The previous row's runs are sorted by column, and so are this
        // row's: the ones left of this run are left of the next one too.
        while self
            .prev_runs
            .get(self.prev_from)
            .is_some_and(|r| r.x1 < x0)
        {
            self.prev_from += 1;
        }
        for k in self.prev_from..self.prev_runs.len() {
            let r = self.prev_runs[k];
            if r.x0 > x1 {
                break;
            }
            let root = find(&mut self.parent, r.label);
            match label {
                None => label = Some(root),
                Some(l) if l != root => label = Some(self.union(l, root)),
                Some(_) => {}
            }
        }
        let run = Component {
            area: x1 - x0,
            sum,
            x_min: x0,
            x_max: x1 - 1,
            y_min: y,
            y_max: y,
        };
        let label = match label {
            Some(l) => {
                self.components[l as usize].absorb(&run);
                l
            }
            None => {
                let l = self.parent.len() as u32;
                self.parent.push(l);
                self.pending.push(l);
                self.next_due = self.next_due.min(y + self.due_after);
                self.components.push(run);
                l
            }
        };
        self.row_runs.push(Run { x0, x1, label });
    }

    /// Joins the components of roots `a` and `b` under the smaller label
    /// (the one first met in raster order); returns it.
    fn union(&mut self, a: u32, b: u32) -> u32 {
        let (keep, gone) = (a.min(b), a.max(b));
        self.parent[gone as usize] = keep;
        let g = self.components[gone as usize];
        self.components[keep as usize].absorb(&g);
        keep
    }
}
