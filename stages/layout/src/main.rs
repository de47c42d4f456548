//! Stage `layout`: ForceAtlas2 positions of the connectome's neurons over the connections with
//! more than `min_synapses` synapses, for Figure 2b. See `stage_layout::layout_stage`.

fn main() {
    flypipe_stage::run(|job| {
        let params: stage_layout::LayoutParams = job.params()?;
        let pool = rayon::ThreadPoolBuilder::new().num_threads(job.threads.max(1)).build()?;
        let metrics = pool.install(|| stage_layout::layout_stage(job.input("connectome")?, job.out_dir(), &params))?;
        job.write_metrics(&metrics)
    })
}
