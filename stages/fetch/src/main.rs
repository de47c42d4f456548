//! Stage `fetch`: downloads the FlyWire v783 tables into the output folder and writes
//! `source.json`. See the library doc of `stage_fetch`.

fn main() {
    flypipe_stage::run(|job| {
        let p: stage_fetch::FetchParams = job.params()?;
        let pins = job.project_dir.join("data/pins/flywire-v783.json");
        let metrics = stage_fetch::fetch_all(&p, job.out_dir(), &job.scratch_dir, Some(&pins))?;
        job.write_metrics(&metrics)
    })
}
