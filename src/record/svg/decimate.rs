//! Min/max-preserving bucketing of a run's curves (see [the decimation](super#decimation)):
//! the run's duration split into [`MAX_POINTS`]/4 equal time buckets, and of the samples of a
//! bucket only the first, the last, the smallest and the largest kept, so spikes survive.

/// The most points a curve has in the figure.
pub const MAX_POINTS: usize = 2000;
pub(super) const BUCKETS: usize = MAX_POINTS / 4;

/// A kept sample of one series: its index in the recorded sequence, time and value.
#[derive(Debug, Clone, Copy, Default)]
struct Kept {
    index: u64,
    t: f64,
    v: f64,
}

#[derive(Debug, Clone, Copy, Default)]
struct M4 {
    first: Kept,
    last: Kept,
    min: Kept,
    max: Kept,
}

/// Min/max-preserving bucketing of all series at once (they share the sample times).
pub(super) struct Reducer {
    t_end: f64,
    series: usize,
    count: u64,
    used: Vec<bool>,
    /// bucket-major: bucket b, series s at b · series + s
    cells: Vec<M4>,
}

impl Reducer {
    pub(super) fn new(t_end: f64, series: usize) -> Self {
        Reducer {
            t_end,
            series,
            count: 0,
            used: vec![false; BUCKETS],
            cells: vec![M4::default(); BUCKETS * series],
        }
    }

    fn bucket(&self, t: f64) -> usize {
        // `as` saturates: negative times go to the first bucket, late ones to the last
        ((t / self.t_end * BUCKETS as f64).floor() as usize).min(BUCKETS - 1)
    }

    pub(super) fn push(&mut self, t: f64, values: &[f64]) {
        debug_assert_eq!(values.len(), self.series);
        let b = self.bucket(t);
        let index = self.count;
        self.count += 1;
        let cells = &mut self.cells[b * self.series..(b + 1) * self.series];
        let fresh = !self.used[b];
        self.used[b] = true;
        for (c, &v) in cells.iter_mut().zip(values) {
            let k = Kept { index, t, v };
            if fresh {
                *c = M4 {
                    first: k,
                    last: k,
                    min: k,
                    max: k,
                };
            } else {
                c.last = k;
                if v < c.min.v {
                    c.min = k;
                }
                if v > c.max.v {
                    c.max = k;
                }
            }
        }
    }

    /// The kept (t, value) points of series `s`, in recording order.
    pub(super) fn points(&self, s: usize) -> Vec<(f64, f64)> {
        let mut out = Vec::new();
        for b in (0..BUCKETS).filter(|&b| self.used[b]) {
            let c = self.cells[b * self.series + s];
            let mut four = [c.first, c.min, c.max, c.last];
            four.sort_by_key(|k| k.index);
            let mut last = None;
            for k in four {
                if last != Some(k.index) {
                    out.push((k.t, k.v));
                    last = Some(k.index);
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reducer_keeps_first_last_and_extremes() {
        let mut r = Reducer::new(1.0, 2);
        let n = 100_000u64;
        for k in 0..n {
            let t = k as f64 / (n - 1) as f64;
            let mut v = (t * 40.0).sin();
            if k == 31_337 {
                v = 7.0;
            }
            if k == 77_777 {
                v = -9.0;
            }
            r.push(t, &[v, k as f64]);
        }
        let p = r.points(0);
        assert!(p.len() <= MAX_POINTS);
        assert!(p.contains(&(31_337.0 / (n - 1) as f64, 7.0)));
        assert!(p.contains(&(77_777.0 / (n - 1) as f64, -9.0)));
        assert_eq!(p[0].0, 0.0);
        assert_eq!(p.last().unwrap().0, 1.0);
        assert!(p.windows(2).all(|w| w[0].0 < w[1].0), "in time order");
        // a monotonic series keeps each bucket's first and last sample only
        let q = r.points(1);
        assert_eq!(q.len(), 2 * BUCKETS);
        // few samples are all kept
        let mut few = Reducer::new(1.0, 1);
        for k in 0..=100 {
            few.push(k as f64 / 100.0, &[(k % 7) as f64]);
        }
        assert_eq!(few.points(0).len(), 101);
    }
}
