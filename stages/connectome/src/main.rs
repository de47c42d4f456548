//! Stage `connectome`: builds W, W^T, the node table, stats.json and the super_class matrix
//! from the FlyWire tables of its one upstream stage (`synthetic` or `fetch`). See
//! `flypipe_connectome::pipeline::connectome_stage`.

use anyhow::bail;

/// Upstream stages whose output folder holds the FlyWire tables.
const SOURCES: [&str; 2] = ["synthetic", "fetch"];

fn main() {
    flypipe_stage::run(|job| {
        let p: flypipe_connectome::pipeline::ConnectomeParams = job.params()?;
        let present: Vec<&str> = SOURCES.iter().copied().filter(|s| !job.inputs(s).is_empty()).collect();
        let input = match present.as_slice() {
            [one] => job.input(one)?,
            [] => bail!("stage connectome: needs one of {SOURCES:?} in deps"),
            _ => bail!("stage connectome: deps has both {SOURCES:?}; the profile must pick one"),
        };
        let metrics = flypipe_connectome::pipeline::connectome_stage(input, job.out_dir(), &p)?;
        job.write_metrics(&metrics)
    })
}
