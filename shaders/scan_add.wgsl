// Work-efficient prefix sum, phase 2: adds the scanned total of all earlier blocks to each
// element of a block (block size 512, as in scan_block.wgsl).
struct ScanLen {
    len: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> scan: ScanLen;
@group(0) @binding(1) var<storage, read_write> data: array<u32>;
@group(0) @binding(2) var<storage, read_write> sums: array<u32>;

@compute @workgroup_size(256)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= scan.len) { return; }
    data[i] = data[i] + sums[i / 512u];
}
