//! Shared fuzz checks; `checks.rs` is included by `crates/cbefore-core/tests/fuzz_regressions.rs`,
//! `tlog_checks.rs` by `crates/cbefore-mavlink/tests/fuzz_regressions.rs`.
pub mod checks;
pub mod tlog_checks;

/// A counting global allocator (each target installs one; see `counting_allocator!`).
#[macro_export]
macro_rules! counting_allocator {
    () => {
        struct Counting;
        static ALLOCS: ::std::sync::atomic::AtomicUsize = ::std::sync::atomic::AtomicUsize::new(0);
        // SAFETY: delegates every call to System unchanged; only counts them.
        unsafe impl ::std::alloc::GlobalAlloc for Counting {
            unsafe fn alloc(&self, layout: ::std::alloc::Layout) -> *mut u8 {
                ALLOCS.fetch_add(1, ::std::sync::atomic::Ordering::Relaxed);
                unsafe { ::std::alloc::System.alloc(layout) }
            }
            unsafe fn dealloc(&self, ptr: *mut u8, layout: ::std::alloc::Layout) {
                unsafe { ::std::alloc::System.dealloc(ptr, layout) }
            }
            unsafe fn realloc(
                &self,
                ptr: *mut u8,
                layout: ::std::alloc::Layout,
                new_size: usize,
            ) -> *mut u8 {
                ALLOCS.fetch_add(1, ::std::sync::atomic::Ordering::Relaxed);
                unsafe { ::std::alloc::System.realloc(ptr, layout, new_size) }
            }
        }
        #[global_allocator]
        static GLOBAL: Counting = Counting;
        fn allocs() -> usize {
            ALLOCS.load(::std::sync::atomic::Ordering::Relaxed)
        }
    };
}
