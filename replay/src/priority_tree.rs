//! Sum tree and min tree over the leaves p_i^alpha, plus a max tree over the raw
//! priorities p_i, in one array-backed binary tree. Each update recomputes the path to
//! the root from the children, so totals never drift however many updates happen.

/// Binary trees over `capacity` leaves; an empty leaf counts 0 in the sum, +inf in the
/// min and 0 in the max.
#[derive(Clone, Debug)]
pub struct PriorityTree {
    leaves: usize,
    sum: Vec<f64>,
    min: Vec<f64>,
    max: Vec<f64>,
}

impl PriorityTree {
    /// A tree with `capacity` empty leaves.
    pub fn new(capacity: usize) -> Self {
        let leaves = capacity.max(1).next_power_of_two();
        Self {
            leaves,
            sum: vec![0.0; 2 * leaves],
            min: vec![f64::INFINITY; 2 * leaves],
            max: vec![0.0; 2 * leaves],
        }
    }

    /// Sets leaf `index` to `value` (= p^alpha, sampled in proportion) with raw
    /// priority `raw` (tracked for the max).
    pub fn set(&mut self, index: usize, value: f64, raw: f64) {
        let mut node = index + self.leaves;
        self.sum[node] = value;
        self.min[node] = value;
        self.max[node] = raw;
        while node > 1 {
            node /= 2;
            let (l, r) = (2 * node, 2 * node + 1);
            self.sum[node] = self.sum[l] + self.sum[r];
            self.min[node] = self.min[l].min(self.min[r]);
            self.max[node] = self.max[l].max(self.max[r]);
        }
    }

    /// Leaf `index`'s value p^alpha (0 when empty).
    pub fn value(&self, index: usize) -> f64 {
        self.sum[index + self.leaves]
    }

    /// Leaf `index`'s raw priority (0 when empty).
    pub fn raw(&self, index: usize) -> f64 {
        self.max[index + self.leaves]
    }

    /// Sum of all leaf values.
    pub fn total(&self) -> f64 {
        self.sum[1]
    }

    /// Smallest non-empty leaf value (+inf when all are empty).
    pub fn min(&self) -> f64 {
        self.min[1]
    }

    /// Largest raw priority (0 when all are empty).
    pub fn max_raw(&self) -> f64 {
        self.max[1]
    }

    /// The leaf where the running sum of values first exceeds `mass` (0 <= mass <
    /// total). Never returns an empty leaf while the total is positive.
    pub fn find(&self, mut mass: f64) -> usize {
        let mut node = 1;
        while node < self.leaves {
            let left = 2 * node;
            if mass < self.sum[left] || self.sum[left + 1] == 0.0 {
                node = left;
            } else {
                mass -= self.sum[left];
                node = left + 1;
            }
        }
        node - self.leaves
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn totals_follow_updates_exactly() {
        let mut tree = PriorityTree::new(5);
        for (i, v) in [1.0, 2.0, 3.0, 4.0, 5.0].iter().enumerate() {
            tree.set(i, *v, *v * 10.0);
        }
        assert_eq!(tree.total(), 15.0);
        assert_eq!(tree.min(), 1.0);
        assert_eq!(tree.max_raw(), 50.0);
        tree.set(4, 0.5, 5.0);
        assert_eq!(tree.total(), 10.5);
        assert_eq!(tree.min(), 0.5);
        assert_eq!(tree.max_raw(), 40.0);
        assert_eq!(tree.find(0.0), 0);
        assert_eq!(tree.find(0.999), 0);
        assert_eq!(tree.find(1.0), 1);
        assert_eq!(tree.find(10.4), 4);
        // Mass at or past the total (rounding) still lands on a non-empty leaf.
        assert_eq!(tree.find(10.5), 4);
        assert_eq!(tree.find(1e9), 4);
    }
}
