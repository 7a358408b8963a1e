//! A fixed-capacity, allocation-free vector for small queues of `Copy` items.

/// Up to `N` items in insertion order; `push` fails when full.
#[derive(Clone, Copy)]
pub(crate) struct FixedVec<T: Copy, const N: usize> {
    items: [Option<T>; N],
    len: usize,
}

impl<T: Copy, const N: usize> FixedVec<T, N> {
    pub(crate) const fn new() -> Self {
        FixedVec {
            items: [None; N],
            len: 0,
        }
    }

    pub(crate) fn len(&self) -> usize {
        self.len
    }

    pub(crate) fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Appends `item`; gives it back if the vector is full.
    pub(crate) fn push(&mut self, item: T) -> Result<(), T> {
        if self.len == N {
            return Err(item);
        }
        self.items[self.len] = Some(item);
        self.len += 1;
        Ok(())
    }

    /// The item at `i`, if any.
    pub(crate) fn get(&self, i: usize) -> Option<T> {
        if i < self.len {
            self.items[i]
        } else {
            None
        }
    }

    /// Removes and returns the item at `i`, shifting later ones down.
    pub(crate) fn remove(&mut self, i: usize) -> Option<T> {
        let item = self.get(i)?;
        self.items.copy_within(i + 1..self.len, i);
        self.len -= 1;
        self.items[self.len] = None;
        Some(item)
    }

    pub(crate) fn iter(&self) -> impl Iterator<Item = T> + '_ {
        self.items[..self.len].iter().flatten().copied()
    }
}

#[cfg(test)]
mod tests {
    use super::FixedVec;

    #[test]
    fn push_remove_in_order() {
        let mut v = FixedVec::<u8, 3>::new();
        assert!(v.is_empty());
        v.push(1).unwrap();
        v.push(2).unwrap();
        v.push(3).unwrap();
        assert_eq!(v.push(4), Err(4));
        assert_eq!(v.remove(1), Some(2));
        assert_eq!(v.iter().collect::<Vec<_>>(), vec![1, 3]);
        assert_eq!(v.remove(5), None);
        assert_eq!(v.remove(0), Some(1));
        assert_eq!(v.get(0), Some(3));
        assert_eq!(v.len(), 1);
    }
}
