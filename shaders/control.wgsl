// The step control block: written by the time-step passes, read by integration. Lives on the
// GPU so that choosing dt needs no read-back. Mirrors `Control` in src/solver/gpu/params.rs.
struct Control {
    dt: f32,            // the step being taken, s
    elapsed: f32,       // simulated seconds since the host last reset the batch
    remaining: f32,     // seconds the batch may still advance (until - time at its start)
    steps: u32,         // steps taken in this batch
    speed_bits: atomic<u32>,   // max |u| + sqrt(g h), as f32 bits (order-preserving for >= 0)
    accel_bits: atomic<u32>,   // max |a|
    flags: atomic<u32>,        // 1: a fixed step was refused; 2: a non-finite value
    refused_number: f32,       // the stability number of the refused step
    smoothing_bits: atomic<u32>,   // adaptive H: the smallest H_i, as f32 bits (+inf when none)
    stepping: u32,             // 1 from the integrate pass to the height pass of a step
}

const FLAG_UNSTABLE: u32 = 1u;
const FLAG_NON_FINITE: u32 = 2u;
// The bits of +inf: the smallest-H reduction's start.
const INFINITE_BITS: u32 = 0x7f800000u;
