// Exclusive prefix sum: each workgroup scans a block of 2,048 elements (256 threads, eight
// consecutive elements each: a serial scan per thread, then a work-efficient (Blelloch) scan
// of the 256 thread totals in shared memory) and writes the block total to `sums`. Correct for
// any length: elements past `len` read as 0 and are not written. Integer sums, so the result is
// exact in any order.
//
// The sort runs it at most twice: the first level reads the count pass's histogram (zeroing
// it behind itself, so the next count starts from zero without a clear) and writes each
// cell's start within its block; where there is more than one block, the second scans the
// block totals in place into the blocks' offsets. A dispatch covers at most 65,535 · 64 sort
// cells, under 2,048², so one block always holds every block total. The scatter and in-cell
// order passes add a cell's block offset to its start (no pass of its own for that).
struct ScanLen {
    len: u32,
    from_counts: u32,   // 1: read (and zero) `counts`, write `data`; 0: scan `data` in place
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> scan: ScanLen;
@group(0) @binding(1) var<storage, read_write> data: array<u32>;
@group(0) @binding(2) var<storage, read_write> sums: array<u32>;
@group(0) @binding(3) var<storage, read_write> counts: array<u32>;

const THREADS: u32 = 256u;
const PER_THREAD: u32 = 8u;
var<workgroup> tmp: array<u32, 256>;

@compute @workgroup_size(256)
fn main(@builtin(local_invocation_id) lid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>) {
    let t = lid.x;
    let base = wid.x * THREADS * PER_THREAD + t * PER_THREAD;
    var before: array<u32, 8>;
    var total = 0u;
    for (var j = 0u; j < PER_THREAD; j = j + 1u) {
        let a = base + j;
        var x = 0u;
        if (a < scan.len) {
            if (scan.from_counts == 1u) {
                x = counts[a];
                counts[a] = 0u;
            } else {
                x = data[a];
            }
        }
        before[j] = total;
        total = total + x;
    }
    tmp[t] = total;
    var offset = 1u;
    for (var d = THREADS / 2u; d > 0u; d = d >> 1u) {
        workgroupBarrier();
        if (t < d) {
            let ai = offset * (2u * t + 1u) - 1u;
            let bi = offset * (2u * t + 2u) - 1u;
            tmp[bi] = tmp[bi] + tmp[ai];
        }
        offset = offset * 2u;
    }
    workgroupBarrier();
    if (t == 0u) {
        sums[wid.x] = tmp[THREADS - 1u];
        tmp[THREADS - 1u] = 0u;
    }
    for (var d = 1u; d < THREADS; d = d * 2u) {
        offset = offset >> 1u;
        workgroupBarrier();
        if (t < d) {
            let ai = offset * (2u * t + 1u) - 1u;
            let bi = offset * (2u * t + 2u) - 1u;
            let x = tmp[ai];
            tmp[ai] = tmp[bi];
            tmp[bi] = tmp[bi] + x;
        }
    }
    workgroupBarrier();
    let first = tmp[t];
    for (var j = 0u; j < PER_THREAD; j = j + 1u) {
        let a = base + j;
        if (a < scan.len) { data[a] = first + before[j]; }
    }
}
