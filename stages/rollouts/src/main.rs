//! Stage `rollouts`: see the library (`stage_rollouts`).
fn main() {
    flypipe_stage::run(|job| {
        let p: stage_rollouts::Params = job.params()?;
        let cal = flypipe_sim::calibrate::Calibration::read(job.input("calibrate")?)?;
        let dir = flypipe_sim::flygym_data_dir(&job.project_dir)?;
        let metrics = stage_rollouts::run(&dir, &cal, &p, job.threads, job.out_dir())?;
        job.write_metrics(&metrics)
    })
}
