//! A global allocator that counts the heap allocations (and reallocations) of the calling
//! thread, for the tests that check that a code path allocates nothing.
//!
//! One source for every test binary that needs it (the allocation crate's and the root
//! crate's), included with `#[path = …] mod counting_alloc;`; including it installs the
//! allocator for that binary. The count is per thread because the tests of one binary run on
//! parallel threads: a global count would see the other tests' allocations. The thread-local is
//! const-initialised, so reading or bumping it never allocates, not even on a thread's first
//! allocation.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// The system allocator, counting each allocation and reallocation of the calling thread.
pub struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

// SAFETY: every call is forwarded unchanged to the system allocator; the count is a side effect
// that touches no allocator state (`try_with`: a thread being torn down is not counted).
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// The heap allocations and reallocations the calling thread has made so far.
pub fn allocations() -> u64 {
    ALLOCATIONS.with(|c| c.get())
}
