// Work-efficient exclusive prefix sum (Blelloch), phase 1: each workgroup scans 512 elements of
// `data` in place and writes its block total to `sums`. Correct for any length: elements past
// `len` read as 0 and are not written. Longer arrays scan the block sums the same way and add
// them back with scan_add.wgsl.
struct ScanLen {
    len: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> scan: ScanLen;
@group(0) @binding(1) var<storage, read_write> data: array<u32>;
@group(0) @binding(2) var<storage, read_write> sums: array<u32>;

var<workgroup> tmp: array<u32, 512>;

@compute @workgroup_size(256)
fn main(@builtin(local_invocation_id) lid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>) {
    let t = lid.x;
    let a = wid.x * 512u + 2u * t;
    let b = a + 1u;
    tmp[2u * t] = select(0u, data[min(a, scan.len - 1u)], a < scan.len);
    tmp[2u * t + 1u] = select(0u, data[min(b, scan.len - 1u)], b < scan.len);
    var offset = 1u;
    for (var d = 256u; d > 0u; d = d >> 1u) {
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
        sums[wid.x] = tmp[511];
        tmp[511] = 0u;
    }
    for (var d = 1u; d < 512u; d = d * 2u) {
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
    if (a < scan.len) { data[a] = tmp[2u * t]; }
    if (b < scan.len) { data[b] = tmp[2u * t + 1u]; }
}
