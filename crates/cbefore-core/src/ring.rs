//! Fixed-capacity ring buffer: the storage under every rolling statistic. Allocates once.

use alloc::vec;
use alloc::vec::Vec;
use serde::{Deserialize, Serialize};

/// A ring of the last `capacity` values, oldest first.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Ring {
    buf: Vec<f64>,
    head: usize,
    len: usize,
}

impl Ring {
    /// A ring holding up to `capacity` (>= 1) values.
    pub fn new(capacity: usize) -> Self {
        Self {
            buf: vec![0.0; capacity.max(1)],
            head: 0,
            len: 0,
        }
    }

    /// Capacity.
    pub fn capacity(&self) -> usize {
        self.buf.len()
    }

    /// Values held.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when nothing is held.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// True when `len == capacity`.
    pub fn is_full(&self) -> bool {
        self.len == self.buf.len()
    }

    /// Appends `v`; returns the value pushed out when the ring was full.
    pub fn push(&mut self, v: f64) -> Option<f64> {
        let cap = self.buf.len();
        let idx = (self.head + self.len) % cap;
        if self.len == cap {
            let old = self.buf[self.head];
            self.buf[self.head] = v;
            self.head = (self.head + 1) % cap;
            Some(old)
        } else {
            self.buf[idx] = v;
            self.len += 1;
            None
        }
    }

    /// The `k`-th newest value (`k = 0` is the last pushed).
    pub fn newest(&self, k: usize) -> Option<f64> {
        if k >= self.len {
            return None;
        }
        let cap = self.buf.len();
        Some(self.buf[(self.head + self.len - 1 - k) % cap])
    }

    /// Values oldest first.
    pub fn iter(&self) -> impl Iterator<Item = f64> + '_ {
        let cap = self.buf.len();
        (0..self.len).map(move |k| self.buf[(self.head + k) % cap])
    }

    /// Index of the slot that the next push writes (0 after every `capacity` pushes when full).
    pub fn head(&self) -> usize {
        self.head
    }

    /// Internal invariants hold (for restored snapshots).
    pub fn is_consistent(&self) -> bool {
        !self.buf.is_empty() && self.head < self.buf.len() && self.len <= self.buf.len()
    }

    /// Forgets all values (keeps the allocation).
    pub fn clear(&mut self) {
        self.head = 0;
        self.len = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn push_evicts_oldest() {
        let mut r = Ring::new(3);
        assert_eq!(r.push(1.0), None);
        assert_eq!(r.push(2.0), None);
        assert_eq!(r.push(3.0), None);
        assert_eq!(r.push(4.0), Some(1.0));
        assert_eq!(r.iter().collect::<Vec<_>>(), vec![2.0, 3.0, 4.0]);
        assert_eq!(r.newest(0), Some(4.0));
        assert_eq!(r.newest(2), Some(2.0));
        assert_eq!(r.newest(3), None);
        r.clear();
        assert!(r.is_empty());
    }
}
