//! The live instances and FMU states of this library, by address, for both FMI layers
//! (`ffi` here, `fmi3_slave::ffi`): a handle is dereferenced only if this library made it and
//! has not freed it, so that a stale, foreign or wild pointer (into unmapped memory too) is
//! refused without being read. A magic number in the pointee then tells the model types apart
//! (one registry serves every model type of a library).

use std::ffi::c_void;
use std::sync::atomic::{AtomicU64, Ordering};

struct Registry {
    components: Set,
    states: Set,
}

/// The hash of an address: the heap address times an odd constant (Fibonacci hashing); the
/// set is looked up on every call, where SipHash's cost shows.
#[derive(Default)]
struct AddressHasher(u64);

impl std::hash::Hasher for AddressHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 << 8 | b as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15);
        }
    }
    fn write_usize(&mut self, x: usize) {
        self.0 = (x as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    }
}

fn registry() -> &'static Registry {
    static REGISTRY: std::sync::OnceLock<Registry> = std::sync::OnceLock::new();
    REGISTRY.get_or_init(|| Registry {
        components: Default::default(),
        states: Default::default(),
    })
}

type Set = std::sync::RwLock<
    std::collections::HashSet<usize, std::hash::BuildHasherDefault<AddressHasher>>,
>;

fn live(set: &Set, p: *mut c_void) -> bool {
    set.read()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
        .contains(&(p as usize))
}

fn register(set: &Set, p: *mut c_void) -> *mut c_void {
    set.write()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
        .insert(p as usize);
    p
}

/// Remove `p`; false if it was not live.
fn unregister(set: &Set, p: *mut c_void) -> bool {
    let removed = set
        .write()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
        .remove(&(p as usize));
    // After the removal: a thread that read the old generation before its registry check
    // finds the new one at its next call and checks the registry again.
    FREED.fetch_add(1, Ordering::AcqRel);
    removed
}

/// Bumped whenever an instance or an FMU state is freed: the per-thread memo of the last
/// live instance ([`is_live_component`]) holds only while nothing was freed since its check.
static FREED: AtomicU64 = AtomicU64::new(0);

thread_local! {
    /// The last instance this thread found live, with the generation of [`FREED`] read
    /// before that check. An importer calls one instance of a library many times in a row.
    static LAST_LIVE: std::cell::Cell<(usize, u64)> = const { std::cell::Cell::new((0, u64::MAX)) };
}

/// Whether `c` is a live instance (component) of this library: the memo while nothing was
/// freed since it was made, else the registry (its read lock is most of a trivial call's cost).
pub fn is_live_component(c: *mut c_void) -> bool {
    let generation = FREED.load(Ordering::Acquire);
    if LAST_LIVE.with(|l| l.get()) == (c as usize, generation) {
        return true;
    }
    let ok = live(&registry().components, c);
    if ok {
        LAST_LIVE.with(|l| l.set((c as usize, generation)));
    }
    ok
}

/// A new instance `c`, returned.
///
/// # Safety
/// `c` comes from `Box::into_raw` of this library's instance type, with its magic number
/// first: the FFI layers dereference what the registry says is live.
pub unsafe fn register_component(c: *mut c_void) -> *mut c_void {
    register(&registry().components, c)
}

/// Instance `c` freed; false if it was not live.
pub fn unregister_component(c: *mut c_void) -> bool {
    unregister(&registry().components, c)
}

/// Whether `s` is a live FMU state of this library.
pub fn is_live_state(s: *mut c_void) -> bool {
    live(&registry().states, s)
}

/// A new FMU state `s`, returned.
///
/// # Safety
/// As [`register_component`], for this library's FMU-state type.
pub unsafe fn register_state(s: *mut c_void) -> *mut c_void {
    register(&registry().states, s)
}

/// FMU state `s` freed; false if it was not live.
pub fn unregister_state(s: *mut c_void) -> bool {
    unregister(&registry().states, s)
}
