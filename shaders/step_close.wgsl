// The second half of the time-step bookkeeping, done by one thread of the height pass that
// follows the sort (the integrate pass chose and took the step; it may not change what its
// own threads read): the step counts, its dt joins the batch's elapsed time, and the signal's
// reduction words start over for this step's signal pass. The prime runs the height pass
// outside any step (`stepping` 0): it only starts the reduction over.
fn close_step() {
    if (control.stepping == 1u) {
        control.steps = control.steps + 1u;
        control.elapsed = control.elapsed + control.dt;
        control.stepping = 0u;
    }
    atomicStore(&control.speed_bits, 0u);
    atomicStore(&control.accel_bits, 0u);
    atomicStore(&control.smoothing_bits, INFINITE_BITS);
}
