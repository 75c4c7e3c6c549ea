//! The control thread's telemetry calls never allocate: a counting global allocator around
//! many `push` calls (into a ring with room, into a full ring, with decimation) and
//! `notify_state` calls.
//!
//! The counter is per thread, so allocations by the test harness's other threads do not count;
//! the test itself checks that the counter does see an allocation (so it can fail).

#[path = "../hal/tests/support/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::allocations_in;
use lathe_telemetry::{PushOutcome, RingConfig, TelemetrySample, telemetry_channel};
use std::hint::black_box;

#[test]
fn the_counter_sees_allocations() {
    let n = allocations_in(|| {
        black_box(vec![1u8; 16]);
    });
    assert!(n > 0, "the counting allocator is not active");
}

#[test]
fn push_and_notify_state_do_not_allocate_even_into_a_full_ring() {
    for decimation in [1, 4] {
        let config = RingConfig {
            decimation,
            ring_capacity: 256,
        };
        let (mut producer, consumer) = telemetry_channel(&config).expect("channel");
        let mut sample = TelemetrySample::default();
        let mut outcomes = [0u64; 3];
        let allocated = allocations_in(|| {
            for cycle in 0..100_000u64 {
                sample.cycle = cycle;
                sample.axes[0].measured_m = cycle as f64 * 1e-9;
                let i = match producer.push(black_box(&sample)) {
                    PushOutcome::Queued => 0,
                    PushOutcome::Decimated => 1,
                    PushOutcome::Dropped => 2,
                };
                outcomes[i] += 1;
                producer.notify_state((cycle / 1000 % 5) as u32, (cycle / 7000) as u32);
            }
        });
        assert_eq!(
            allocated, 0,
            "push/notify_state allocated {allocated} times"
        );
        assert_eq!(outcomes[0], 256, "the ring should have filled up");
        assert!(outcomes[2] > 10_000, "most pushes should hit the full ring");
        assert_eq!(producer.dropped(), outcomes[2]);
        drop(consumer);
    }
}
