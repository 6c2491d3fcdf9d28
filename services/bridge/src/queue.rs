//! A bounded queue that drops its oldest item when full. Pure.
//!
//! The bridge's iceoryx2 side pushes into it and never waits; the Zenoh side pops. When the
//! network is slower than the robot, the oldest samples go first and are counted: a remote
//! viewer sees fresh data late rather than the robot seeing a full queue.

use std::collections::VecDeque;

/// A bounded FIFO that drops its oldest item to make room.
#[derive(Debug, Clone)]
pub struct DropOldest<T> {
    items: VecDeque<T>,
    capacity: usize,
    n_dropped: u64,
}

impl<T> DropOldest<T> {
    /// An empty queue holding at most `capacity` items (at least 1).
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(1);
        Self {
            items: VecDeque::with_capacity(capacity),
            capacity,
            n_dropped: 0,
        }
    }

    /// Adds `item`; when full, the oldest is dropped first (and counted). Never waits.
    pub fn push(&mut self, item: T) {
        if self.items.len() == self.capacity {
            self.items.pop_front();
            self.n_dropped += 1;
        }
        self.items.push_back(item);
    }

    /// The oldest item, if any.
    pub fn pop(&mut self) -> Option<T> {
        self.items.pop_front()
    }

    /// Items waiting.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// Whether nothing waits.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Items dropped so far to make room.
    pub fn n_dropped(&self) -> u64 {
        self.n_dropped
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn the_oldest_goes_first_and_is_counted() {
        let mut q = DropOldest::new(3);
        for i in 0..5 {
            q.push(i);
        }
        assert_eq!((q.len(), q.n_dropped()), (3, 2));
        assert_eq!(q.pop(), Some(2));
        assert_eq!(q.pop(), Some(3));
        assert_eq!(q.pop(), Some(4));
        assert_eq!(q.pop(), None);
        assert!(q.is_empty());
    }

    proptest! {
        #[test]
        fn never_more_than_capacity_and_nothing_lost_uncounted(
            ops in proptest::collection::vec(proptest::bool::ANY, 0..300),
            capacity in 1usize..20,
        ) {
            let mut q = DropOldest::new(capacity);
            let (mut pushed, mut popped, mut last) = (0u64, 0u64, None);
            for push in ops {
                if push {
                    q.push(pushed);
                    pushed += 1;
                } else if let Some(v) = q.pop() {
                    // FIFO: strictly increasing.
                    prop_assert!(last.is_none_or(|l| v > l));
                    last = Some(v);
                    popped += 1;
                }
                prop_assert!(q.len() <= capacity);
                prop_assert_eq!(pushed, popped + q.n_dropped() + q.len() as u64);
            }
        }
    }
}
