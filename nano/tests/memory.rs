//! The model's own heap per particle on a mid-size benchmark block (issue
//! 3: ≤ 1 KiB per particle). The accounting (capacity × element size of
//! every per-particle buffer and of the neighbour lists) is deterministic,
//! unlike the resident size `splat bench` reports.

#[test]
fn heap_per_particle_of_the_bench_block_is_at_most_1_kib() {
    let mut m = nano::bench_model(27_000);
    // The lists and every per-step buffer exist after a few steps.
    for _ in 0..3 {
        m.step().unwrap();
    }
    let n = m.len();
    let mut total = 0;
    for (name, bytes) in m.memory_breakdown() {
        if bytes > 0 {
            println!("  {name:<28} {:>7.1} B/particle", bytes as f64 / n as f64);
        }
        total += bytes;
    }
    assert_eq!(total, m.memory_bytes());
    let per = total as f64 / n as f64;
    println!(
        "model heap: {n} particles, {:.1} list entries each: {per:.1} B per particle (tol <= 1024)",
        m.list_len_mean()
    );
    assert!(per <= 1024.0);
}
