//! [`Memo`]: a value derived from a row's own data that travels with the row in memory, so that
//! a later stage need not derive it again.

use std::sync::Arc;

/// A derived value carried with a row in memory only. It is never written, read, hashed or
/// compared: rows read back from Parquet have none, two rows are equal whatever their memos
/// hold, and every consumer derives the value itself when the memo is empty, with the same
/// result. So a memo can make a stage faster but never change what it writes.
#[derive(Clone)]
pub struct Memo<T>(Option<Arc<T>>);

impl<T> Memo<T> {
    pub fn new(value: Arc<T>) -> Self {
        Self(Some(value))
    }

    pub fn none() -> Self {
        Self(None)
    }

    pub fn get(&self) -> Option<&Arc<T>> {
        self.0.as_ref()
    }
}

impl<T> Default for Memo<T> {
    fn default() -> Self {
        Self::none()
    }
}

/// Always equal: a memo is no part of the row's value.
impl<T> PartialEq for Memo<T> {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl<T> std::fmt::Debug for Memo<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.is_some() { "Memo(held)" } else { "Memo(none)" })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn memos_never_make_rows_differ() {
        let held = Memo::new(Arc::new(vec![1u32, 2]));
        assert_eq!(held, Memo::none());
        assert_eq!(held.get().map(|v| v.len()), Some(2));
        assert!(Memo::<Vec<u32>>::default().get().is_none());
        assert_eq!(format!("{held:?} {:?}", Memo::<u8>::none()), "Memo(held) Memo(none)");
    }
}
