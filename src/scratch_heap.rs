//! Out-of-core memory: a global allocator that backs large allocations with unnamed scratch files,
//! so the kernel can write them out and read them back as any mapped file, instead of killing the
//! process when they outgrow the memory it is given (issue #20).
//!
//! A volume that does not fit in memory is read in place from its file ([`crate::volume::MappedSamples`]),
//! but its octree (about 5 bytes a sample) and a selection over it (3 more) are built in memory.
//! Rather than give every one of those arrays a second, file-backed form, the binary installs
//! [`ScratchHeap`] as its allocator: while it is on, every allocation of [`LARGE`] bytes or more is
//! a `MAP_SHARED` mapping of an `O_TMPFILE` file (no name, gone when unmapped) in the scratch
//! folder, and everything smaller — and everything while it is off — goes to the system allocator.
//! The tree's arrays are written once in build order and then read in the order rays need them,
//! the access pattern the page cache serves well; dirty pages count against a cgroup's limit and are
//! written back under it, which is what lets the process live in less memory than it touches.
//!
//! It is off until [`enable`] names a folder (the CLI does so from `BONVOL_SCRATCH`, or by itself
//! when [`crate::memory`] finds a volume will not fit). Which allocations are mapped is kept in a
//! fixed table, so freeing one never depends on whether the heap was on when it was made. A mapping
//! that cannot be made (no such folder, the disk full) falls back to the system allocator.

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::PathBuf;
use std::sync::atomic::{AtomicI32, AtomicU64, AtomicUsize, Ordering};

/// Allocations of at least this many bytes are mapped while the heap is on: the arrays that grow
/// with the volume, not the many small ones a frame makes.
pub const LARGE: usize = 16 << 20;

/// How many mappings can be live at once (each a slot of the table; beyond it, allocations go to
/// the system allocator). The tree and a selection hold a few dozen large arrays.
const SLOTS: usize = 1024;

/// The scratch folder, open (`-1`: the heap is off).
static FOLDER: AtomicI32 = AtomicI32::new(-1);
/// Start addresses of the live mappings (0: a free slot), and their lengths.
static MAPPED: [AtomicUsize; SLOTS] = [const { AtomicUsize::new(0) }; SLOTS];
static MAPPED_LEN: [AtomicUsize; SLOTS] = [const { AtomicUsize::new(0) }; SLOTS];
/// Bytes mapped now and at most, for reports.
static LIVE_BYTES: AtomicU64 = AtomicU64::new(0);
static PEAK_BYTES: AtomicU64 = AtomicU64::new(0);

/// The allocator the binary installs (`#[global_allocator]`); the library works under any other.
pub struct ScratchHeap;

/// The folder the heap maps into, once on; and the one it may turn on in when memory runs short.
static ENABLED_IN: std::sync::Mutex<Option<PathBuf>> = std::sync::Mutex::new(None);
static FALLBACK: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();

/// Lets [`enable_fallback`] turn the heap on in `folder` (the binary, which installed it, does).
pub fn set_fallback(folder: PathBuf) {
    let _ = FALLBACK.set(folder);
}

/// The folder large allocations go to: the one the heap is on in, else the fallback, turning the
/// heap on there (`true`: just now). None where neither is so.
pub fn enable_fallback() -> Option<(PathBuf, bool)> {
    if let Some(dir) = folder() {
        return Some((dir, false));
    }
    let dir = FALLBACK.get()?;
    enable(dir).ok().map(|()| (dir.clone(), true))
}

/// The folder the heap maps into, while it is on.
pub fn folder() -> Option<PathBuf> {
    ENABLED_IN.lock().ok()?.clone()
}

/// Turns the heap on, with unnamed files in `folder`. Fails when the folder cannot hold them.
pub fn enable(folder: &std::path::Path) -> std::io::Result<()> {
    use std::os::unix::ffi::OsStrExt;
    let path = std::ffi::CString::new(folder.as_os_str().as_bytes())?;
    // SAFETY: a NUL-terminated path; the descriptor is kept for the life of the process.
    let fd = unsafe { libc::open(path.as_ptr(), libc::O_DIRECTORY | libc::O_RDONLY | libc::O_CLOEXEC) };
    if fd < 0 {
        return Err(std::io::Error::last_os_error());
    }
    // Probe: a folder on a file system without unnamed files fails here, not at the first large
    // allocation.
    let probe = scratch_file(fd, 4096);
    if probe < 0 {
        let e = std::io::Error::last_os_error();
        // SAFETY: closing the descriptor just opened.
        unsafe { libc::close(fd) };
        return Err(e);
    }
    // SAFETY: closing the probe's descriptor; the folder's replaces any earlier one.
    unsafe { libc::close(probe) };
    if let Ok(mut at) = ENABLED_IN.lock() {
        *at = Some(folder.to_path_buf());
    }
    let old = FOLDER.swap(fd, Ordering::AcqRel);
    if old >= 0 {
        // SAFETY: the earlier folder's descriptor, no longer used.
        unsafe { libc::close(old) };
    }
    Ok(())
}

fn is_enabled() -> bool {
    FOLDER.load(Ordering::Acquire) >= 0
}

/// Bytes held in scratch mappings now, and the most held at once.
pub fn mapped_bytes() -> (u64, u64) {
    (LIVE_BYTES.load(Ordering::Relaxed), PEAK_BYTES.load(Ordering::Relaxed))
}

/// An unnamed file of `len` bytes in the folder `dir`, open read-write (negative on failure).
fn scratch_file(dir: i32, len: usize) -> i32 {
    let dot = c".";
    // SAFETY: plain system calls on descriptors this module owns.
    unsafe {
        let fd = libc::openat(dir, dot.as_ptr(), libc::O_TMPFILE | libc::O_RDWR | libc::O_CLOEXEC, 0o600);
        if fd >= 0 && libc::ftruncate(fd, len as libc::off_t) != 0 {
            libc::close(fd);
            return -1;
        }
        fd
    }
}

/// A shared mapping of a new scratch file of `len` bytes, recorded in the table; null when the heap
/// is off or the mapping cannot be made.
fn map(len: usize) -> *mut u8 {
    let dir = FOLDER.load(Ordering::Acquire);
    if dir < 0 {
        return std::ptr::null_mut();
    }
    let Some(slot) = MAPPED.iter().position(|s| s.compare_exchange(0, 1, Ordering::AcqRel, Ordering::Relaxed).is_ok())
    else {
        return std::ptr::null_mut();
    };
    let fd = scratch_file(dir, len);
    let ptr = if fd < 0 {
        libc::MAP_FAILED
    } else {
        // SAFETY: a fresh mapping of a file just sized to `len`; the mapping keeps the file alive
        // once its descriptor is closed.
        unsafe {
            let p = libc::mmap(std::ptr::null_mut(), len, libc::PROT_READ | libc::PROT_WRITE, libc::MAP_SHARED, fd, 0);
            libc::close(fd);
            if p != libc::MAP_FAILED {
                libc::madvise(p, len, libc::MADV_RANDOM);
            }
            p
        }
    };
    if ptr == libc::MAP_FAILED {
        MAPPED[slot].store(0, Ordering::Release);
        return std::ptr::null_mut();
    }
    MAPPED_LEN[slot].store(len, Ordering::Relaxed);
    MAPPED[slot].store(ptr as usize, Ordering::Release);
    let live = LIVE_BYTES.fetch_add(len as u64, Ordering::Relaxed) + len as u64;
    PEAK_BYTES.fetch_max(live, Ordering::Relaxed);
    ptr.cast()
}

/// A mapping for an allocation of `layout`, when it is large and aligned to at most a page and the
/// heap is on; else null.
fn map_large(layout: Layout) -> *mut u8 {
    if layout.size() >= LARGE && layout.align() <= 4096 {
        map(layout.size())
    } else {
        std::ptr::null_mut()
    }
}

/// Unmaps `ptr` if it is one of the table's mappings; false when it is not.
fn unmap(ptr: *mut u8) -> bool {
    let Some(slot) = MAPPED.iter().position(|s| s.load(Ordering::Acquire) == ptr as usize) else { return false };
    let len = MAPPED_LEN[slot].load(Ordering::Relaxed);
    // SAFETY: the mapping this slot recorded, unmapped once (its slot is freed after).
    unsafe { libc::munmap(ptr.cast(), len) };
    LIVE_BYTES.fetch_sub(len as u64, Ordering::Relaxed);
    MAPPED[slot].store(0, Ordering::Release);
    true
}

// SAFETY: every block handed out is either the system allocator's, with its layout, or a fresh
// page-aligned mapping at least `layout.size()` long (alignments above a page go to the system
// allocator); `dealloc` tells them apart by the table, not by the heap's state.
unsafe impl GlobalAlloc for ScratchHeap {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = map_large(layout);
        if p.is_null() {
            System.alloc(layout)
        } else {
            p
        }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        // A new file reads as zeros.
        let p = map_large(layout);
        if p.is_null() {
            System.alloc_zeroed(layout)
        } else {
            p
        }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        if layout.size() >= LARGE && unmap(ptr) {
            return;
        }
        System.dealloc(ptr, layout)
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let mapped = layout.size() >= LARGE && MAPPED.iter().any(|s| s.load(Ordering::Acquire) == ptr as usize);
        if !mapped && (new_size < LARGE || !is_enabled()) {
            return System.realloc(ptr, layout, new_size);
        }
        let new_layout = Layout::from_size_align_unchecked(new_size, layout.align());
        let new = self.alloc(new_layout);
        if !new.is_null() {
            std::ptr::copy_nonoverlapping(ptr, new, layout.size().min(new_size));
            self.dealloc(ptr, layout);
        }
        new
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A large block is a mapping that holds what is written to it, reads zeros where nothing was,
    /// keeps its contents through a realloc and leaves the table when freed; a small one is the
    /// system allocator's.
    #[test]
    fn mapped_blocks_hold_data_and_free_by_the_table() {
        let dir = tempfile::tempdir().unwrap();
        enable(dir.path()).unwrap();
        let heap = ScratchHeap;
        let layout = Layout::from_size_align(LARGE + 12345, 64).unwrap();
        // SAFETY: blocks used within their layouts and freed with them.
        unsafe {
            let p = heap.alloc_zeroed(layout);
            assert!(MAPPED.iter().any(|s| s.load(Ordering::Acquire) == p as usize), "large: mapped");
            assert_eq!((*p, *p.add(LARGE)), (0, 0));
            *p.add(LARGE) = 7;
            let q = heap.realloc(p, layout, 2 * LARGE);
            assert_eq!(*q.add(LARGE), 7, "realloc keeps the contents");
            let small = heap.alloc(Layout::from_size_align(64, 8).unwrap());
            assert!(!MAPPED.iter().any(|s| s.load(Ordering::Acquire) == small as usize), "small: system");
            heap.dealloc(small, Layout::from_size_align(64, 8).unwrap());
            heap.dealloc(q, Layout::from_size_align(2 * LARGE, 64).unwrap());
            assert!(!MAPPED.iter().any(|s| s.load(Ordering::Acquire) == q as usize), "freed");
        }
    }
}
