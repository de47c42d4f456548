//! Stage `controls`: the degree-preserving rewired and Erdos–Renyi controls of the `connectome`
//! stage's graph, in `rewired/` and `erdos_renyi/`, unit-weighted, with the same node table.

fn main() {
    flypipe_stage::run(|job| {
        let p: flypipe_connectome::pipeline::ControlsParams = job.params()?;
        let metrics = flypipe_connectome::pipeline::controls_stage(job.input("connectome")?, job.out_dir(), &p)?;
        job.write_metrics(&metrics)
    })
}
