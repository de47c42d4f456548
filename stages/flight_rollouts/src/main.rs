//! Stage `flight_rollouts`: see the library (`stage_flight_rollouts`).
fn main() {
    flypipe_stage::run(|job| {
        let p: stage_flight_rollouts::Params = job.params()?;
        let dir = flypipe_sim::flygym_data_dir(&job.project_dir)?;
        let metrics = stage_flight_rollouts::run(&dir, &p, job.threads, job.out_dir())?;
        job.write_metrics(&metrics)
    })
}
