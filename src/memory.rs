//! What a volume will cost in memory, checked before its samples are allocated, against what the
//! machine has: a header that claims a volume the machine cannot hold is refused with what it would
//! need, instead of growing until the kernel kills the process.
//!
//! The estimate is the larger of two peaks (all time steps): loading — the samples as `f32` while
//! they are decoded and narrowed ([`crate::volume::Samples`]) beside the file's bytes or the narrowed
//! copy, whichever is larger — and rendering — the samples held (at most `f32`: whether they narrow
//! is known only once decoded) with one time step's octree (node records, the kept fits of levels 2
//! and up and the others' errors, from the closed-form node count) and a selection's per-node state.
//! Method buffers (GPU copies, textures) are
//! checked against the device's own budget where they are made. Available memory is the kernel's
//! `MemAvailable`; `BONVOL_MEMORY` (bytes, or with a K/M/G suffix) overrides it.

use crate::tree::layout::bon_nodes_per_level;
use crate::tree::{BonNode, NodeFit};
use crate::volume::VolumeError;

/// Selection state per node while a selection is made (decision, accepted bound, trilinear bound,
/// queue position, whether drawn cell by cell), bytes: the optical rule's at a target above zero,
/// the most any rule holds (at a zero target it keeps no bounds, 2 bytes a node).
const SELECTION_BYTES_PER_NODE: u64 = 22;

/// Bytes holding a volume of `dims × time_steps` samples needs, read from a file that stores
/// `file_bytes_per_sample` bytes per sample (0 when generated).
pub fn needed(dims: [usize; 3], time_steps: usize, file_bytes_per_sample: usize) -> u64 {
    let step: u64 = dims.iter().map(|&n| n as u64).product();
    let total = step * time_steps.max(1) as u64;
    // The narrowed copy is at most 2 bytes a sample, or none when the values stay f32.
    let beside_f32 = (file_bytes_per_sample as u64).max(2);
    let loading = total * (4 + beside_f32);
    let rendering = total * 4 + tree_bytes(dims);
    loading.max(rendering)
}

/// What one time step's octree and a selection over it hold.
fn tree_bytes(dims: [usize; 3]) -> u64 {
    let cells = dims.map(|n| n.saturating_sub(1) as u32);
    let per_level = bon_nodes_per_level(cells);
    let nodes: u64 = per_level.iter().sum();
    let kept_fits: u64 = per_level.iter().skip(2).sum();
    // The nodes of level 2 and up keep their box, their fit and their first child's index (4 bytes);
    // the others only their two errors (4 bytes), their box following from their parent's.
    let kept = (std::mem::size_of::<BonNode>() + std::mem::size_of::<NodeFit>() + 4) as u64;
    let refitted = nodes - kept_fits;
    // The fit index, 12 bytes per 64 nodes, and the parent search's, 4 per 32; the selection's drawn
    // cells, a bit per sample.
    let index = nodes.div_ceil(64) * 12 + nodes.div_ceil(32) * 4;
    let drawn_cells = dims.iter().map(|&n| n as u64).product::<u64>().div_ceil(64) * 8;
    nodes * SELECTION_BYTES_PER_NODE + drawn_cells + kept_fits * kept + refitted * 4 + index
}

/// Whether a copy of the volume fits in memory as it is, scratch files aside (a question: it turns
/// nothing on).
pub fn copy_fits(dims: [usize; 3], time_steps: usize, file_bytes_per_sample: usize) -> bool {
    available().ok().flatten().is_none_or(|a| needed(dims, time_steps, file_bytes_per_sample) <= a)
}

/// Refuses a volume whose [`needed`] bytes exceed the memory available.
pub fn check(dims: [usize; 3], time_steps: usize, file_bytes_per_sample: usize) -> Result<(), VolumeError> {
    fits(dims, time_steps, needed(dims, time_steps, file_bytes_per_sample))
}

/// [`check`] for a volume read in place from its file ([`crate::volume::MappedSamples`]): its
/// samples live in the page cache, which gives them back under pressure, so only one time step's
/// octree and a selection must fit.
pub fn check_mapped(dims: [usize; 3], time_steps: usize) -> Result<(), VolumeError> {
    fits(dims, time_steps, needed_in_place(dims))
}

/// What holding a volume read in place from its file needs: one time step's octree and a
/// selection (its samples live in the page cache).
pub fn needed_in_place(dims: [usize; 3]) -> u64 {
    tree_bytes(dims)
}

/// The most memory this process has held resident so far, bytes (None where unknown).
pub fn peak_rss() -> Option<u64> {
    // SAFETY: a zeroed struct the call fills.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    (unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) } == 0).then(|| usage.ru_maxrss as u64 * 1024)
}

/// Whether `need` bytes fit in the memory available, or in it and the scratch folder's free space
/// once large allocations go there ([`crate::scratch_heap`], turned on here when the binary allows).
fn fits(dims: [usize; 3], time_steps: usize, need: u64) -> Result<(), VolumeError> {
    let Some(available) = available()? else { return Ok(()) };
    if need <= available {
        return Ok(());
    }
    if let Some((dir, now)) = crate::scratch_heap::enable_fallback() {
        if need <= available.saturating_add(free_space(&dir).unwrap_or(0)) {
            if now {
                eprintln!(
                    "bonvol: {} needed, {} of memory available: out of core, large arrays in scratch files in {}",
                    human(need),
                    human(available),
                    dir.display()
                );
            }
            return Ok(());
        }
    }
    Err(VolumeError::OutOfMemory { dims, time_steps, need, available })
}

/// Free bytes on the file system holding `dir`.
fn free_space(dir: &std::path::Path) -> Option<u64> {
    use std::os::unix::ffi::OsStrExt;
    let path = std::ffi::CString::new(dir.as_os_str().as_bytes()).ok()?;
    // SAFETY: a NUL-terminated path and a zeroed struct the call fills.
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    (unsafe { libc::statvfs(path.as_ptr(), &mut st) } == 0).then(|| st.f_bavail as u64 * st.f_frsize as u64)
}

/// Memory available to this process: `BONVOL_MEMORY`, else the kernel's `MemAvailable`, or less
/// where the process's cgroup allows less (None where neither is known: no check).
fn available() -> Result<Option<u64>, VolumeError> {
    if let Ok(text) = std::env::var("BONVOL_MEMORY") {
        return parse_bytes(&text).map(Some).ok_or(VolumeError::BadMemoryLimit(text));
    }
    let Ok(info) = std::fs::read_to_string("/proc/meminfo") else { return Ok(None) };
    let kib = info
        .lines()
        .find_map(|l| l.strip_prefix("MemAvailable:"))
        .and_then(|v| v.trim().strip_suffix("kB"))
        .and_then(|v| v.trim().parse::<u64>().ok());
    let machine = kib.map(|k| k.saturating_mul(1024));
    Ok(match (machine, cgroup_room()) {
        (Some(m), Some(c)) => Some(m.min(c)),
        (m, c) => m.or(c),
    })
}

/// What the process's memory cgroup leaves: its limit less the anonymous memory its processes
/// hold (the page cache it also counts is given back under pressure). v2 and v1; None without a
/// limit.
fn cgroup_room() -> Option<u64> {
    let groups = std::fs::read_to_string("/proc/self/cgroup").ok()?;
    cgroup_room_in(&groups, |p| std::fs::read_to_string(p).ok())
}

/// [`cgroup_room`] from the text of `/proc/self/cgroup` and a reader of the cgroup files.
fn cgroup_room_in(groups: &str, read: impl Fn(&str) -> Option<String>) -> Option<u64> {
    let stat_value = |stat: &str, key: &str| {
        stat.lines()
            .find_map(|l| l.strip_prefix(key).and_then(|v| v.strip_prefix(' ')))
            .and_then(|v| v.trim().parse::<u64>().ok())
    };
    let number = |p: &str| read(p).and_then(|t| t.trim().parse::<u64>().ok());
    for line in groups.lines() {
        let mut parts = line.splitn(3, ':');
        let (_, controllers, path) = (parts.next()?, parts.next()?, parts.next()?);
        let (limit, anon) = if controllers.is_empty() {
            let dir = format!("/sys/fs/cgroup{path}");
            let anon = read(&format!("{dir}/memory.stat")).and_then(|s| stat_value(&s, "anon"));
            (number(&format!("{dir}/memory.max")), anon)
        } else if controllers.split(',').any(|c| c == "memory") {
            let dir = format!("/sys/fs/cgroup/memory{path}");
            let anon = read(&format!("{dir}/memory.stat")).and_then(|s| stat_value(&s, "total_rss"));
            (number(&format!("{dir}/memory.limit_in_bytes")), anon)
        } else {
            continue;
        };
        // v2 writes "max" for no limit (not a number); v1 a number near 2^63.
        if let Some(limit) = limit.filter(|&l| l < 1 << 62) {
            return Some(limit.saturating_sub(anon.unwrap_or(0)));
        }
    }
    None
}

/// Bytes for a person: `1.2 GB`, `340 MB`, `12 kB`.
pub fn human(bytes: u64) -> String {
    let b = bytes as f64;
    if b >= 1e9 {
        format!("{:.1} GB", b / 1e9)
    } else if b >= 1e6 {
        format!("{:.0} MB", b / 1e6)
    } else {
        format!("{:.0} kB", b / 1e3)
    }
}

/// `123`, `64K`, `512M`, `8G` (binary multiples) as bytes.
fn parse_bytes(text: &str) -> Option<u64> {
    let t = text.trim();
    let (digits, shift) = match t.char_indices().last()? {
        (i, 'k' | 'K') => (&t[..i], 10),
        (i, 'm' | 'M') => (&t[..i], 20),
        (i, 'g' | 'G') => (&t[..i], 30),
        _ => (t, 0),
    };
    digits.trim().parse::<u64>().ok()?.checked_mul(1 << shift)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tree::BonTree;
    use crate::volume::synthetic::Synthetic;

    #[test]
    fn byte_suffixes() {
        assert_eq!(parse_bytes("123"), Some(123));
        assert_eq!(parse_bytes("64K"), Some(64 << 10));
        assert_eq!(parse_bytes(" 3g "), Some(3 << 30));
        assert_eq!(parse_bytes("12Q"), None);
        assert_eq!(parse_bytes("-1M"), None);
    }

    /// The room a cgroup leaves is its limit less its anonymous memory, v1 and v2; none without a
    /// limit ("max", v1's 2^63) or a memory controller.
    #[test]
    fn cgroup_room_from_v1_and_v2() {
        let files = |want: &'static [(&'static str, &'static str)]| {
            move |p: &str| want.iter().find(|(k, _)| *k == p).map(|(_, v)| v.to_string())
        };
        let v2 = files(&[
            ("/sys/fs/cgroup/app/memory.max", "800000000\n"),
            ("/sys/fs/cgroup/app/memory.stat", "anon 300000000\nfile 5\n"),
        ]);
        assert_eq!(cgroup_room_in("0::/app\n", v2), Some(500_000_000));
        let v2_unlimited = files(&[("/sys/fs/cgroup/app/memory.max", "max\n")]);
        assert_eq!(cgroup_room_in("0::/app\n", v2_unlimited), None);
        let v1 = files(&[
            ("/sys/fs/cgroup/memory/job/memory.limit_in_bytes", "268435456\n"),
            ("/sys/fs/cgroup/memory/job/memory.stat", "cache 1\nrss 9\ntotal_rss 68435456\n"),
        ]);
        assert_eq!(cgroup_room_in("5:cpu:/\n4:memory:/job\n0::/\n", v1), Some(200_000_000));
        let v1_unlimited = files(&[("/sys/fs/cgroup/memory/job/memory.limit_in_bytes", "9223372036854771712\n")]);
        assert_eq!(cgroup_room_in("4:memory:/job\n", v1_unlimited), None);
        assert_eq!(cgroup_room_in("3:cpuset:/\n", files(&[])), None);
    }

    /// The octree part of the estimate covers what a built tree holds, and not much more.
    #[test]
    fn the_estimate_covers_a_built_tree() {
        for spec in ["sphere:33", "odd:17x5x129", "hipip-like:20x21x22"] {
            let v = Synthetic::parse(spec).unwrap().generate().unwrap();
            let tree = BonTree::build(&v, 0, None).unwrap();
            let estimate = tree_bytes(v.dims());
            let built = tree.bytes() as u64 + tree.node_count() as u64 * SELECTION_BYTES_PER_NODE;
            assert!(estimate >= built && estimate <= built + built / 4, "{spec}: {estimate} vs {built}");
        }
    }

    /// A 1024³ byte volume needs at most about 9.9 GB while it renders: 4.3 GB of samples were they
    /// f32, 3.4 GB of selection state, 1.5 GB of the kept nodes' boxes, fits and first children's
    /// indices, and 0.54 GB of the others' errors (a byte volume's samples narrow to 1.1 GB).
    #[test]
    fn a_gigavoxel_needs_its_gigabytes() {
        let need = needed([1024; 3], 1, 1) as f64 / 1e9;
        assert!((9.6..10.2).contains(&need), "{need} GB");
    }
}
