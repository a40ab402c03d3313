//! Ports written directly on iceoryx2's API, as its examples use them, for the limits the
//! benchmarks measure ours against (`hop`'s ping-pong, `chain`'s loop): a publisher with its
//! notifier, a subscriber with its listener, and the set-up a node process of each mode gets.

use crate::error::BenchError;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use runtime::clock::{self, RtRequest, Strategy};
use runtime::driver::Mode;
use runtime::ipc::IpcError;
use std::fmt::Debug;
use std::time::Duration;

/// Samples a subscriber keeps.
const BUFFER: usize = 4;

/// A publisher with its notifier.
pub struct Out<T: Debug + ZeroCopySend + Copy + 'static> {
    pub tx: iceoryx2::port::publisher::Publisher<ipc::Service, T, ()>,
    notifier: Notifier<ipc::Service>,
}

/// A subscriber with its listener.
pub struct In<T: Debug + ZeroCopySend + Copy + 'static> {
    pub rx: iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>,
    listener: Listener<ipc::Service>,
}

fn name(s: &str) -> Result<ServiceName, IpcError> {
    ServiceName::new(s).map_err(|e| IpcError::caused(s, e))
}

/// The publish-subscribe service `s` with one publisher and at most `subscribers`.
pub fn pubsub<T: Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<ipc::Service>,
    s: &str,
    subscribers: usize,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
    IpcError,
> {
    node.service_builder(&name(s)?)
        .publish_subscribe::<T>()
        .max_publishers(1)
        .max_subscribers(subscribers)
        .subscriber_max_buffer_size(BUFFER)
        .open_or_create()
        .map_err(|e| IpcError::caused(s, e))
}

fn event(
    node: &Node<ipc::Service>,
    s: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, IpcError> {
    node.service_builder(&name(s)?)
        .event()
        // As the process set's event services (runtime::ipc::open).
        .event_id_max_value(0)
        .open_or_create()
        .map_err(|e| IpcError::caused(format!("{s} (event)"), e))
}

/// A publisher on `s` and the notifier of its event service.
pub fn out<T: Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<ipc::Service>,
    s: &str,
    subscribers: usize,
) -> Result<Out<T>, BenchError> {
    Ok(Out {
        tx: pubsub::<T>(node, s, subscribers)?
            .publisher_builder()
            .create()
            .map_err(|e| IpcError::caused(s, e))?,
        notifier: event(node, s)?
            .notifier_builder()
            .create()
            .map_err(|e| IpcError::caused(s, e))?,
    })
}

/// A subscriber on `s` and the listener of its event service.
pub fn input<T: Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<ipc::Service>,
    s: &str,
    subscribers: usize,
) -> Result<In<T>, BenchError> {
    Ok(In {
        rx: pubsub::<T>(node, s, subscribers)?
            .subscriber_builder()
            .buffer_size(BUFFER)
            .create()
            .map_err(|e| IpcError::caused(s, e))?,
        listener: event(node, s)?
            .listener_builder()
            .create()
            .map_err(|e| IpcError::caused(s, e))?,
    })
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Out<T> {
    /// Loan, write, send, notify.
    pub fn send(&mut self, v: T) -> Result<(), BenchError> {
        let s = self
            .tx
            .loan_uninit()
            .map_err(|e| IpcError::caused("loan", e))?;
        s.write_payload(v)
            .send()
            .map_err(|e| IpcError::caused("send", e))?;
        let _ = self.notifier.notify();
        Ok(())
    }
}

impl<T: Debug + ZeroCopySend + Copy + 'static> In<T> {
    /// A sample is there to take now.
    pub fn has_sample(&self) -> Result<bool, BenchError> {
        Ok(self
            .rx
            .has_samples()
            .map_err(|e| IpcError::caused("has_samples", e))?)
    }

    /// Waits until `until_ns` for a sample that `pick` takes (it looks at each in shared
    /// memory; the ones it passes over are dropped): receive, and in between spin or wait on
    /// the listener as the strategy says. `precise`: the block is ppoll with a
    /// high-resolution timeout (a deadline, as the plant's torque wait); otherwise the
    /// listener's own timed wait (as the observer's and the controller's).
    pub fn wait_for<R>(
        &self,
        strategy: Strategy,
        until_ns: u64,
        precise: bool,
        pick: impl Fn(&T) -> Option<R>,
    ) -> Result<Option<R>, BenchError> {
        let spin_until = match strategy {
            Strategy::Event => 0,
            Strategy::Spin => u64::MAX,
            Strategy::Hybrid { spin_ns } => clock::now_ns() + spin_ns,
        };
        loop {
            while let Some(s) = self
                .rx
                .receive()
                .map_err(|e| IpcError::caused("receive", e))?
            {
                if let Some(r) = pick(&s) {
                    return Ok(Some(r));
                }
            }
            let now = clock::now_ns();
            if now >= until_ns {
                return Ok(None);
            }
            if now < spin_until {
                std::hint::spin_loop();
            } else if precise {
                self.block_until(until_ns - now)?;
            } else {
                let left = Duration::from_nanos((until_ns - now).max(1000));
                let _ = self.listener.timed_wait(|_| {}, left);
            }
        }
    }

    /// Blocks on the listener's descriptor (ppoll, a high-resolution timeout, as the plant's
    /// torque wait) for at most `left_ns`, then consumes the wake-up.
    fn block_until(&self, left_ns: u64) -> Result<(), BenchError> {
        // SAFETY: the descriptor belongs to the listener, which outlives this call.
        let fd = unsafe { self.listener.file_descriptor().native_handle() };
        match runtime::ipc::poll_readable(fd, left_ns) {
            Ok(true) => {
                let _ = self.listener.try_wait(|_| {});
            }
            Ok(false) => {}
            Err(e) if e.raw_os_error() == Some(libc::EINTR) => {}
            Err(e) => return Err(IpcError::caused("ppoll on the listener", e).into()),
        }
        Ok(())
    }
}

/// Set up as a node process of the mode ([`runtime::driver::set_up`]); its warnings.
pub fn set_up(mode: Mode, cpu: Option<usize>, priority: u8) -> Vec<String> {
    runtime::driver::set_up(
        mode,
        &RtRequest {
            priority: (priority > 0).then_some(priority),
            cpu,
            lock_memory: true,
        },
    )
    .warnings
}
