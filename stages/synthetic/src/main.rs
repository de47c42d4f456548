//! Stage `synthetic`: writes a synthetic FlyWire-v783-like connectome in the FlyWire file
//! formats (classification.csv.gz, neurons.csv.gz, connections*.csv.gz,
//! proofread_connections_783.feather) plus source.json. See `flypipe_connectome::synthetic`.

fn main() {
    flypipe_stage::run(|job| {
        let p: flypipe_connectome::synthetic::SyntheticParams = job.params()?;
        let metrics = flypipe_connectome::pipeline::synthetic_stage(job.out_dir(), &p)?;
        job.write_metrics(&metrics)
    })
}
