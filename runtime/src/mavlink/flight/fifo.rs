//! A fixed-capacity first-in first-out queue of `Copy` items, allocation-free: the takeover's
//! events waiting for a tick of their own, and the ground station's texts.

/// At most `N` items, oldest first; a push onto a full queue is refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fifo<T, const N: usize> {
    slots: [Option<T>; N],
}

impl<T: Copy, const N: usize> Default for Fifo<T, N> {
    fn default() -> Self {
        Fifo { slots: [None; N] }
    }
}

impl<T: Copy, const N: usize> Fifo<T, N> {
    /// Queues `item`; `false` (and the item dropped) when the queue is full.
    pub fn push(&mut self, item: T) -> bool {
        match self.slots.iter_mut().find(|s| s.is_none()) {
            Some(slot) => {
                *slot = Some(item);
                true
            }
            None => false,
        }
    }

    /// The oldest item, taken off the queue.
    pub fn pop(&mut self) -> Option<T> {
        let item = self.slots[0].take();
        self.slots.rotate_left(1);
        item
    }

    /// Nothing queued.
    pub fn is_empty(&self) -> bool {
        self.slots[0].is_none()
    }
}

#[cfg(test)]
mod tests {
    use super::Fifo;

    #[test]
    fn items_come_out_in_order_and_a_full_queue_refuses_more() {
        let mut q = Fifo::<u8, 2>::default();
        assert!(q.is_empty() && q.pop().is_none());
        assert!(q.push(1) && q.push(2) && !q.push(3));
        assert_eq!((q.pop(), q.pop(), q.pop()), (Some(1), Some(2), None));
        assert!(q.push(4) && !q.is_empty());
        assert_eq!(q.pop(), Some(4));
    }
}
