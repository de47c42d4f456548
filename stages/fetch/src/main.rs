//! Stage `fetch`: downloads the FlyWire v783 tables into the output folder and writes
//! `source.json`. See the library doc of `stage_fetch`.

fn main() {
    flypipe_stage::run(|job| {
        let p: stage_fetch::FetchParams = job.params()?;
        let metrics = stage_fetch::fetch_all(&p, job.out_dir(), &job.scratch_dir)?;
        job.write_metrics(&metrics)
    })
}
