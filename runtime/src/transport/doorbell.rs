//! The swarm's iceoryx2 service type: iceoryx2's own `ipc::Service` in every part but one, the
//! trigger that wakes a sleeping listener, which is a futex word in the listener's shared memory
//! instead of a unix datagram socket.
//!
//! Why: a lock-step tick wakes every robot process once. With iceoryx2's default trigger every
//! wake-up is a datagram: the world sends one per robot (a socket buffer allocated, queued and
//! freed), and each robot's wait is seven system calls (two `fcntl` to make its socket blocking,
//! `setsockopt` for the timeout, `recvfrom`, two `fcntl` back, a `recvfrom` that finds the socket
//! empty). With a futex the robot's wait is one `futex(WAIT)`, the world's wake one
//! `futex(WAKE)`, and a notifier whose listener is awake (the world, busy collecting commands)
//! makes no system call at all. Everything else (the event ids, their counting bit set, the
//! notification state, the service's files and their clean-up) stays iceoryx2's: this plugs into
//! iceoryx2-cal's trigger interface (`HandlerInterface`, `WaiterInterface`), as its semaphore and
//! socket triggers do.
//!
//! The waits stay blocking waits in the kernel, never a spin: a listener sleeps in `futex(WAIT)`
//! until a notifier bumps the word or its timeout passes.
//!
//! A listener sleeping in the kernel is woken by a signal too (EINTR): that, the timeout and a
//! spurious wake-up return as a wake-up with no event, and the caller looks at its own deadline
//! and termination flag.

use core::fmt::Debug;
use core::marker::PhantomData;
use core::mem::MaybeUninit;
use core::ptr::NonNull;
use core::time::Duration;
use iceoryx2_bb_elementary_traits::testing::abandonable::Abandonable;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use iceoryx2_bb_lock_free::mpmc::counting_bit_set::RelocatableCountingBitSet;
use iceoryx2_cal::dynamic_storage::DynamicStorage;
use iceoryx2_cal::event::common::EventImpl;
use iceoryx2_cal::event::event_state::EventState;
use iceoryx2_cal::event::trigger::{Configuration, HandlerInterface, State, WaiterInterface};
use iceoryx2_cal::event::{FileName, ListenerCreateError, ListenerWaitError, NotifierNotifyError, NotifierOpenError, Path};
use iceoryx2_cal::named_concept::{NamedConceptPathHintRemoveError, NamedConceptRemoveError};
use std::sync::atomic::{AtomicU32, Ordering};

/// The futex of one listener, in the listener's shared memory: `word` is 1 while a notification
/// is pending, `sleepers` counts the listener's threads in `futex(WAIT)` (a notifier makes the
/// wake-up system call only when somebody sleeps).
#[derive(Debug)]
#[repr(C)]
pub struct FutexMgmt {
    word: AtomicU32,
    sleepers: AtomicU32,
}

// SAFETY: two atomics, no pointer: valid in every process that maps the shared memory.
unsafe impl ZeroCopySend for FutexMgmt {}

/// `futex(2)` on a word that other processes map too (no FUTEX_PRIVATE_FLAG); for FUTEX_WAIT
/// `timeout` is relative.
fn futex(word: &AtomicU32, op: libc::c_int, val: u32, timeout: Option<&libc::timespec>) -> libc::c_long {
    let ts = timeout.map_or(std::ptr::null(), |t| t as *const libc::timespec);
    // SAFETY: `word` is a live, aligned u32; the kernel reads it (WAIT) or only uses its address
    // (WAKE); `ts` is null or a valid timespec for the duration of the call.
    unsafe { libc::syscall(libc::SYS_futex, word.as_ptr(), op, val, ts) }
}

/// A listener's futex as seen from one port: the notifier's side (bumps the word, wakes a
/// sleeping listener) and the listener's (sleeps on the word) are the same pointer into the
/// listener's shared memory, so one type plays both roles.
pub struct Futex<E, S> {
    mgmt: NonNull<FutexMgmt>,
    _p: PhantomData<(E, S)>,
}

impl<E, S> Debug for Futex<E, S> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Futex")
    }
}

// SAFETY: the pointee is two atomics in shared memory that iceoryx2's Handle or Waiter, which
// owns this value next to the storage, keeps mapped.
unsafe impl<E, S> Send for Futex<E, S> {}
// SAFETY: as above; every access is atomic.
unsafe impl<E, S> Sync for Futex<E, S> {}

impl<E, S> Abandonable for Futex<E, S> {
    unsafe fn abandon_in_place(_this: NonNull<Self>) {}
}

impl<E: EventState, S: DynamicStorage<State<E, FutexMgmt>>> HandlerInterface<E, FutexMgmt, S> for Futex<E, S> {
    fn open(_name: &FileName, _config: &Configuration, mgmt: &FutexMgmt) -> Result<Self, NotifierOpenError> {
        // the management data lives in the storage that iceoryx2's Handle owns next to this one
        Ok(Self { mgmt: NonNull::from(mgmt), _p: PhantomData })
    }

    fn notify(&self) -> Result<(), NotifierNotifyError> {
        let m = self.mgmt();
        // SeqCst on both sides: either the listener sees the word set before it sleeps (the
        // kernel checks it atomically in WAIT), or this load sees it sleeping and wakes it
        m.word.store(1, Ordering::SeqCst);
        if m.sleepers.load(Ordering::SeqCst) > 0 && futex(&m.word, libc::FUTEX_WAKE, u32::MAX >> 1, None) < 0 {
            return Err(NotifierNotifyError::InternalFailure);
        }
        Ok(())
    }
}

impl<E, S> Futex<E, S> {
    fn mgmt(&self) -> &FutexMgmt {
        // SAFETY: see the type: mapped for as long as this value lives.
        unsafe { self.mgmt.as_ref() }
    }

    /// Takes a pending notification; true if there was one.
    fn take(&self) -> bool {
        self.mgmt().word.swap(0, Ordering::SeqCst) != 0
    }

    /// Sleeps until notified, a signal, a spurious wake-up or `timeout` (None: no limit).
    ///
    /// Every return but a notification is a wake-up without an event: the callers (the
    /// world's collection of commands, a robot's wait for the state) look at their own deadline
    /// and termination flag and wait again, so this needs no clock. The timeout goes to the
    /// kernel as a relative time (FUTEX_WAIT), which spares the clock reading a deadline would
    /// cost on every wait of every robot in every tick.
    fn sleep(&self, timeout: Option<Duration>) -> Result<(), ListenerWaitError> {
        if self.take() {
            return Ok(());
        }
        let rel = timeout.map(|t| libc::timespec {
            tv_sec: t.as_secs().min(i32::MAX as u64) as libc::time_t,
            tv_nsec: t.subsec_nanos() as libc::c_long,
        });
        let m = self.mgmt();
        m.sleepers.fetch_add(1, Ordering::SeqCst);
        let r = futex(&m.word, libc::FUTEX_WAIT, 0, rel.as_ref());
        m.sleepers.fetch_sub(1, Ordering::SeqCst);
        if self.take() || r == 0 {
            // notified, or woken with nothing pending (a notifier that saw an earlier sleep)
            return Ok(());
        }
        match std::io::Error::last_os_error().raw_os_error() {
            // the word was set before we slept (then `take` found it), the timeout, or a signal
            Some(libc::EAGAIN) | Some(libc::ETIMEDOUT) | Some(libc::EINTR) => Ok(()),
            _ => Err(ListenerWaitError::InternalFailure),
        }
    }
}

impl<E: EventState, S: DynamicStorage<State<E, FutexMgmt>>> WaiterInterface<E, FutexMgmt, S> for Futex<E, S> {
    const IS_FILE_DESCRIPTOR_BASED: bool = false;

    unsafe fn remove(_name: &FileName, _config: &Configuration) -> Result<bool, NamedConceptRemoveError> {
        // nothing outside the storage, which iceoryx2 removes
        Ok(true)
    }

    fn remove_path_hint(_value: &Path) -> Result<(), NamedConceptPathHintRemoveError> {
        Ok(())
    }

    fn create(_name: &FileName, _config: &Configuration, mgmt: &mut MaybeUninit<FutexMgmt>) -> Result<Self, ListenerCreateError> {
        let m = mgmt.write(FutexMgmt { word: AtomicU32::new(0), sleepers: AtomicU32::new(0) });
        Ok(Self { mgmt: NonNull::from(&*m), _p: PhantomData })
    }

    fn try_wait(&self) -> Result<(), ListenerWaitError> {
        self.take();
        Ok(())
    }

    fn timed_wait(&self, timeout: Duration) -> Result<(), ListenerWaitError> {
        self.sleep(Some(timeout))
    }

    fn blocking_wait(&self) -> Result<(), ListenerWaitError> {
        self.sleep(None)
    }

    fn empty_buffer(&self) -> Result<(), ListenerWaitError> {
        self.take();
        Ok(())
    }
}

/// The storage of one listener's event state and futex (iceoryx2's, in `/dev/shm`).
type FutexStorage = iceoryx2_cal::dynamic_storage::posix_shared_memory::Storage<State<RelocatableCountingBitSet, FutexMgmt>>;

/// iceoryx2's counting event ids, woken by a futex.
pub type FutexEvent = EventImpl<
    RelocatableCountingBitSet,
    FutexMgmt,
    FutexStorage,
    Futex<RelocatableCountingBitSet, FutexStorage>,
    Futex<RelocatableCountingBitSet, FutexStorage>,
>;

/// A service type of the swarm: `iceoryx2::service::ipc::Service` with the futex trigger, and
/// `$policy` guarding the ports' shared state within the process.
macro_rules! swarm_service {
    ($(#[$doc:meta])* $name:ident, $($policy:ident)::+) => {
        $(#[$doc])*
        #[derive(Debug, Clone)]
        pub struct $name {}

        impl iceoryx2::service::Service for $name {
            type StaticStorage = iceoryx2_cal::static_storage::recommended::Ipc;
            type ConfigSerializer = iceoryx2_cal::serialize::recommended::Recommended;
            type PersistentDynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> =
                iceoryx2_cal::dynamic_storage::recommended::PersistentIpc<T>;
            type Bag = iceoryx2_cal::bag::recommended::Recommended;
            type DynamicStorage<T: Debug + Send + Sync + ZeroCopySend + 'static> = iceoryx2_cal::dynamic_storage::recommended::Ipc<T>;
            type ServiceNameHasher = iceoryx2_cal::hash::recommended::Recommended;
            type SharedMemory = iceoryx2_cal::shared_memory::recommended::Ipc<iceoryx2_cal::shm_allocator::pool_allocator::PoolAllocator>;
            type ResizableSharedMemory =
                iceoryx2_cal::resizable_shared_memory::recommended::Ipc<iceoryx2_cal::shm_allocator::pool_allocator::PoolAllocator>;
            type Connection = iceoryx2_cal::zero_copy_connection::recommended::Ipc;
            type Event = FutexEvent;
            type Monitoring = iceoryx2_cal::monitoring::recommended::Ipc;
            type Reactor = iceoryx2_cal::reactor::recommended::Ipc;
            type ArcThreadSafetyPolicy<T: Send + Debug + Abandonable> = $($policy)::+<T>;
            type BlackboardMgmt<KeyType: Send + Sync + Debug + ZeroCopySend + 'static> = iceoryx2_cal::dynamic_storage::recommended::Ipc<KeyType>;
            type BlackboardPayload = iceoryx2_cal::shared_memory::recommended::Ipc<iceoryx2_cal::shm_allocator::bump_allocator::BumpAllocator>;
            type UniqueId = iceoryx2::unique_id_generator::unique_system_id::UniqueSystemId;
        }

        impl iceoryx2::service::internal::ServiceInternal<$name> for $name {}
    };
}

swarm_service!(
    /// The service type of every port of a swarm run's processes (each port used by one thread).
    SwarmService,
    iceoryx2_cal::arc_sync_policy::single_threaded::SingleThreaded
);

swarm_service!(
    /// The same service type with ports that may be used from any thread (their shared state
    /// behind a mutex, as in `iceoryx2::service::ipc_threadsafe`): a relay writes into them
    /// from zenoh's receiving thread. It opens the same services as [`SwarmService`].
    SwarmServiceSync,
    iceoryx2_cal::arc_sync_policy::mutex_protected::MutexProtected
);

#[cfg(test)]
mod tests {
    use crate::transport::{Namespace, ServiceNames};
    use iceoryx2::port::listener::Listener;
    use iceoryx2::port::notifier::Notifier;
    use iceoryx2::prelude::*;
    use std::time::{Duration, Instant};

    /// A namespace of its own, emptied at the end (also when the test fails).
    struct Scratch(Namespace);

    impl Drop for Scratch {
        fn drop(&mut self) {
            let _ = self.0.remove_all();
        }
    }

    fn event_pair(ns: &Namespace, leaf: &str) -> (Node<super::SwarmService>, Listener<super::SwarmService>, Notifier<super::SwarmService>) {
        let node = ns.node("doorbelltest").expect("node");
        let names = ServiceNames::new(format!("doorbelltest/{}", ns.tag));
        let svc = node.service_builder(&names.name(leaf).expect("name")).event().event_id_max_value(8).create().expect("event service");
        let listener = svc.listener_builder().create().expect("listener");
        let notifier = svc.notifier_builder().create().expect("notifier");
        (node, listener, notifier)
    }

    #[test]
    fn a_wait_without_a_notification_times_out_with_no_event() {
        let ns = Scratch(Namespace::new(&Namespace::fresh_tag()).expect("namespace"));
        let (_node, listener, _notifier) = event_pair(&ns.0, "quiet");
        let mut ids = vec![];
        let start = Instant::now();
        let n = listener.timed_wait(|e| ids.push(e.id.as_value()), Duration::from_millis(30)).expect("wait");
        assert_eq!((n, ids.len()), (0, 0));
        // it slept (a futex wait), it did not return at once
        assert!(start.elapsed() >= Duration::from_millis(30), "returned after {:?}", start.elapsed());
    }

    #[test]
    fn a_notification_before_the_wait_is_not_lost_and_carries_its_ids() {
        let ns = Scratch(Namespace::new(&Namespace::fresh_tag()).expect("namespace"));
        let (_node, listener, notifier) = event_pair(&ns.0, "early");
        notifier.notify_with_custom_event_id(EventId::new(3)).expect("notify");
        notifier.notify_with_custom_event_id(EventId::new(5)).expect("notify");
        let mut ids = vec![];
        listener.timed_wait(|e| ids.push(e.id.as_value()), Duration::from_secs(5)).expect("wait");
        ids.sort_unstable();
        assert_eq!(ids, vec![3, 5]);
        // consumed: the next wait finds nothing
        let mut again = vec![];
        listener.timed_wait(|e| again.push(e.id.as_value()), Duration::from_millis(10)).expect("wait");
        assert!(again.is_empty(), "{again:?}");
    }

    #[test]
    fn a_sleeping_listener_is_woken_by_a_notifier_of_another_thread() {
        let ns = Scratch(Namespace::new(&Namespace::fresh_tag()).expect("namespace"));
        let (_node, listener, _n) = event_pair(&ns.0, "wake");
        let tag = ns.0.tag.clone();
        let t = std::thread::spawn(move || {
            let ns = Namespace::new(&tag).expect("namespace");
            let node = ns.node("doorbellother").expect("node");
            let names = ServiceNames::new(format!("doorbelltest/{tag}"));
            let svc = node.service_builder(&names.name("wake").expect("name")).event().open().expect("open");
            let notifier = svc.notifier_builder().create().expect("notifier");
            std::thread::sleep(Duration::from_millis(50));
            notifier.notify_with_custom_event_id(EventId::new(7)).expect("notify");
        });
        let mut ids = vec![];
        // a 10 s wait that a notification 50 ms later ends
        let start = Instant::now();
        while ids.is_empty() && start.elapsed() < Duration::from_secs(10) {
            listener.timed_wait(|e| ids.push(e.id.as_value()), Duration::from_secs(10)).expect("wait");
        }
        t.join().expect("notifier thread");
        assert_eq!(ids, vec![7]);
        assert!(start.elapsed() < Duration::from_secs(10));
    }
}
