//! The `bonvol` command line: see `bonvol --help`.

use std::process::ExitCode;

/// Large allocations go to scratch files once a volume outgrows memory ([`bonvol::scratch_heap`]).
#[global_allocator]
static HEAP: bonvol::scratch_heap::ScratchHeap = bonvol::scratch_heap::ScratchHeap;

fn main() -> ExitCode {
    // Output piped into `head` and the like: end quietly when the reader goes away (as other Unix
    // tools do), instead of panicking on the first write after it.
    #[cfg(unix)]
    // SAFETY: called first thing, before any thread exists; restores the default signal action.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    bonvol_cli::run()
}

#[path = "cli/mod.rs"]
mod bonvol_cli;
