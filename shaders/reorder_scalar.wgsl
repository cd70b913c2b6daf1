// Counting sort, phase 4b: gathers volume and id, and where the set carries them the height
// (the virtual set's depths, which object-place writes) and the adaptive smoothing length, from
// the moved state (what the integrate or object-place pass wrote, in the last sort's order)
// into cell order through the permutation. Only the slots this sort counted move
// (`start[sort_cells]`, the live count before it): the dead tail past them is already in place
// in the sorted state and is not touched, so a scene that has lost particles pays nothing for
// them. The water's heights are not carried: the height pass recomputes them before anything
// reads them, as the CPU's `permute_state` leaves them. (Positions and velocities are gathered
// in cell_order.wgsl.)
@group(0) @binding(1) var<storage, read> perm: array<u32>;
@group(0) @binding(2) var<storage, read> start: array<u32>;
@group(0) @binding(3) var<storage, read> h: array<f32>;
@group(0) @binding(4) var<storage, read> vol: array<f32>;
@group(0) @binding(5) var<storage, read> id: array<u32>;
@group(0) @binding(6) var<storage, read> smoothing: array<f32>;
@group(0) @binding(7) var<storage, read_write> h_out: array<f32>;
@group(0) @binding(8) var<storage, read_write> vol_out: array<f32>;
@group(0) @binding(9) var<storage, read_write> id_out: array<u32>;
@group(0) @binding(10) var<storage, read_write> smoothing_out: array<f32>;

@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let k = gid.x;
    if (k >= start[sort_cells()]) { return; }
    let i = perm[k];
    vol_out[k] = vol[i];
    id_out[k] = id[i];
    if ((params.sort_carry & CARRY_HEIGHT) != 0u) { h_out[k] = h[i]; }
    if ((params.sort_carry & CARRY_SMOOTHING) != 0u) { smoothing_out[k] = smoothing[i]; }
}
