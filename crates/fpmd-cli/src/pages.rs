//! Large allocations on transparent huge pages (Linux).
//!
//! The per-particle arrays of a large system span thousands of 4 KiB pages, and
//! the force loop and the sort sweep them every step: more than the processor's
//! translation cache holds, so each sweep walks page tables. Where the kernel makes
//! huge pages only for memory that asks for them (`/sys/kernel/mm/transparent_hugepage/enabled`
//! set to `madvise`, the usual default), this allocator asks for every allocation of
//! [`LARGE`] to [`LARGEST`] bytes: it aligns it to a huge page and marks it with
//! `madvise(MADV_HUGEPAGE)` before anything touches it. Elsewhere, and for smaller
//! allocations, it is the system allocator. Where each number is stored changes
//! nothing that is computed.

use std::alloc::{GlobalAlloc, Layout, System};

/// The huge page size of x86-64 and of most arm64 kernels.
const HUGE: usize = 2 << 20;

/// Allocations of this size and above are aligned to and marked for huge pages.
pub const LARGE: usize = 2 * HUGE;

/// And of this size and below. Larger blocks (the arrays of systems of more than
/// about 2.8 million particles) the C library maps and unmaps itself, the sort's
/// scratch arrays afresh at every step, and huge pages for them did not make a run
/// of 10⁷ particles faster.
pub const LARGEST: usize = 32 * HUGE;

/// The allocator of the `fpmd` command (see the module docs).
pub struct HugePages;

impl HugePages {
    /// The layout `layout` is allocated with: huge-page aligned if it is large.
    fn actual(layout: Layout) -> Layout {
        if cfg!(target_os = "linux") && (LARGE..=LARGEST).contains(&layout.size()) && layout.align() < HUGE {
            // SAFETY: HUGE is a power of two, and rounding the size up to it cannot
            // overflow an isize for any size an allocation can have.
            unsafe { Layout::from_size_align_unchecked(layout.size(), HUGE) }
        } else {
            layout
        }
    }
}

/// Mark the whole huge pages inside `len` bytes from `p` for huge pages. A hint:
/// where the kernel ignores it, the pages are small ones. Only whole ones: a huge
/// page over either end of the block would be resident in full.
///
/// # Safety
/// `p..p + len` is one allocated block.
#[cfg(target_os = "linux")]
unsafe fn advise(p: *mut u8, len: usize) {
    let start = (p as usize).next_multiple_of(HUGE);
    let end = (p as usize + len) & !(HUGE - 1);
    if end > start {
        libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_HUGEPAGE);
    }
}

// SAFETY: every block comes from `System`, or from the C library's `realloc` of one
// (which `System.dealloc`, the C library's `free`, takes back whatever its
// alignment), at least as aligned and as large as asked.
unsafe impl GlobalAlloc for HugePages {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let actual = Self::actual(layout);
        let p = System.alloc(actual);
        #[cfg(target_os = "linux")]
        if !p.is_null() && actual != layout {
            advise(p, layout.size());
        }
        p
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if Self::actual(layout) == layout {
            return System.alloc_zeroed(layout);
        }
        // Zeroed after the hint, so that the first touch of each page makes a huge one.
        let p = self.alloc(layout);
        if !p.is_null() {
            std::ptr::write_bytes(p, 0, layout.size());
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, Self::actual(layout));
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: the caller guarantees `new_size`, rounded up to the alignment, fits.
        let new = Layout::from_size_align_unchecked(new_size, layout.align());
        let (was_large, is_large) = (Self::actual(layout) != layout, Self::actual(new) != new);
        #[cfg(target_os = "linux")]
        if was_large && layout.align() <= 16 {
            // The C library's own, which moves a large block by remapping its pages
            // (no copy) and keeps the alignment it guarantees (16), enough here.
            let p = libc::realloc(ptr.cast(), new_size).cast::<u8>();
            if !p.is_null() && is_large {
                advise(p, new_size);
            }
            return p;
        }
        if !was_large && !is_large {
            return System.realloc(ptr, layout, new_size);
        }
        // Into the large ones, or out of them with a large alignment: a new block,
        // and a copy.
        let p = self.alloc(new);
        if !p.is_null() {
            std::ptr::copy_nonoverlapping(ptr, p, layout.size().min(new_size));
            self.dealloc(ptr, layout);
        }
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocks_are_as_asked_and_large_ones_huge_page_aligned() {
        let a = HugePages;
        for (size, align) in [
            (8, 8),
            (LARGE - 1, 64),
            (LARGE, 8),
            (3 * LARGE + 5, 16),
            (LARGE, 4 * HUGE),
            (LARGEST + 1, 8),
        ] {
            let layout = Layout::from_size_align(size, align).unwrap();
            // SAFETY: a non-zero size; every block is freed with its layout.
            unsafe {
                let p = a.alloc_zeroed(layout);
                assert!(!p.is_null() && (p as usize).is_multiple_of(align));
                if (LARGE..=LARGEST).contains(&size) && cfg!(target_os = "linux") {
                    assert!((p as usize).is_multiple_of(HUGE), "{size} bytes");
                }
                // To a large block (or a larger one) and back: the contents stay.
                let p = a.realloc(p, layout, size.max(LARGE + 8));
                let layout = Layout::from_size_align(size.max(LARGE + 8), align).unwrap();
                let p = a.realloc(p, layout, size);
                let layout = Layout::from_size_align(size, align).unwrap();
                assert!(std::slice::from_raw_parts(p, size).iter().all(|&b| b == 0));
                p.add(size - 1).write(7);
                // Grown across the threshold and back, the contents move with it.
                let q = a.realloc(p, layout, size + LARGE);
                assert_eq!(q.add(size - 1).read(), 7);
                let grown = Layout::from_size_align(size + LARGE, align).unwrap();
                let r = a.realloc(q, grown, size);
                assert_eq!(r.add(size - 1).read(), 7);
                a.dealloc(r, layout);
            }
        }
    }
}
